<?xml version="1.0"?>
<robot name="exo_only">
  <link name="base"/>
  <link name="thigh">
    <inertial><origin xyz="0 0 -0.215"/><mass value="1"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
  </link>
  <link name="shank">
    <inertial><origin xyz="0 0 -0.15"/><mass value="1.2"/>
      <inertia ixx="0.01686" ixy="0" ixz="0" iyy="0.01686" iyz="0" izz="0.01686"/>
    </inertial>
  </link>
  <joint name="hip" type="revolute">
    <parent link="base"/><child link="thigh"/><origin xyz="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-3.14" upper="3.14" effort="1000" velocity="100"/>
  </joint>
  <joint name="knee" type="revolute">
    <parent link="thigh"/><child link="shank"/><origin xyz="0 0 -0.43"/><axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="1000" velocity="100"/>
  </joint>
</robot>
