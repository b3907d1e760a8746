<?xml version="1.0"?>
<!--
  Planar two-link arm: the "2-DOF case" of section 4 of the paper "A new optimization
  algorithm for singular and non-singular digital time-optimal control of robots".

  The paper does not print the parameters of its 2-DOF arm (t_f = 0.389 s with N
  piecewise-constant torques). This arm is a documented stand-in of the same size class,
  chosen so that its time-optimal rest-to-rest move takes about 0.4 s:

  * Plane: horizontal. Both joint axes are vertical (z of base_link) and gravity
    (9.81 m/s^2 along -z) is perpendicular to the plane of motion, so it does no work
    (g(q) = 0), as in Weinreb and Bryson's horizontal two-link arm.
  * Links: uniform slender rods, centre of mass at mid-length.
      link 1 (upper arm): m1 = 1.0 kg, l1 = 0.4 m, COM at 0.2 m,
                          Izz = Iyy = m1 l1^2 / 12 = 0.0133333 kg m^2 about the COM,
                          Ixx = 1e-4 kg m^2 (rod axis; does not enter the planar dynamics)
      link 2 (forearm):   m2 = 0.5 kg, l2 = 0.3 m, COM at 0.15 m,
                          Izz = Iyy = m2 l2^2 / 12 = 0.00375 kg m^2 about the COM,
                          Ixx = 1e-4 kg m^2
    The elbow sits at the end of link 1 (x = l1 in link-1 frame). No payload.
  * Torque limits (<limit effort>), symmetric: |u1| <= 5 N m (shoulder), |u2| <= 2 N m
    (elbow).
  * Viscous friction (<dynamics damping>): K = 0.1 N m s/rad on both joints, opposing
    motion (tau_joint = u - K v). Small: the fastest friction time constant is ~0.15 s.
  * Joint ranges: +-pi (not part of the problem). Velocity limits not part of the
    problem (set high).

  The paper 2-DOF case (rest to rest), also in tocopt.examples.EXAMPLES["2dof"]:
      q0 = (0, 0) deg  ->  qf = (90, 0) deg,  v0 = vf = 0
      N = 20 control intervals, dt in [0.005, 0.15] s (the paper's dt bounds),
      start u = 0, dt = dt_min.
  tocopt-example: name=2dof q0_deg=0,0 qf_deg=90,0 N=20 dt_min=0.005 dt_max=0.15
  The optimum swings the forearm in (elbow to about -141 deg) to cut the shoulder's
  inertia, then out again; the controls are bang-bang except one interval per joint.
-->
<robot name="two_link">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.04"/></geometry>
      <material name="base_grey"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="5" lower="-3.14159265359" upper="3.14159265359" velocity="100"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0133333333" iyz="0" izz="0.0133333333"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.57079632679 0"/>
      <geometry><cylinder radius="0.02" length="0.4"/></geometry>
      <material name="link1_colour"><color rgba="0.85 0.45 0.1 1"/></material>
    </visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="2" lower="-3.14159265359" upper="3.14159265359" velocity="100"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.00375" iyz="0" izz="0.00375"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.57079632679 0"/>
      <geometry><cylinder radius="0.015" length="0.3"/></geometry>
      <material name="link2_colour"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
  </link>
</robot>
