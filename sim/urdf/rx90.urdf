<?xml version="1.0"?>
<!-- A Staubli RX90-like six-axis arm (RX90B modified DH dimensions): shoulder 0.42 m above the
     base, upper arm a2 = 0.45 m, forearm d4 = 0.45 m from elbow to wrist centre, flange 0.085 m
     beyond the wrist centre, joint limits +-160, +-137.5, +-142.5, +-270, -105/+120, +-270 deg.
     camera_optical sits at the flange: z forward along the flange axis (optical convention). -->
<robot name="rx90">
  <link name="base_link"><inertial><mass value="20"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
      <visual><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.14" length="0.3"/></geometry><material name="m"><color rgba="0.3 0.3 0.3 1"/></material></visual>
      <collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.14" length="0.3"/></geometry></collision>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 0.30" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.792527" upper="2.792527" effort="100" velocity="2.0"/>
  </joint>
  <link name="link_1"><inertial><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
      <visual><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.11" length="0.12"/></geometry><material name="m"><color rgba="0.85 0.55 0.15 1"/></material></visual>
      <collision><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.11" length="0.12"/></geometry></collision>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.399828" upper="2.399828" effort="100" velocity="2.0"/>
  </joint>
  <link name="link_2"><inertial><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
      <visual><origin xyz="0 0 0.225"/><geometry><cylinder radius="0.06" length="0.45"/></geometry><material name="m"><color rgba="0.85 0.55 0.15 1"/></material></visual>
      <collision><origin xyz="0 0 0.225"/><geometry><cylinder radius="0.06" length="0.45"/></geometry></collision>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0 0 0.45" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.487094" upper="2.487094" effort="100" velocity="2.0"/>
  </joint>
  <link name="link_3"><inertial><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
      <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.055" length="0.1"/></geometry><material name="m"><color rgba="0.85 0.55 0.15 1"/></material></visual>
      <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.055" length="0.1"/></geometry></collision>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-4.712389" upper="4.712389" effort="100" velocity="2.0"/>
  </joint>
  <link name="link_4"><inertial><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
      <visual><origin xyz="0 0 0.175"/><geometry><cylinder radius="0.045" length="0.35"/></geometry><material name="m"><color rgba="0.85 0.55 0.15 1"/></material></visual>
      <collision><origin xyz="0 0 0.175"/><geometry><cylinder radius="0.045" length="0.35"/></geometry></collision>
  </link>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0 0 0.35" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.832596" upper="2.094395" effort="100" velocity="2.0"/>
  </joint>
  <link name="link_5"><inertial><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
      <visual><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.04" length="0.05"/></geometry><material name="m"><color rgba="0.85 0.55 0.15 1"/></material></visual>
      <collision><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.04" length="0.05"/></geometry></collision>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-4.712389" upper="4.712389" effort="100" velocity="2.0"/>
  </joint>
  <link name="link_6"><inertial><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
      <visual><origin xyz="0 0 0.0175"/><geometry><cylinder radius="0.03" length="0.035"/></geometry><material name="m"><color rgba="0.85 0.55 0.15 1"/></material></visual>
      <collision><origin xyz="0 0 0.0175"/><geometry><cylinder radius="0.03" length="0.035"/></geometry></collision>
  </link>
  <joint name="camera_joint" type="fixed">
    <parent link="link_6"/><child link="camera_optical"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/>
  </joint>
  <link name="camera_optical">
    <inertial><mass value="0.1"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
  </link>
</robot>
