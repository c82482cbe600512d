# Parameters of the pybullet_sim node (mm_sim_bridge.node). Robot geometry and limits are not
# here: they come from mm_description (urdf/mm.urdf, config/robot.yaml).
pybullet_sim:
  ros__parameters:
    real_time_factor: 1.0        # sim time / wall time; 0 = as fast as possible
    physics_rate_hz: 1000.0      # Hz, physics step
    actuator_rate_hz: 200.0      # Hz, actuator models / motor targets / odometry; divides physics rate
    state_rate_hz: 100.0         # Hz (sim time), /joint_states, /odom, /ground_truth/odom
    clock_period_s: 0.005        # s (sim time), /clock period
    status_rate_hz: 1.0          # Hz (wall), /sim/status
    tick_period_s: 0.005         # s (wall), timer that steps the physics
    base_cmd_timeout_s: 0.5      # s (sim time), stale /cmd_vel -> zero
    arm_cmd_timeout_s: 0.1       # s (sim time), stale arm command -> zero
    step_hang_timeout_s: 2.0     # s (wall), a physics step longer than this latches a fault
    base_lag_s: 0.5              # s, wheel drive first-order lag
    base_start_delay_s: 0.3      # s, wheel drive dead start from rest
    arm_time_constant_s: 0.03    # s, arm joint velocity loops
    wheel_friction: 0.6          # -, wheel-ground Coulomb friction
    initial_x_m: 0.0             # m
    initial_y_m: 0.0             # m
    initial_yaw_rad: 0.0         # rad
    initial_arm_q: [0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0]   # rad; the node's default is robot_params().arm_home
    event_schedule_file: ""      # path of a YAML event schedule ('' = none)
    gui: false                   # PyBullet GUI instead of DIRECT
    fault_injection: ""          # test hook: '' | 'raise' | 'hang'
