<?xml version="1.0"?>
<!-- A small tree exercising fixed-joint merging: a fixed mount off the root (merged into the base),
     a two-deep fixed chain on link1 (bracket, then a massless tool frame without <inertial>), a branch
     that starts from the fixed bracket, and revolute, prismatic and continuous joints. -->
<robot name="fixed_tree">
  <link name="world"/>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="3.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/>
    </inertial>
  </link>
  <joint name="mount" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0 0 0.5"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.05 0.01 0.12" rpy="0.3 -0.2 0.7"/>
      <mass value="2.0"/>
      <inertia ixx="0.03" ixy="0.001" ixz="-0.002" iyy="0.025" iyz="0.0015" izz="0.012"/>
    </inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.2" rpy="0.1 0.2 -0.3"/>
    <axis xyz="0 0 2"/>
    <limit lower="-2.5" upper="2.5" velocity="2.0" effort="40" acceleration="9.0"/>
    <dynamics damping="0.4" friction="0.25"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.1"/>
      <mass value="1.2"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <joint name="j2" type="prismatic">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.3 0 0.1" rpy="1.5707963267948966 0 0"/>
    <axis xyz="1 1 0"/>
    <limit lower="-0.1" upper="0.3" velocity="0.5" effort="100"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.02 0.03 0.04"/>
      <mass value="0.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <joint name="j3" type="continuous">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0.1 0" rpy="0 -0.4 0"/>
    <axis xyz="0 1 0"/>
    <limit velocity="3.0" effort="5"/>
  </joint>
  <link name="bracket">
    <inertial>
      <origin xyz="0.01 -0.02 0.03" rpy="-0.5 0.4 1.1"/>
      <mass value="0.8"/>
      <inertia ixx="0.004" ixy="0.0002" ixz="0" iyy="0.005" iyz="-0.0001" izz="0.006"/>
    </inertial>
  </link>
  <joint name="f1" type="fixed">
    <parent link="link1"/>
    <child link="bracket"/>
    <origin xyz="-0.1 0.05 0.25" rpy="0.6 0.1 -0.9"/>
  </joint>
  <link name="tool"/>
  <joint name="f2" type="fixed">
    <parent link="bracket"/>
    <child link="tool"/>
    <origin xyz="0 0 0.1"/>
  </joint>
  <link name="payload">
    <inertial>
      <origin xyz="0.0 0.0 0.02"/>
      <mass value="0.4"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0008"/>
    </inertial>
  </link>
  <joint name="f3" type="fixed">
    <parent link="tool"/>
    <child link="payload"/>
    <origin xyz="0.02 0 0.05" rpy="0 1.2 0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.1 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="j4" type="revolute">
    <parent link="bracket"/>
    <child link="link4"/>
    <origin xyz="0.05 0.0 0.02" rpy="0.2 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" velocity="1.5" effort="8"/>
  </joint>
</robot>
