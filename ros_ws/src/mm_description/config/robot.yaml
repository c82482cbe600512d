# Robot parameters that are not geometry. Geometry (wheel radius, track, wheelbase, arm mounting
# offset, joint limits) is read from urdf/mm.urdf by mm_description.robot_params(); it is never
# restated here. Units are SI (REP-103).
robot:
  urdf: mm.urdf                 # file under share/mm_description/urdf
  base_link: base_link
  arm_base_link: arm_base_link
  ee_link: ee_link
  left_wheel_joints: [front_left_wheel_joint, rear_left_wheel_joint]
  right_wheel_joints: [front_right_wheel_joint, rear_right_wheel_joint]
  arm_joints: [arm_joint_1, arm_joint_2, arm_joint_3, arm_joint_4, arm_joint_5, arm_joint_6, arm_joint_7]
  slip_factor: 1.5              # chi, effective track / geometric track (Mandow et al. 2007), >= 1
  base_max_linear_mps: 0.5      # m/s, operating cap (hardware cap is about 3.5 m/s)
  base_max_angular_radps: 0.8   # rad/s, operating cap
  base_max_linear_accel_mps2: 0.5    # m/s^2
  base_max_angular_accel_radps2: 1.0 # rad/s^2
  arm_max_joint_accel_radps2: 4.0    # rad/s^2
  # A comfortable, non-singular start: the arm reaches forward and down over the deck front.
  arm_home: [0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0]   # rad
