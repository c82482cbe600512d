<?xml version="1.0"?>
<!-- mm: Segway RMP 440LE-like 4-wheel skid-steer base carrying a Schunk LWA3-like 7-DOF arm.
     Plain URDF (no xacro), the single source of the robot geometry: mm_description.robot_params()
     reads wheel radius, track, wheelbase and the arm mounting offset from this file.
     Frames follow REP-103 (x forward, y left, z up; SI units) and REP-105 (base_link).
     base_link is the horizontal centre of the platform, on the ground plane (z = 0).
     Provenance of every number: ../README.md. -->
<robot name="mm">
  <material name="dark"><color rgba="0.2 0.2 0.2 1"/></material>
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="blue"><color rgba="0.15 0.35 0.75 1"/></material>
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <geometry><box size="0.9 0.5 0.35"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <geometry><box size="0.9 0.5 0.35"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <mass value="90.0"/>
      <inertia ixx="2.79375" ixy="0" ixz="0" iyy="6.99375" iyz="0" izz="7.95"/>
    </inertial>
  </link>
  <link name="front_left_wheel_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.267" length="0.12"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.267" length="0.12"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.076089" ixy="0" ixz="0" iyy="0.142578" iyz="0" izz="0.076089"/>
    </inertial>
  </link>
  <joint name="front_left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="front_left_wheel_link"/>
    <origin xyz="0.28575 0.3368 0.267" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="80.0" velocity="13.1"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rear_left_wheel_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.267" length="0.12"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.267" length="0.12"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.076089" ixy="0" ixz="0" iyy="0.142578" iyz="0" izz="0.076089"/>
    </inertial>
  </link>
  <joint name="rear_left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="rear_left_wheel_link"/>
    <origin xyz="-0.28575 0.3368 0.267" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="80.0" velocity="13.1"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="front_right_wheel_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.267" length="0.12"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.267" length="0.12"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.076089" ixy="0" ixz="0" iyy="0.142578" iyz="0" izz="0.076089"/>
    </inertial>
  </link>
  <joint name="front_right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="front_right_wheel_link"/>
    <origin xyz="0.28575 -0.3368 0.267" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="80.0" velocity="13.1"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rear_right_wheel_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.267" length="0.12"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.267" length="0.12"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.076089" ixy="0" ixz="0" iyy="0.142578" iyz="0" izz="0.076089"/>
    </inertial>
  </link>
  <joint name="rear_right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="rear_right_wheel_link"/>
    <origin xyz="-0.28575 -0.3368 0.267" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="80.0" velocity="13.1"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_base_link">
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.04"/></geometry>
      <material name="blue"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.00433333" ixy="0" ixz="0" iyy="0.00433333" iyz="0" izz="0.008"/>
    </inertial>
  </link>
  <joint name="arm_mount_joint" type="fixed">
    <parent link="base_link"/>
    <child link="arm_base_link"/>
    <origin xyz="0.2 0 0.565" rpy="0 0 0"/>
  </joint>
  <link name="arm_link_1">
    <visual>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.25"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.25"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0257333" ixy="0" ixz="0" iyy="0.0257333" iyz="0" izz="0.0098"/>
    </inertial>
  </link>
  <joint name="arm_joint_1" type="revolute">
    <parent link="arm_base_link"/>
    <child link="arm_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="150.0" velocity="2.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_link_2">
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.0153635" ixy="0" ixz="0" iyy="0.0153635" iyz="0" izz="0.00739375"/>
    </inertial>
  </link>
  <joint name="arm_joint_2" type="revolute">
    <parent link="arm_link_1"/>
    <child link="arm_link_2"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.97" upper="1.97" effort="150.0" velocity="2.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_link_3">
    <visual>
      <origin xyz="0 0 0.104" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.208"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.104" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.208"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.104" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.0157687" ixy="0" ixz="0" iyy="0.0157687" iyz="0" izz="0.0063"/>
    </inertial>
  </link>
  <joint name="arm_joint_3" type="revolute">
    <parent link="arm_link_2"/>
    <child link="arm_link_3"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="80.0" velocity="2.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_link_4">
    <visual>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.16"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.16"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.00866875" ixy="0" ixz="0" iyy="0.00866875" iyz="0" izz="0.0045375"/>
    </inertial>
  </link>
  <joint name="arm_joint_4" type="revolute">
    <parent link="arm_link_3"/>
    <child link="arm_link_4"/>
    <origin xyz="0 0 0.208" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.97" upper="1.97" effort="80.0" velocity="2.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_link_5">
    <visual>
      <origin xyz="0 0 0.07825" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1565"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.07825" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1565"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.07825" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.00799806" ixy="0" ixz="0" iyy="0.00799806" iyz="0" izz="0.00375"/>
    </inertial>
  </link>
  <joint name="arm_joint_5" type="revolute">
    <parent link="arm_link_4"/>
    <child link="arm_link_5"/>
    <origin xyz="0 0 0.16" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="40.0" velocity="2.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_link_6">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.00334896" ixy="0" ixz="0" iyy="0.00334896" iyz="0" izz="0.00253125"/>
    </inertial>
  </link>
  <joint name="arm_joint_6" type="revolute">
    <parent link="arm_link_5"/>
    <child link="arm_link_6"/>
    <origin xyz="0 0 0.1565" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.97" upper="1.97" effort="40.0" velocity="2.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_link_7">
    <visual>
      <origin xyz="0 0 0.04635" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.0927"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04635" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.0927"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.04635" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.00167416" ixy="0" ixz="0" iyy="0.00167416" iyz="0" izz="0.0012"/>
    </inertial>
  </link>
  <joint name="arm_joint_7" type="revolute">
    <parent link="arm_link_6"/>
    <child link="arm_link_7"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="20.0" velocity="2.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="ee_link">
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.03"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.00015" iyz="0" izz="0.000225"/>
    </inertial>
  </link>
  <joint name="ee_joint" type="fixed">
    <parent link="arm_link_7"/>
    <child link="ee_link"/>
    <origin xyz="0 0 0.0927" rpy="0 0 0"/>
  </joint>
</robot>
