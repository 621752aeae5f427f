<?xml version="1.0"?>
<!--
  pegbot arm: base yaw, then three parallel pitch joints (MG996R hobby servos).
  Link frames are the standard (distal) DH frames (docs/design.md), so that
  X_B(link i+1) = prod_k Rz(theta_k) Tz(d_k) Tx(a_k) Rx(alpha_k) for k <= i, with
  (alpha, a, d) = (pi/2, 0, 0.023), (0, 0.1004, 0), (0, 0.170, 0), (0, 0.095, 0) m.
  "base_link" is the arm's base frame B (x ahead, y left, z up, on the yaw axis);
  "tool" is frame E at the end of l4 (the peg's tip).
  Units: m, kg, kg m^2, rad, rad/s, N m. Masses: 55 g per MG996R, aluminium brackets,
  the 72 g D435i on link 4 (behind the wrist), a 10 g peg. Effort and velocity limits are the MG996R
  datasheet figures at 6 V (1.08 N m, 0.14 s/60 deg); the usable values depend on the
  supply voltage and are set in robot.toml.
-->
<robot name="pegbot_arm">
  <material name="servo_black"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="aluminium"><color rgba="0.75 0.75 0.78 1"/></material>
  <material name="camera_grey"><color rgba="0.3 0.3 0.35 1"/></material>
  <material name="peg_brass"><color rgba="0.85 0.65 0.2 1"/></material>

  <link name="base_link">
    <!-- the yaw servo, standing on the car's deck below frame B -->
    <inertial>
      <origin xyz="0 0 -0.0215"/>
      <mass value="0.055"/>
      <inertia ixx="1.02e-05" ixy="0" ixz="0" iyy="1.61e-05" iyz="0" izz="9.4e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0215"/>
      <geometry><box size="0.0407 0.0197 0.0429"/></geometry>
      <material name="servo_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0215"/>
      <geometry><box size="0.0407 0.0197 0.0429"/></geometry>
    </collision>
  </link>

  <joint name="yaw" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="0.0" effort="1.08" velocity="7.48"/>
  </joint>

  <link name="link1">
    <!-- horn plate and the U bracket that carries the shoulder servo -->
    <inertial>
      <origin xyz="0 0 0.019"/>
      <mass value="0.075"/>
      <inertia ixx="2.12541e-05" ixy="0" ixz="0" iyy="1.72643e-05" iyz="0" izz="1.58806e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.008"/>
      <geometry><box size="0.05 0.03 0.016"/></geometry>
      <material name="aluminium"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.023"/>
      <geometry><box size="0.0197 0.0429 0.0407"/></geometry>
      <material name="servo_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.023"/>
      <geometry><box size="0.0197 0.0429 0.0407"/></geometry>
    </collision>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.023" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="3.141592653589793" effort="1.08" velocity="7.48"/>
  </joint>

  <link name="link2">
    <!-- 100.4 mm bracket and the elbow servo at its distal end -->
    <inertial>
      <origin xyz="0.0826824 0 0"/>
      <mass value="0.085"/>
      <inertia ixx="1.40265e-05" ixy="0" ixz="0" iyy="9.23963e-05" iyz="0" izz="8.50523e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.0502 0 0"/>
      <geometry><box size="0.1004 0.025 0.03"/></geometry>
      <material name="aluminium"/>
    </visual>
    <visual>
      <origin xyz="0.1004 0 0"/>
      <geometry><box size="0.0407 0.0197 0.0429"/></geometry>
      <material name="servo_black"/>
    </visual>
    <collision>
      <origin xyz="0.0502 0 0"/>
      <geometry><box size="0.06 0.025 0.03"/></geometry>
    </collision>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.1004 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="0.17453292519943295" effort="1.08" velocity="7.48"/>
  </joint>

  <link name="link3">
    <!-- 170 mm bracket and the wrist servo at its distal end -->
    <inertial>
      <origin xyz="0.13175 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.59327e-05" ixy="0" ixz="0" iyy="0.000306596" iyz="0" izz="0.000298908"/>
    </inertial>
    <visual>
      <origin xyz="0.085 0 0"/>
      <geometry><box size="0.170 0.025 0.03"/></geometry>
      <material name="aluminium"/>
    </visual>
    <visual>
      <origin xyz="0.170 0 0"/>
      <geometry><box size="0.0407 0.0197 0.0429"/></geometry>
      <material name="servo_black"/>
    </visual>
    <collision>
      <origin xyz="0.085 0 0"/>
      <geometry><box size="0.120 0.025 0.03"/></geometry>
    </collision>
  </link>

  <joint name="wrist" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.170 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="1.08" velocity="7.48"/>
  </joint>

  <link name="link4">
    <!-- 75 mm bracket (below the link's axis, clear of the camera's view) and the peg
         (radius 4 mm, 20 mm long) ahead of the wrist; the D435i on a 10 g bracket behind and
         above the wrist axis, looking along the peg, tilted 0.14 rad down (robot.toml) -->
    <inertial>
      <origin xyz="-0.0131696 0.0239286 0"/>
      <mass value="0.112"/>
      <inertia ixx="0.000118216" ixy="9.52054e-05" ixz="0" iyy="0.000260728" iyz="0" izz="0.00027797"/>
    </inertial>
    <visual>
      <origin xyz="0.0375 -0.02 0"/>
      <geometry><box size="0.075 0.02 0.03"/></geometry>
      <material name="aluminium"/>
    </visual>
    <visual>
      <origin xyz="-0.0375 0.02 0"/>
      <geometry><box size="0.025 0.015 0.02"/></geometry>
      <material name="aluminium"/>
    </visual>
    <visual>
      <origin xyz="-0.0375 0.04 0"/>
      <geometry><box size="0.025 0.025 0.090"/></geometry>
      <material name="camera_grey"/>
    </visual>
    <visual>
      <origin xyz="0.085 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.004" length="0.02"/></geometry>
      <material name="peg_brass"/>
    </visual>
    <collision name="link4_beam">
      <origin xyz="0.0375 -0.02 0"/>
      <geometry><box size="0.055 0.02 0.03"/></geometry>
    </collision>
    <collision name="camera">
      <origin xyz="-0.0375 0.04 0"/>
      <geometry><box size="0.025 0.025 0.090"/></geometry>
    </collision>
    <collision name="peg">
      <origin xyz="0.085 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.004" length="0.02"/></geometry>
    </collision>
  </link>

  <joint name="tool_mount" type="fixed">
    <parent link="link4"/>
    <child link="tool"/>
    <origin xyz="0.095 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>
