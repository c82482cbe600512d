# spaceball_teleop: /spacenav/joy (sensor_msgs/Joy) -> /mm/ee_twist_desired (geometry_msgs/TwistStamped).
# Spacenav axes are [lin x, lin y, lin z, ang x, ang y, ang z], scaled 1/512 (real range about +-0.7).
# Floating-point parameters must be written with a decimal point (declared as doubles).
spaceball_teleop:
  ros__parameters:
    rate_hz: 50.0                     # Hz, output rate (zeros are repeated, not sent once)
    status_rate_hz: 2.0               # Hz, /mm/teleop/status (diagnostic_msgs/DiagnosticArray)
    refuse_multiple_publishers: true  # zero output while two nodes publish /spacenav/joy
    axis_map: [0, 1, 2, 3, 4, 5]      # Joy axis index for [vx, vy, vz, wx, wy, wz]
    axis_signs: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # +1 / -1 per output axis
    axis_gains: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # fraction of the cap per output axis, 0 disables
    full_deflection: 0.7              # Joy units, raw value that commands full speed (1.4 is clamped)
    deadband: 0.05                    # Joy units, magnitude read as zero
    max_linear_mps: 0.1               # m/s, linear speed at full deflection, and cap on the norm
    max_angular_radps: 0.3            # rad/s, angular speed at full deflection, and cap on the norm
    frame: odom                       # odom (world) or ee_link (tool)
    dominant_axis: false              # keep only the most deflected axis
    lowpass_time_constant_s: 0.05     # s, first-order low-pass, 0 = off
    max_linear_accel_mps2: 0.5        # m/s^2, slew-rate limit on the linear twist
    max_angular_accel_radps2: 1.5     # rad/s^2, slew-rate limit on the angular twist
    deadman: none                     # none | hold (button held) | toggle (each press toggles)
    deadman_button: 0                 # button index for hold / toggle
    stale_timeout_s: 0.25             # s, no Joy for this long gives zero (a zero stream is not stale)
