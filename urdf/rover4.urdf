<?xml version="1.0"?>
<!-- rover4: four-wheel independent drive and steer test bed. Numbers and sources: urdf/README.md -->
<robot name="rover4">
  <material name="body"><color rgba="0.80 0.80 0.78 1"/></material>
  <material name="strut"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="tyre"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="hub"><color rgba="0.85 0.55 0.10 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="28.2"/>
      <inertia ixx="0.3384" ixy="0" ixz="0" iyy="0.87984" iyz="0" izz="1.15056"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.6 0.36 0.12"/></geometry>
      <material name="body"/>
    </visual>
    <visual>
      <origin xyz="0.3 0.2275 -0.0739716" rpy="0 0 0"/>
      <geometry><box size="0.05 0.125 0.03"/></geometry>
      <material name="strut"/>
    </visual>
    <visual>
      <origin xyz="0.3 -0.2275 -0.0739716" rpy="0 0 0"/>
      <geometry><box size="0.05 0.125 0.03"/></geometry>
      <material name="strut"/>
    </visual>
    <visual>
      <origin xyz="-0.3 0.2275 -0.0739716" rpy="0 0 0"/>
      <geometry><box size="0.05 0.125 0.03"/></geometry>
      <material name="strut"/>
    </visual>
    <visual>
      <origin xyz="-0.3 -0.2275 -0.0739716" rpy="0 0 0"/>
      <geometry><box size="0.05 0.125 0.03"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <link name="front_left_steer_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000883333" ixy="0" ixz="0" iyy="0.000883333" iyz="0" izz="0.000133333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.1"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="front_left_steer_joint" type="revolute">
    <parent link="base_link"/>
    <child link="front_left_steer_link"/>
    <origin xyz="0.3 0.275 -0.0739716" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="10" velocity="1"/>
  </joint>
  <link name="front_left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00364" ixy="0" ixz="0" iyy="0.00486" iyz="0" izz="0.00364"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.09" length="0.11"/></geometry>
      <material name="tyre"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.144 0.1122 0.018"/></geometry>
      <material name="hub"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.09" length="0.11"/></geometry>
    </collision>
  </link>
  <joint name="front_left_drive_joint" type="continuous">
    <parent link="front_left_steer_link"/>
    <child link="front_left_wheel"/>
    <origin xyz="0 0 -0.07" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
  <link name="front_right_steer_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000883333" ixy="0" ixz="0" iyy="0.000883333" iyz="0" izz="0.000133333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.1"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="front_right_steer_joint" type="revolute">
    <parent link="base_link"/>
    <child link="front_right_steer_link"/>
    <origin xyz="0.3 -0.275 -0.0739716" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="10" velocity="1"/>
  </joint>
  <link name="front_right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00364" ixy="0" ixz="0" iyy="0.00486" iyz="0" izz="0.00364"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.09" length="0.11"/></geometry>
      <material name="tyre"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.144 0.1122 0.018"/></geometry>
      <material name="hub"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.09" length="0.11"/></geometry>
    </collision>
  </link>
  <joint name="front_right_drive_joint" type="continuous">
    <parent link="front_right_steer_link"/>
    <child link="front_right_wheel"/>
    <origin xyz="0 0 -0.07" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
  <link name="rear_left_steer_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000883333" ixy="0" ixz="0" iyy="0.000883333" iyz="0" izz="0.000133333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.1"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="rear_left_steer_joint" type="revolute">
    <parent link="base_link"/>
    <child link="rear_left_steer_link"/>
    <origin xyz="-0.3 0.275 -0.0739716" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="10" velocity="1"/>
  </joint>
  <link name="rear_left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00364" ixy="0" ixz="0" iyy="0.00486" iyz="0" izz="0.00364"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.09" length="0.11"/></geometry>
      <material name="tyre"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.144 0.1122 0.018"/></geometry>
      <material name="hub"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.09" length="0.11"/></geometry>
    </collision>
  </link>
  <joint name="rear_left_drive_joint" type="continuous">
    <parent link="rear_left_steer_link"/>
    <child link="rear_left_wheel"/>
    <origin xyz="0 0 -0.07" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
  <link name="rear_right_steer_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000883333" ixy="0" ixz="0" iyy="0.000883333" iyz="0" izz="0.000133333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.1"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="rear_right_steer_joint" type="revolute">
    <parent link="base_link"/>
    <child link="rear_right_steer_link"/>
    <origin xyz="-0.3 -0.275 -0.0739716" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="10" velocity="1"/>
  </joint>
  <link name="rear_right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00364" ixy="0" ixz="0" iyy="0.00486" iyz="0" izz="0.00364"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.09" length="0.11"/></geometry>
      <material name="tyre"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.144 0.1122 0.018"/></geometry>
      <material name="hub"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.09" length="0.11"/></geometry>
    </collision>
  </link>
  <joint name="rear_right_drive_joint" type="continuous">
    <parent link="rear_right_steer_link"/>
    <child link="rear_right_wheel"/>
    <origin xyz="0 0 -0.07" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
</robot>
