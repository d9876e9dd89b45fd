<?xml version="1.0"?>
<robot name="floating">
  <link name="world_link"/>
  <link name="body">
    <inertial>
      <origin xyz="0.5 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="arm">
    <inertial>
      <origin xyz="0.5 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="float" type="floating">
    <parent link="world_link"/>
    <child link="body"/>
    <origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/>
    
  </joint>
  <joint name="j1" type="revolute">
    <parent link="body"/>
    <child link="arm"/>
    <origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/>
  </joint>
</robot>
