<?xml version="1.0"?>
<!--
  exodyn walking exoskeleton (exoskeleton structure, not the human), sagittal plane
  (docs/design.md §10.1). x forward, y up, gravity along -y.
  Root link: the back frame, on a planar joint added by the loader
  (pinocchio.buildModelFromUrdf(path, pinocchio.JointModelPlanar())). Its frame's origin is the
  BACK CONTACT POINT and its x axis points from the back contact point down to the hip, so the
  root pose (x, y, theta) is the stance leg's back pose x_e (theta = -pi/2 upright).
  Back frame: 0.30 m from back contact to hip, 8.0 kg, COM at 0.15 m, Izz 0.06 kg m^2;
  payload 20 kg point mass at the back contact (fixed joint).
  Two identical legs from one hip point (0.30, 0, 0), joints left_hip, left_knee, left_ankle,
  right_hip, right_knee, right_ankle, each about -z so that its coordinate is the stance
  convention's angle: hip = q3, knee = q2 (> 0, knee in front), ankle = q1 (the shank's absolute
  angle when the foot is flat). The ankle joint frame is turned by pi about z.
  Thigh 0.43 m / 3.5 kg, COM 0.215 m, Izz = m l^2/12; shank 0.43 m / 2.5 kg, COM 0.215 m,
  Izz = m l^2/12 (each link along its frame's +x, hip -> knee -> ankle).
  Foot (frame at the ankle, x forward along the sole, y up): 0.22 m long, 0.8 kg, ankle 0.08 m
  above the sole and 0.05 m ahead of the heel (heel (-0.05, -0.08), toe (0.17, -0.08)),
  COM (0.06, -0.04), Izz = m (0.22^2 + 0.08^2)/12 of a 0.22 x 0.08 box.
  Joint viscous damping per leg: ankle 0.5, knee 1.0, hip 1.0 N m s/rad.
  Frames: back_contact (root origin), hip, left_ankle / right_ankle (the ankle joints, the strap
  points), left_sole / right_sole (0.08 m below the ankle, foot orientation: the weld frames),
  left_heel / right_heel, left_toe / right_toe.
  Out-of-plane inertias are placeholders that keep every inertia physically valid; planar motion
  does not use them.
-->
<robot name="walking_exo">
  <material name="foot"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link"><color rgba="0.80 0.82 0.85 1"/></material>
  <material name="back"><color rgba="0.25 0.45 0.75 1"/></material>
  <material name="payload"><color rgba="0.85 0.55 0.20 1"/></material>

  <link name="back">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.06"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry><box size="0.30 0.06 0.25"/></geometry>
      <material name="back"/>
    </visual>
  </link>

  <joint name="payload_mount" type="fixed">
    <parent link="back"/>
    <child link="payload"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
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

  <joint name="back_contact_mount" type="fixed">
    <parent link="back"/>
    <child link="back_contact"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="back_contact"/>

  <joint name="hip_mount" type="fixed">
    <parent link="back"/>
    <child link="hip"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
  </joint>
  <link name="hip"/>

  <!-- left leg: hip -> thigh -> knee -> shank -> ankle -> foot -->
  <joint name="left_hip" type="revolute">
    <parent link="back"/>
    <child link="left_thigh"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.6" upper="1.2" effort="1000" velocity="20"/>
    <dynamics damping="1.0" friction="0"/>
  </joint>

  <link name="left_thigh">
    <inertial>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.0007" ixy="0" ixz="0" iyy="0.0539291666667" iyz="0" izz="0.0539291666667"/>
    </inertial>
    <visual>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <geometry><box size="0.43 0.045 0.06"/></geometry>
      <material name="link"/>
    </visual>
  </link>

  <joint name="left_knee" type="revolute">
    <parent link="left_thigh"/>
    <child link="left_shank"/>
    <origin xyz="0.43 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.02" upper="2.6" effort="1000" velocity="20"/>
    <dynamics damping="1.0" friction="0"/>
  </joint>

  <link name="left_shank">
    <inertial>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0385208333333" iyz="0" izz="0.0385208333333"/>
    </inertial>
    <visual>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <geometry><box size="0.43 0.04 0.05"/></geometry>
      <material name="link"/>
    </visual>
  </link>

  <joint name="left_ankle" type="revolute">
    <parent link="left_shank"/>
    <child link="left_foot"/>
    <origin xyz="0.43 0 0" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.5" upper="3.2" effort="1000" velocity="20"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>

  <link name="left_foot">
    <inertial>
      <origin xyz="0.06 -0.04 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00109333333333" ixy="0" ixz="0" iyy="0.00389333333333" iyz="0" izz="0.00365333333333"/>
    </inertial>
    <visual>
      <origin xyz="0.06 -0.04 0" rpy="0 0 0"/>
      <geometry><box size="0.22 0.08 0.10"/></geometry>
      <material name="foot"/>
    </visual>
  </link>

  <joint name="left_sole_mount" type="fixed">
    <parent link="left_foot"/>
    <child link="left_sole"/>
    <origin xyz="0 -0.08 0" rpy="0 0 0"/>
  </joint>
  <link name="left_sole"/>

  <joint name="left_heel_mount" type="fixed">
    <parent link="left_foot"/>
    <child link="left_heel"/>
    <origin xyz="-0.05 -0.08 0" rpy="0 0 0"/>
  </joint>
  <link name="left_heel"/>

  <joint name="left_toe_mount" type="fixed">
    <parent link="left_foot"/>
    <child link="left_toe"/>
    <origin xyz="0.17 -0.08 0" rpy="0 0 0"/>
  </joint>
  <link name="left_toe"/>

  <!-- right leg: hip -> thigh -> knee -> shank -> ankle -> foot -->
  <joint name="right_hip" type="revolute">
    <parent link="back"/>
    <child link="right_thigh"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.6" upper="1.2" effort="1000" velocity="20"/>
    <dynamics damping="1.0" friction="0"/>
  </joint>

  <link name="right_thigh">
    <inertial>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.0007" ixy="0" ixz="0" iyy="0.0539291666667" iyz="0" izz="0.0539291666667"/>
    </inertial>
    <visual>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <geometry><box size="0.43 0.045 0.06"/></geometry>
      <material name="link"/>
    </visual>
  </link>

  <joint name="right_knee" type="revolute">
    <parent link="right_thigh"/>
    <child link="right_shank"/>
    <origin xyz="0.43 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.02" upper="2.6" effort="1000" velocity="20"/>
    <dynamics damping="1.0" friction="0"/>
  </joint>

  <link name="right_shank">
    <inertial>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0385208333333" iyz="0" izz="0.0385208333333"/>
    </inertial>
    <visual>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <geometry><box size="0.43 0.04 0.05"/></geometry>
      <material name="link"/>
    </visual>
  </link>

  <joint name="right_ankle" type="revolute">
    <parent link="right_shank"/>
    <child link="right_foot"/>
    <origin xyz="0.43 0 0" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.5" upper="3.2" effort="1000" velocity="20"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>

  <link name="right_foot">
    <inertial>
      <origin xyz="0.06 -0.04 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00109333333333" ixy="0" ixz="0" iyy="0.00389333333333" iyz="0" izz="0.00365333333333"/>
    </inertial>
    <visual>
      <origin xyz="0.06 -0.04 0" rpy="0 0 0"/>
      <geometry><box size="0.22 0.08 0.10"/></geometry>
      <material name="foot"/>
    </visual>
  </link>

  <joint name="right_sole_mount" type="fixed">
    <parent link="right_foot"/>
    <child link="right_sole"/>
    <origin xyz="0 -0.08 0" rpy="0 0 0"/>
  </joint>
  <link name="right_sole"/>

  <joint name="right_heel_mount" type="fixed">
    <parent link="right_foot"/>
    <child link="right_heel"/>
    <origin xyz="-0.05 -0.08 0" rpy="0 0 0"/>
  </joint>
  <link name="right_heel"/>

  <joint name="right_toe_mount" type="fixed">
    <parent link="right_foot"/>
    <child link="right_toe"/>
    <origin xyz="0.17 -0.08 0" rpy="0 0 0"/>
  </joint>
  <link name="right_toe"/>
</robot>
