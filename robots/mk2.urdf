<?xml version="1.0"?>
<!--
  Eshed MK2, 5-DOF, as modelled in the paper "A new optimization algorithm for singular
  and non-singular digital time-optimal control of robots" (Tables 1-3), with direct-drive
  actuation, gravity and viscous friction.

  Readings taken where the tables are garbled or silent:
  * Kinematics: Table 1 labels its length column a_{i-1}, so it is read as Craig's
    modified DH: T_{i-1,i} = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i),
    with (alpha, a) of row i. Each joint origin below is xyz="a_{i-1} 0 0"
    rpy="alpha_{i-1} 0 0" (RotX and TransX commute) and every axis is z of its DH frame.
    Joint 1 is vertical; gravity is 9.81 m/s^2 along -z of base_link. At q = 0 the arm is
    stretched out horizontally.
  * Link frames are the DH frames: link i is attached to joint i.
  * Centres of mass: "the masses of the links are located at the center of the link".
    Link i (i = 1..4) runs from DH frame i to DH frame i+1, i.e. along x_i over the next
    row's a: COM at (a_i / 2, 0, 0) = 0.1, 0.135, 0.115, 0.075 m.
  * Link 5 has no length in the table: its COM is taken on the joint-5 axis, at the
    origin of DH frame 5.
  * Inertias (Table 2) are principal moments about the COM, axes along DH frame i.
  * Link 1's Ixx and Iyy are lost in the scan. Link 1 turns only about its own z axis,
    so they cannot affect the joint-space dynamics; they are set equal to Izz = 0.333
    kg m^2, which satisfies the triangle inequality (tests/test_mk2_urdf.py shows that other
    values leave the dynamics unchanged).
  * Torque limits (Table 3): 15, 10, 5, 5, 5 N m, symmetric, as <limit effort>.
  * Viscous friction (Table 3): K = 0.5 N m s/rad on every joint, as <dynamics damping>;
    it opposes motion (tau_joint = u - K v).
  * Joint limits. tocopt enforces <limit lower upper> and <limit velocity> over the whole
    motion (state_limits=True, the default), but the paper has neither: its problem bounds
    only the torques. So the limits here must not bind, and they do not: ranges +-pi on
    every joint (the paper's optimum passes q2 at about -134 deg and q4 at +118 deg, at
    least 0.79 rad from an end) and speeds 100 rad/s (its peak speed is 13.2 rad/s, on
    q2). t_f stays 0.457456 s with or without them. For ranges that forbid overshoot,
    pass position_limits=... (the mk2.md case: 0.4862 s).
  Visual shapes are cylinders along each link, for replay only; they carry no inertia.
-->
<robot name="mk2">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="base_grey"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="15" lower="-3.14159265359" upper="3.14159265359" velocity="100"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.333" ixy="0" ixz="0" iyy="0.333" iyz="0" izz="0.333"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 1.57079632679 0"/>
      <geometry><cylinder radius="0.03" length="0.2"/></geometry>
      <material name="link1_colour"><color rgba="0.85 0.45 0.1 1"/></material>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.2 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="10" lower="-3.14159265359" upper="3.14159265359" velocity="100"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.135 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.0022" ixy="0" ixz="0" iyy="0.0088" iyz="0" izz="0.0094"/>
    </inertial>
    <visual>
      <origin xyz="0.135 0 0" rpy="0 1.57079632679 0"/>
      <geometry><cylinder radius="0.026" length="0.27"/></geometry>
      <material name="link2_colour"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.27 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="5" lower="-3.14159265359" upper="3.14159265359" velocity="100"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.115 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0274" ixy="0" ixz="0" iyy="0.0297" iyz="0" izz="0.0037"/>
    </inertial>
    <visual>
      <origin xyz="0.115 0 0" rpy="0 1.57079632679 0"/>
      <geometry><cylinder radius="0.022" length="0.23"/></geometry>
      <material name="link3_colour"><color rgba="0.2 0.7 0.3 1"/></material>
    </visual>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.23 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="5" lower="-3.14159265359" upper="3.14159265359" velocity="100"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.075 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0006"/>
    </inertial>
    <visual>
      <origin xyz="0.075 0 0" rpy="0 1.57079632679 0"/>
      <geometry><cylinder radius="0.018" length="0.15"/></geometry>
      <material name="link4_colour"><color rgba="0.8 0.2 0.2 1"/></material>
    </visual>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.15 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="5" lower="-3.14159265359" upper="3.14159265359" velocity="100"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.0057" ixy="0" ixz="0" iyy="0.0057" iyz="0" izz="0.0007"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.04"/></geometry>
      <material name="link5_colour"><color rgba="0.6 0.6 0.6 1"/></material>
    </visual>
  </link>
</robot>
