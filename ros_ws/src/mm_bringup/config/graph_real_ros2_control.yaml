# The real-robot graph against ros2_control (Jazzy): the coordination nodes and the
# arm_command_guard, talking to the controllers of a controller_manager.
#   base: diff_drive_controller
#     in : diff_drive_controller/cmd_vel  geometry_msgs/TwistStamped (Jazzy's default; set
#          base_command: twist for a controller with use_stamped_vel false or a vendor driver)
#     out: diff_drive_controller/odom     nav_msgs/Odometry (or better a localization, see README)
#          Set its cmd_vel_timeout (0.5 s is the default) so that the base stops by itself.
#   arm: joint_group_velocity_controller (velocity_controllers/JointGroupVelocityController, the
#        forward command controller), joints arm_joint_1..7 in that order
#     in : joint_group_velocity_controller/commands  std_msgs/Float64MultiArray, 7 values [rad/s]
#     out: joint_states (joint_state_broadcaster)
#     That controller has NO command timeout: it applies the last command until the next. The
#     coordination controller therefore publishes into mm/arm_command, and arm_command_guard
#     forwards to the controller and sends zeros 0.1 s after the last command (a dead or hung
#     controller), on a malformed command, on a second publisher and when it stops. A SIGKILL of
#     the guard itself is not covered: use a hardware interface with its own timeout or an e-stop.
#   spaceball: spacenav_node publishing spacenav/joy.
# Every name is relative: --namespace /robot1 moves the whole graph.
graph:
  name: real_ros2_control
  use_sim_time: false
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
        odom: diff_drive_controller/odom
    - name: perceptive_reference
      package: mm_coordination
      executable: perceptive_reference
      module: mm_coordination.nodes.perceptive_reference
      required: true
      remappings:
        odom: diff_drive_controller/odom
    - name: arm_command_guard     # before the controller: its zeros are the arm's timeout
      package: mm_coordination
      executable: arm_command_guard
      module: mm_coordination.nodes.arm_command_guard
      required: true
      parameters:
        in_topic: mm/arm_command
        out_topic: joint_group_velocity_controller/commands
        timeout_s: 0.1        # s: the arm stops <= 0.11 s after the controller's last command
    - name: coordination_controller
      package: mm_coordination
      executable: coordination_controller
      module: mm_coordination.nodes.coordination_controller
      required: true
      parameters:
        method: perceptive
        base_command: twist_stamped   # diff_drive_controller on Jazzy
        arm_command: float64_array    # forward command controller, through the guard
      remappings:
        cmd_vel: diff_drive_controller/cmd_vel
        odom: diff_drive_controller/odom
        joint_group_velocity_controller/commands: mm/arm_command
    - name: robot_view
      package: mm_bringup
      executable: robot_view
      module: mm_bringup.robot_view
      remappings:
        odom: diff_drive_controller/odom
