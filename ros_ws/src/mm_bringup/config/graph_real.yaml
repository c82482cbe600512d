# The real-robot graph: the coordination nodes only, talking to the robot's own drivers.
# No stand-in, no Joy player (a spacenav driver publishes spacenav/joy), no sim time.
# Two variants of the drivers, each a file (only remappings and two controller parameters differ):
#   this file                    a vendor base driver (Segway RMP-like, geometry_msgs/Twist) and a
#                                velocity arm driver taking sensor_msgs/JointState;
#   graph_real_ros2_control.yaml ros2_control: diff_drive_controller (TwistStamped on ~/cmd_vel,
#                                base_command: twist_stamped) and joint_group_velocity_controller
#                                (Float64MultiArray on ~/commands, arm_command: float64_array) behind
#                                the arm_command_guard (that controller has no command timeout).
#
# What the drivers must provide (see docs/interfaces.md for types and units):
#   base (Segway RMP 440LE-like driver):
#     in : segway/cmd_vel  geometry_msgs/Twist, linear.x [m/s], angular.z [rad/s], at 100 Hz from
#          the controller; the driver must zero the wheels after <= 0.5 s without a command.
#     out: segway/odom     nav_msgs/Odometry, frame odom -> child base_link, twist in base_link,
#          >= 50 Hz.
#   arm (Schunk LWA3-like velocity interface):
#     in : arm_driver/joint_velocity_command  sensor_msgs/JointState, name = arm_joint_1..7,
#          velocity [rad/s], at 100 Hz; the driver must stop the arm after <= 0.1 s without one.
#     out: joint_states    sensor_msgs/JointState, arm_joint_1..7 positions [rad] and velocities
#          [rad/s], >= 100 Hz (wheel joints optional).
#   spaceball: spacenav_node publishing spacenav/joy (sensor_msgs/Joy), zeros when still.
# Every name is relative: `scripts/mm graph --config graph_real.yaml --namespace /robot1` runs the
# graph for drivers under /robot1 (the names below are then /robot1/segway/cmd_vel, ...).
# The driver-side names (segway/..., arm_driver/...) are placeholders for the site's drivers:
# change the right-hand side of the remappings, never the node code.
graph:
  name: real
  use_sim_time: false         # wall clock: no /clock on the robot
  ready_timeout: 30.0         # s
  stop_timeout: 3.0           # s, per escalation step
  nodes:
    - name: spaceball_teleop
      package: mm_coordination
      executable: spaceball_teleop
      module: mm_coordination.nodes.spaceball_teleop
      required: true
    - name: motion_plan
      package: mm_coordination
      executable: motion_plan
      module: mm_coordination.nodes.motion_plan
      required: true
      remappings:
        odom: segway/odom       # the plan starts at the measured robot
    - name: perceptive_reference
      package: mm_coordination
      executable: perceptive_reference
      module: mm_coordination.nodes.perceptive_reference
      required: true
      remappings:
        odom: segway/odom
    - name: coordination_controller
      package: mm_coordination
      executable: coordination_controller
      module: mm_coordination.nodes.coordination_controller
      required: true
      parameters:
        method: perceptive    # perceptive | perceptive_paper | traditional
        base_command: twist   # geometry_msgs/Twist, as vendor drivers take it
        arm_command: joint_state
      remappings:
        cmd_vel: segway/cmd_vel
        odom: segway/odom
        arm/joint_velocity_command: arm_driver/joint_velocity_command
    - name: robot_view        # robot_description + markers for RViz / Foxglove
      package: mm_bringup
      executable: robot_view
      module: mm_bringup.robot_view
      remappings:
        odom: segway/odom
