# E2 with another operator: the seeded human-like stream of E2 with seed 3 instead of 7 (large
# changes of speed and direction, pauses, cross-talk). The base starts slowly as in E1; no
# obstacles. Format: docs/scenarios.md.
scenario:
  name: e2_seed_3
  description: >-
    Seeded human-like spaceball stream (seed 3, 24 s): smooth 0.4-3 s segments, one or two
    dominant axes among x, y, z and yaw, pauses; EE speed up to 0.1 m/s and 0.3 rad/s.
  duration_s: 28.0                # s of sim time
  teleop:
    profile: seeded_human         # mm_bringup.joy_profiles
    params: {seed: 3, duration: 24.0, max_level: 0.6, segment_min: 0.4, segment_max: 3.0, pause_probability: 0.2}  # s, Joy units
    rate_hz: 50.0                 # Hz, joy_player
    on_end: zeros
    teleop: {}                    # spaceball_teleop defaults: 0.1 m/s, 0.3 rad/s at full deflection
  initial:
    base_pose: [0.0, 0.0, 0.0]    # m, m, rad
    arm_q: home                   # rad
  sim:
    base_lag_s: 0.6               # s, first-order lag of the wheel drive
    base_start_delay_s: 0.6       # s, dead start from rest
  plan: {}
  controller: {}
  events: []
