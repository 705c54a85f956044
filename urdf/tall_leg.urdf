<?xml version="1.0"?>
<!--
  exodyn tall stance leg (exoskeleton structure, not the human), sagittal plane; a second leg
  model for a taller wearer with a heavier back frame (docs/design.md §2 gives the default).
  x forward, y up, every joint about +z; the foot is fixed and the ankle is at the origin.
  Links: shank 0.50 m / 3.0 kg, thigh 0.48 m / 4.2 kg, back frame 0.35 m / 12.0 kg,
  payload 20 kg point mass at the back contact (fixed joint). Joint viscous damping
  B = diag(0.5, 1.0, 1.0) N m s/rad. Rotational inertias about the COM: Izz = m l^2 / 12 for
  the three links (shank 0.0625, thigh 0.08064, back frame 0.1225 kg m^2). Out-of-plane
  inertias are placeholders that keep every inertia physically valid; planar motion does not
  use them. Scenario: sim/data/scenarios/tall_set1.toml.
-->
<robot name="tall_leg">
  <material name="foot"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link"><color rgba="0.80 0.82 0.85 1"/></material>
  <material name="back"><color rgba="0.25 0.45 0.75 1"/></material>
  <material name="payload"><color rgba="0.85 0.55 0.20 1"/></material>

  <link name="foot">
    <visual>
      <origin xyz="0.05 -0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.05 0.10"/></geometry>
      <material name="foot"/>
    </visual>
  </link>

  <joint name="ankle" type="revolute">
    <parent link="foot"/>
    <child link="shank"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.2" upper="2.9" effort="1000" velocity="20"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>

  <link name="shank">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.0625" iyz="0" izz="0.0625"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.50 0.04 0.05"/></geometry>
      <material name="link"/>
    </visual>
  </link>

  <joint name="knee" type="revolute">
    <parent link="shank"/>
    <child link="thigh"/>
    <origin xyz="0.50 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.02" upper="2.6" effort="1000" velocity="20"/>
    <dynamics damping="1.0" friction="0"/>
  </joint>

  <link name="thigh">
    <inertial>
      <origin xyz="0.24 0 0" rpy="0 0 0"/>
      <mass value="4.2"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.08064" iyz="0" izz="0.08064"/>
    </inertial>
    <visual>
      <origin xyz="0.24 0 0" rpy="0 0 0"/>
      <geometry><box size="0.48 0.045 0.06"/></geometry>
      <material name="link"/>
    </visual>
  </link>

  <joint name="hip" type="revolute">
    <parent link="thigh"/>
    <child link="back"/>
    <origin xyz="0.48 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="1.2" effort="1000" velocity="20"/>
    <dynamics damping="1.0" friction="0"/>
  </joint>

  <link name="back">
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="12.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.1225" iyz="0" izz="0.1225"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <geometry><box size="0.35 0.06 0.27"/></geometry>
      <material name="back"/>
    </visual>
  </link>

  <joint name="payload_mount" type="fixed">
    <parent link="back"/>
    <child link="payload"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
  </joint>

  <link name="payload">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="20.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="-0.09 0 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.20 0.30"/></geometry>
      <material name="payload"/>
    </visual>
  </link>

  <joint name="back_contact_joint" type="fixed">
    <parent link="payload"/>
    <child link="back_contact"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="back_contact"/>
</robot>
