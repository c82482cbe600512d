# The simulated graph: PyBullet stand-in + the coordination nodes + a Joy player.
# Started by `scripts/mm graph --config config/graph_sim.yaml` (project launcher) or by
# `ros2 launch mm_bringup graph.launch.py config:=<this file>` on a ROS install.
# Format: mm_bringup/graph_config.py. Node parameters not set here take the node's defaults.
# Base measurement: the coordination nodes take the base pose from /ground_truth/odom, standing for
# an external localization (laser localization, motion capture). Raw wheel odometry cannot see the
# obstacle: against the wall the stand-in's wheels keep spinning at the commanded speed, so wheel
# odometry reports a moving base that is standing still (and skid-steer slip drifts it by
# decimetres over E1). Remove the three remappings to run on wheel odometry, as on a robot without
# localization; the bag analysis then scores the true EE pose all the same.
graph:
  name: sim
  use_sim_time: true          # every node follows /clock from the stand-in
  ready_timeout: 60.0         # s, for every node to appear in the ROS graph
  stop_timeout: 5.0           # s, per step of SIGINT -> SIGTERM -> SIGKILL
  nodes:
    - name: pybullet_sim
      package: mm_sim_bridge
      executable: pybullet_sim
      module: mm_sim_bridge.node
      required: true          # no robot, no graph
      parameters:
        status_rate_hz: 20.0  # Hz (wall): /sim/status carries the obstacle state the analysis reads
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
        odom: ground_truth/odom     # base measurement: see the note at the top
    - name: perceptive_reference
      package: mm_coordination
      executable: perceptive_reference
      module: mm_coordination.nodes.perceptive_reference
      required: true
      remappings:
        odom: ground_truth/odom     # base measurement: see the note at the top
    - name: coordination_controller
      package: mm_coordination
      executable: coordination_controller
      module: mm_coordination.nodes.coordination_controller
      required: true
      remappings:
        odom: ground_truth/odom     # base measurement: see the note at the top
      parameters:
        method: perceptive    # perceptive | perceptive_paper | traditional
    - name: robot_view        # robot_description + live markers for RViz / Foxglove (mm/markers, odom frame)
      package: mm_bringup
      executable: robot_view
      module: mm_bringup.robot_view
      remappings:
        odom: ground_truth/odom     # draw the true base pose
    - name: joy_player        # `scripts/mm graph --joy none` leaves it out: your spaceball drives the robot
      package: mm_bringup
      executable: joy_player
      module: mm_bringup.joy_player
      parameters:
        profile: straight_line                     # E1-like: EE along world y
        profile_params: "{axis: 1, level: 0.5, start_delay: 2.0, duration: 10.0}"  # s, dimensionless level
        rate_hz: 50.0                              # Hz
        deadman_button: -1                         # -1: no button held
        on_end: zeros                              # keep sending a still puck at the end
