# The real-robot graph: the coordination nodes only, talking to the robot's own drivers.
# No stand-in, no Joy player (a spacenav driver publishes /spacenav/joy), no sim time.
#
# What the drivers must provide (see docs/interfaces.md for types and units):
#   base (Segway RMP 440LE-like driver):
#     in : /segway/cmd_vel  geometry_msgs/Twist, linear.x [m/s], angular.z [rad/s], at 100 Hz from
#          the controller; the driver must zero the wheels after <= 0.5 s without a command.
#     out: /segway/odom     nav_msgs/Odometry, frame odom -> child base_link, twist in base_link,
#          >= 50 Hz.
#   arm (Schunk LWA3-like velocity interface):
#     in : /arm_driver/joint_velocity_command  sensor_msgs/JointState, name = arm_joint_1..7,
#          velocity [rad/s], at 100 Hz; the driver must stop the arm after <= 0.1 s without one.
#     out: /joint_states    sensor_msgs/JointState, arm_joint_1..7 positions [rad] and velocities
#          [rad/s], >= 100 Hz (wheel joints optional).
#   spaceball: spacenav driver publishing /spacenav/joy (sensor_msgs/Joy), zeros when still.
# The driver-side names below (/segway/..., /arm_driver/...) are placeholders for the site's drivers:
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
        /odom: /segway/odom     # the plan starts at the measured robot
    - name: perceptive_reference
      package: mm_coordination
      executable: perceptive_reference
      module: mm_coordination.nodes.perceptive_reference
      required: true
      remappings:
        /odom: /segway/odom
    - name: coordination_controller
      package: mm_coordination
      executable: coordination_controller
      module: mm_coordination.nodes.coordination_controller
      required: true
      parameters:
        method: perceptive    # perceptive | perceptive_paper | traditional
      remappings:
        /cmd_vel: /segway/cmd_vel
        /odom: /segway/odom
        /arm/joint_velocity_command: /arm_driver/joint_velocity_command
