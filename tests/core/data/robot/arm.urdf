<?xml version="1.0"?>
<!-- Test fixture: a small arm with meshes from every resolution route and named materials. -->
<robot name="fixture_arm">
  <material name="orange">
    <color rgba="1 0.5 0 1"/>
  </material>
  <material name="grey">
    <color rgba="0.5 0.5 0.5 1"/>
  </material>

  <!-- root: fixed to nothing, so an inertial is not required -->
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.05"/>
      <geometry><box size="0.4 0.3 0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05"/>
      <geometry><box size="0.4 0.3 0.1"/></geometry>
    </collision>
  </link>

  <link name="shoulder">
    <inertial>
      <origin xyz="0 0 0.1"/>
      <mass value="2"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <!-- relative path -->
      <geometry><mesh filename="meshes/cube.obj" scale="0.1 0.1 0.2"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <!-- package:// with an unlisted package whose folder sits next to the URDF (Panda style) -->
      <geometry><mesh filename="package://meshes/cube.obj" scale="0.1 0.1 0.2"/></geometry>
    </collision>
  </link>

  <link name="forearm">
    <inertial>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/>
    </inertial>
    <visual name="forearm_shell">
      <!-- package://NAME/rest resolved as <urdf dir>/NAME/rest -->
      <geometry><mesh filename="package://fiore_arm_description/meshes/tetra_ascii.stl"/></geometry>
      <material name="inline_blue"><color rgba="0 0 1 0.5"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.2" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.4"/></geometry>
      <material name="inline_blue"/>
    </visual>
    <collision>
      <!-- package:// resolved through UrdfLoadOptions::packageDirs -->
      <geometry><mesh filename="package://fiore_tools/tetra_binary.stl"/></geometry>
    </collision>
    <collision>
      <!-- unknown package, no such folder: falls back to <urdf dir>/rest -->
      <geometry><mesh filename="package://not_installed/meshes/cube.obj" scale="0.1 0.1 0.2"/></geometry>
    </collision>
  </link>

  <link name="tool">
    <inertial>
      <mass value="0.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.02"/></geometry>
    </visual>
  </link>

  <joint name="shoulder_yaw" type="revolute">
    <origin xyz="0 0 0.1"/>
    <parent link="base_link"/>
    <child link="shoulder"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="50" velocity="1.5"/>
    <dynamics damping="0.5" friction="0.1"/>
  </joint>
  <joint name="elbow" type="revolute">
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <parent link="shoulder"/>
    <child link="forearm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="30" velocity="1.4"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <origin xyz="0 0 0.4"/>
    <parent link="forearm"/>
    <child link="tool"/>
  </joint>
</robot>
