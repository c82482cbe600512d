# E1 (seed paper Fig. 4): a straight EE line along world +y, lateral to the base heading (+x).
# Too long for the arm alone (reach ~1 m) and impossible for the nonholonomic base alone (it
# cannot move sideways): the base has to turn and drive while the arm bridges the start. The base
# is heavy and starts slowly (dead start + lag); an obstacle stops it at 6.5 s, removed at 8 s.
# Format: docs/scenarios.md.
scenario:
  name: e1_straight_line_obstacle
  description: >-
    EE straight along world +y (lateral to the base) at 0.1 m/s for about 1.6 m; base dead start
    0.6 s and lag 0.6 s; a wall just in front of the base from 6.5 s to 8.0 s.
  duration_s: 24.0                # s of sim time
  teleop:
    profile: straight_line        # mm_bringup.joy_profiles
    params: {axis: 1, level: 0.7, start_delay: 1.0, duration: 16.0, ramp: 0.5, tail: 1.0}  # axis index, Joy units, s
    rate_hz: 50.0                 # Hz, joy_player
    on_end: zeros                 # a still puck after the profile
    teleop: {}                    # spaceball_teleop defaults: 0.1 m/s at full deflection (0.7)
  initial:
    base_pose: [0.0, 0.0, 0.0]    # m, m, rad: facing +x
    arm_q: home                   # rad
  sim:
    base_lag_s: 0.6               # s, first-order lag of the wheel drive
    base_start_delay_s: 0.6       # s, dead start from rest
    base_wall_gap_m: 0.002        # m: the wall appears just ahead of the base, which it stops at 6.5 s
  plan: {}
  controller: {}
  events:                         # sim time [s]
    - {time_s: 6.5, action: block_base}
    - {time_s: 8.0, action: unblock_base}
