<?xml version="1.0"?>
<!--
  The paper's arm: PUMA 560 links 2 and 3 as a two-link arm in a vertical plane
  (robotmpc's reading notes, "Plant"). Uniform slender rods: m1 = 5.0 kg,
  m2 = 4.5 kg, l1 = l2 = 0.43 m, centre of mass at mid-length, inertia about the
  centre of mass m l^2 / 12 about the axes normal to the rod and none along it.

  Frames: each rod lies along its link's +x; the joints turn about -y, so a
  positive angle lifts the rod towards +z, against gravity (-z, URDF's usual
  up). In the paper's plane (x, y) with gravity along -y, q1 is link 1's angle
  from the horizontal and q2 link 2's angle relative to link 1, counter-clockwise
  positive. The effort limits are the paper's torque limits (eq. 19); the paper
  sets no position or velocity limits.
-->
<robot name="paper">
  <link name="base"/>
  <joint name="q1" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="90" velocity="50"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.07704166666666666" iyz="0" izz="0.07704166666666666"/>
    </inertial>
  </link>
  <joint name="q2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.43 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="15" velocity="50"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <mass value="4.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.0693375" iyz="0" izz="0.0693375"/>
    </inertial>
  </link>
</robot>
