<?xml version="1.0"?>
<!-- two_finger: the paper's two-finger gripper, l1=0.03 m, l2=0.02 m, l3=0.015 m, round fingertips r=0.003 m; made by graspopt.two_finger.two_finger_urdf -->
<robot name="two_finger">
  <material name="palm_grey"><color rgba="0.55 0.57 0.62 1"/></material>
  <material name="finger_blue"><color rgba="0.20 0.40 0.80 1"/></material>
  <material name="knuckle_dark"><color rgba="0.15 0.15 0.18 1"/></material>
  <link name="palm">
    <inertial><origin xyz="0 0 -0.003" rpy="0 0 0"/><mass value="0.05"/><inertia ixx="1.5e-06" iyy="2.175e-05" izz="2.295e-05" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.072 0.018 0.006"/></geometry><material name="palm_grey"/></visual>
    <collision><origin xyz="0 0 -0.003" rpy="0 0 0"/><geometry><box size="0.072 0.018 0.006"/></geometry></collision>
  </link>
  <joint name="finger_1_joint_1" type="revolute">
    <parent link="palm"/><child link="finger_1_base"/>
    <origin xyz="0.03 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="0.5" velocity="3.0"/>
  </joint>
  <link name="finger_1_base">
    <inertial><mass value="0.005"/><inertia ixx="1e-07" iyy="1e-07" izz="1e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><sphere radius="0.0039"/></geometry><material name="knuckle_dark"/></visual>
    <collision><geometry><sphere radius="0.0039"/></geometry></collision>
  </link>
  <joint name="finger_1_joint_2" type="revolute">
    <parent link="finger_1_base"/><child link="finger_1_proximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="0.5" velocity="3.0"/>
  </joint>
  <link name="finger_1_proximal">
    <inertial><origin xyz="0 0 0.01" rpy="0 0 0"/><mass value="0.01"/><inertia ixx="3.55833e-07" iyy="3.55833e-07" izz="4.5e-08" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><cylinder radius="0.003" length="0.02"/></geometry><material name="finger_blue"/></visual>
    <collision><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><cylinder radius="0.003" length="0.02"/></geometry></collision>
  </link>
  <joint name="finger_1_joint_3" type="revolute">
    <parent link="finger_1_proximal"/><child link="finger_1_distal"/>
    <origin xyz="0 0 0.02" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2" upper="2" effort="0.3" velocity="3.0"/>
  </joint>
  <link name="finger_1_distal">
    <inertial><origin xyz="0 0 0.0075" rpy="0 0 0"/><mass value="0.008"/><inertia ixx="1.68e-07" iyy="1.68e-07" izz="3.6e-08" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.0075" rpy="0 0 0"/><geometry><cylinder radius="0.003" length="0.015"/></geometry><material name="finger_blue"/></visual>
    <visual><origin xyz="0 0 0.015" rpy="0 0 0"/><geometry><sphere radius="0.003"/></geometry><material name="finger_blue"/></visual>
    <collision><origin xyz="0 0 0.0075" rpy="0 0 0"/><geometry><cylinder radius="0.003" length="0.015"/></geometry></collision>
    <collision><origin xyz="0 0 0.015" rpy="0 0 0"/><geometry><sphere radius="0.003"/></geometry></collision>
  </link>
  <joint name="finger_1_tip_joint" type="fixed">
    <parent link="finger_1_distal"/><child link="finger_1_tip"/>
    <origin xyz="0 0 0.015" rpy="0 0 0"/>
  </joint>
  <link name="finger_1_tip"/>
  <joint name="finger_2_joint_1" type="revolute">
    <parent link="palm"/><child link="finger_2_base"/>
    <origin xyz="-0.03 0 0" rpy="0 0 3.1415926535897931"/><axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="0.5" velocity="3.0"/>
  </joint>
  <link name="finger_2_base">
    <inertial><mass value="0.005"/><inertia ixx="1e-07" iyy="1e-07" izz="1e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><sphere radius="0.0039"/></geometry><material name="knuckle_dark"/></visual>
    <collision><geometry><sphere radius="0.0039"/></geometry></collision>
  </link>
  <joint name="finger_2_joint_2" type="revolute">
    <parent link="finger_2_base"/><child link="finger_2_proximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="0.5" velocity="3.0"/>
  </joint>
  <link name="finger_2_proximal">
    <inertial><origin xyz="0 0 0.01" rpy="0 0 0"/><mass value="0.01"/><inertia ixx="3.55833e-07" iyy="3.55833e-07" izz="4.5e-08" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><cylinder radius="0.003" length="0.02"/></geometry><material name="finger_blue"/></visual>
    <collision><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><cylinder radius="0.003" length="0.02"/></geometry></collision>
  </link>
  <joint name="finger_2_joint_3" type="revolute">
    <parent link="finger_2_proximal"/><child link="finger_2_distal"/>
    <origin xyz="0 0 0.02" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2" upper="2" effort="0.3" velocity="3.0"/>
  </joint>
  <link name="finger_2_distal">
    <inertial><origin xyz="0 0 0.0075" rpy="0 0 0"/><mass value="0.008"/><inertia ixx="1.68e-07" iyy="1.68e-07" izz="3.6e-08" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.0075" rpy="0 0 0"/><geometry><cylinder radius="0.003" length="0.015"/></geometry><material name="finger_blue"/></visual>
    <visual><origin xyz="0 0 0.015" rpy="0 0 0"/><geometry><sphere radius="0.003"/></geometry><material name="finger_blue"/></visual>
    <collision><origin xyz="0 0 0.0075" rpy="0 0 0"/><geometry><cylinder radius="0.003" length="0.015"/></geometry></collision>
    <collision><origin xyz="0 0 0.015" rpy="0 0 0"/><geometry><sphere radius="0.003"/></geometry></collision>
  </link>
  <joint name="finger_2_tip_joint" type="fixed">
    <parent link="finger_2_distal"/><child link="finger_2_tip"/>
    <origin xyz="0 0 0.015" rpy="0 0 0"/>
  </joint>
  <link name="finger_2_tip"/>
</robot>
