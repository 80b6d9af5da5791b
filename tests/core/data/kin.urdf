<?xml version="1.0"?>
<!-- Test fixture for forward kinematics: revolute + prismatic + fixed + mimic + continuous. -->
<robot name="kin">
  <link name="base"/>
  <link name="link1">
    <inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
  <link name="link2">
    <inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
  <link name="link3">
    <inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
  <link name="finger">
    <inertial><mass value="0.1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="wheel">
    <inertial><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <origin xyz="0 0 0.5"/>
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="10" velocity="1"/>
  </joint>
  <joint name="j2" type="prismatic">
    <origin xyz="0.2 0 0" rpy="0 0 1.5707963267948966"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.5" effort="100" velocity="0.2"/>
  </joint>
  <joint name="j3" type="fixed">
    <origin xyz="0 0 0.3"/>
    <parent link="link2"/>
    <child link="link3"/>
  </joint>
  <joint name="j4" type="revolute">
    <origin xyz="0.1 0 0"/>
    <parent link="link2"/>
    <child link="finger"/>
    <axis xyz="0 1 0"/>
    <limit lower="-10" upper="10" effort="1" velocity="1"/>
    <mimic joint="j1" multiplier="2" offset="0.1"/>
  </joint>
  <joint name="j5" type="continuous">
    <parent link="link3"/>
    <child link="wheel"/>
    <axis xyz="0 0 2"/>
  </joint>
</robot>
