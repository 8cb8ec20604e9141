<?xml version="1.0"?>
<!-- rocker_bogie6: six-wheel rocker-bogie rover with a differential (mimic tag, modelled by penalty). Numbers: urdf/README.md -->
<robot name="rocker_bogie6">
  <material name="body"><color rgba="0.80 0.80 0.78 1"/></material>
  <material name="strut"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="tyre"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="hub"><color rgba="0.85 0.55 0.10 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="27.6"/>
      <inertia ixx="0.41308" ixy="0" ixz="0" iyy="0.62008" iyz="0" izz="0.943"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.5 0.4 0.14"/></geometry>
      <material name="body"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.52 0.04"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <link name="left_rocker">
    <inertial>
      <origin xyz="0.075 0 -0.03" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.000416667" ixy="0" ixz="0" iyy="0.0419333" iyz="0" izz="0.0418167"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.32 0.03 0.03"/></geometry>
      <material name="strut"/>
    </visual>
    <visual>
      <origin xyz="-0.075 0 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.17 0.03 0.03"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="left_rocker_joint" type="revolute">
    <parent link="base_link"/>
    <child link="left_rocker"/>
    <origin xyz="0 0.26 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0.6" effort="0" velocity="10"/>
  </joint>
  <link name="left_bogie">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.000225" ixy="0" ixz="0" iyy="0.0201125" iyz="0" izz="0.0201125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.42 0.03 0.03"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="left_bogie_joint" type="revolute">
    <parent link="left_rocker"/>
    <child link="left_bogie"/>
    <origin xyz="-0.15 0 -0.08" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0.6" effort="0" velocity="10"/>
  </joint>
  <link name="front_left_steer_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000683333" ixy="0" ixz="0" iyy="0.000683333" iyz="0" izz="6e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.1"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="front_left_steer_joint" type="revolute">
    <parent link="left_rocker"/>
    <child link="front_left_steer_link"/>
    <origin xyz="0.3 0.09 -0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="10" velocity="1"/>
  </joint>
  <link name="front_left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00303333" ixy="0" ixz="0" iyy="0.00405" iyz="0" izz="0.00303333"/>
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
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
  <link name="middle_left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00303333" ixy="0" ixz="0" iyy="0.00405" iyz="0" izz="0.00303333"/>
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
  <joint name="middle_left_drive_joint" type="continuous">
    <parent link="left_bogie"/>
    <child link="middle_left_wheel"/>
    <origin xyz="0.2 0.09 -0.08" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
  <link name="rear_left_steer_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="6e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.05"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="rear_left_steer_joint" type="revolute">
    <parent link="left_bogie"/>
    <child link="rear_left_steer_link"/>
    <origin xyz="-0.2 0.09 -0.03" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="10" velocity="1"/>
  </joint>
  <link name="rear_left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00303333" ixy="0" ixz="0" iyy="0.00405" iyz="0" izz="0.00303333"/>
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
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
  <link name="right_rocker">
    <inertial>
      <origin xyz="0.075 0 -0.03" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.000416667" ixy="0" ixz="0" iyy="0.0419333" iyz="0" izz="0.0418167"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.32 0.03 0.03"/></geometry>
      <material name="strut"/>
    </visual>
    <visual>
      <origin xyz="-0.075 0 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.17 0.03 0.03"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="right_rocker_joint" type="revolute">
    <parent link="base_link"/>
    <child link="right_rocker"/>
    <origin xyz="0 -0.26 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0.6" effort="0" velocity="10"/>
    <mimic joint="left_rocker_joint" multiplier="-1" offset="0"/>
  </joint>
  <link name="right_bogie">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.000225" ixy="0" ixz="0" iyy="0.0201125" iyz="0" izz="0.0201125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.42 0.03 0.03"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="right_bogie_joint" type="revolute">
    <parent link="right_rocker"/>
    <child link="right_bogie"/>
    <origin xyz="-0.15 0 -0.08" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0.6" effort="0" velocity="10"/>
  </joint>
  <link name="front_right_steer_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000683333" ixy="0" ixz="0" iyy="0.000683333" iyz="0" izz="6e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.1"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="front_right_steer_joint" type="revolute">
    <parent link="right_rocker"/>
    <child link="front_right_steer_link"/>
    <origin xyz="0.3 -0.09 -0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="10" velocity="1"/>
  </joint>
  <link name="front_right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00303333" ixy="0" ixz="0" iyy="0.00405" iyz="0" izz="0.00303333"/>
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
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
  <link name="middle_right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00303333" ixy="0" ixz="0" iyy="0.00405" iyz="0" izz="0.00303333"/>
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
  <joint name="middle_right_drive_joint" type="continuous">
    <parent link="right_bogie"/>
    <child link="middle_right_wheel"/>
    <origin xyz="0.2 -0.09 -0.08" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
  <link name="rear_right_steer_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="6e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.05"/></geometry>
      <material name="strut"/>
    </visual>
  </link>
  <joint name="rear_right_steer_joint" type="revolute">
    <parent link="right_bogie"/>
    <child link="rear_right_steer_link"/>
    <origin xyz="-0.2 -0.09 -0.03" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="10" velocity="1"/>
  </joint>
  <link name="rear_right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00303333" ixy="0" ixz="0" iyy="0.00405" iyz="0" izz="0.00303333"/>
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
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="2"/>
  </joint>
</robot>
