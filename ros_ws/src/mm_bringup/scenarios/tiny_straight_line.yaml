# A few seconds of E1-like motion without obstacles: the smoke test of the runners (format:
# docs/scenarios.md).
scenario:
  name: tiny_straight_line
  description: EE along world +y at 0.1 m/s for about 0.25 m; no events.
  duration_s: 6.0                 # s of sim time (2 s of margin: the recorder can take ~2 s to match a new topic on a loaded box)
  teleop:
    profile: straight_line
    params: {axis: 1, level: 0.7, start_delay: 2.0, duration: 2.5, ramp: 0.3, tail: 0.5}  # Joy units, s
    rate_hz: 50.0                 # Hz
  initial:
    base_pose: [0.0, 0.0, 0.0]    # m, m, rad
    arm_q: home
  sim:
    base_lag_s: 0.6               # s
    base_start_delay_s: 0.6       # s
