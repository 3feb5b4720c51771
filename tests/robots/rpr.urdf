<?xml version="1.0"?>
<!-- A test arm for the URDF reader and the rigid-body model: a revolute, a prismatic and a
     continuous joint, with rpy offsets, off-axis centres of mass, full inertia tensors with
     rotated inertial frames, a fixed link between two chain joints, a massless frame and a
     locked branch (a "gripper" slide). pinocchio reads the same file in tests/test_robots.py. -->
<robot name="rpr">
  <link name="world"/>
  <joint name="mount" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.1 0.2 0.3"/>
  </joint>
  <link name="base">
    <inertial><mass value="2.0"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper"/>
    <origin xyz="0 0 0.25" rpy="0 0 0.4"/>
    <axis xyz="0 0.6 0.8"/>
    <limit effort="60" lower="-2.5" upper="2.5" velocity="3"/>
    <dynamics damping="0.2" friction="0.1"/>
  </joint>
  <link name="upper">
    <inertial>
      <origin xyz="0.05 0.12 0.02" rpy="0.3 -0.2 0.5"/>
      <mass value="3.2"/>
      <inertia ixx="0.05" ixy="0.004" ixz="-0.003" iyy="0.06" iyz="0.002" izz="0.03"/>
    </inertial>
  </link>
  <joint name="upper_to_sleeve" type="fixed">
    <parent link="upper"/>
    <child link="sleeve"/>
    <origin xyz="0.0 0.3 0.05" rpy="-0.7 0.1 0"/>
  </joint>
  <link name="sleeve">
    <inertial>
      <origin xyz="0 0.02 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="sleeve"/>
    <child link="rod"/>
    <origin xyz="0 0.05 0" rpy="0.2 0 -0.3"/>
    <axis xyz="1 1 0"/>
    <limit effort="200" lower="-0.1" upper="0.2" velocity="0.5"/>
  </joint>
  <link name="rod">
    <inertial>
      <origin xyz="0.1 0 0.01" rpy="0 0.4 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.001" ixy="0.0001" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
  </link>
  <joint name="wrist" type="continuous">
    <parent link="rod"/>
    <child link="hand"/>
    <origin xyz="0.2 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="10" velocity="6"/>
  </joint>
  <link name="hand">
    <inertial>
      <origin xyz="0.01 -0.02 0.04" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.002" ixy="0.0002" ixz="0.0001" iyy="0.003" iyz="-0.0001" izz="0.0015"/>
    </inertial>
  </link>
  <joint name="tool_frame" type="fixed">
    <parent link="hand"/>
    <child link="tool"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
  <joint name="grip" type="prismatic">
    <parent link="hand"/>
    <child link="jaw"/>
    <origin xyz="0 0.03 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="30" lower="0" upper="0.04" velocity="0.1"/>
  </joint>
  <link name="jaw">
    <inertial>
      <origin xyz="0 0.01 0.01" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
</robot>
