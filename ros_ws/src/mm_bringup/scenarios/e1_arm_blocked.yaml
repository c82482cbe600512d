# E1 with the arm blocked instead of the base: a slab across the EE's path from 6.5 s to 8 s.
# The mirror of E1's base block: the arm is stopped and both must wait, then resume by themselves
# when the slab goes. Format: docs/scenarios.md.
scenario:
  name: e1_arm_blocked
  description: >-
    EE straight along world +y (lateral to the base) at 0.1 m/s for about 1.6 m; base dead start
    0.6 s and lag 0.6 s; a slab across the EE's motion from 6.5 s to 8.0 s.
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
  plan: {}
  controller: {}
  events:                         # sim time [s]
    - {time_s: 6.5, action: block_arm}
    - {time_s: 8.0, action: unblock_arm}
