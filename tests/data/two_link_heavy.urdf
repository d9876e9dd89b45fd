<?xml version="1.0"?>
<!--
  The planar two-link arm of Wang & Wang (Symmetry 2025, 17(9), 1547), docs/method.md §7.
  Point masses at the link tips: m1 = 10 kg, m2 = 1 kg, r1 = r2 = 1 m.
  The arm moves in the x-z plane; q is measured from the horizontal (x axis), positive
  upwards, so the joint axes are -y. Gravity (paper: 9.8 m/s^2) is set by pinftc.
  Link bodies carry no rotational inertia: the masses are points (a positive semi-definite,
  physically consistent inertia). Visual geometry only; it does not change the dynamics.
-->
<!-- Test copy: masses 12 and 1.5 kg, joint 2 at 1.2 m (different kinematics). -->
<robot name="two_link_heavy">
  <material name="link_grey"><color rgba="0.6 0.6 0.65 1.0"/></material>
  <material name="mass_blue"><color rgba="0.15 0.35 0.8 1.0"/></material>
  <material name="base_dark"><color rgba="0.2 0.2 0.2 1.0"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.12"/></geometry>
      <material name="base_dark"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1500" velocity="50"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="12"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.025" length="1.0"/></geometry>
      <material name="link_grey"/>
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.09"/></geometry>
      <material name="mass_blue"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="500" velocity="50"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="1.0"/></geometry>
      <material name="link_grey"/>
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="mass_blue"/>
    </visual>
  </link>
</robot>
