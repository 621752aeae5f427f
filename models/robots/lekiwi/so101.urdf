<?xml version="1.0"?>
<!--
  The SO-101 arm (TheRobotStudio's SO-ARM100 repository, LeKiwi's arm) as pegbot models it:
  a yaw joint, three parallel pitch joints, a roll about the gripper's axis and the jaw, on
  Feetech STS3215 servos. Written from the figures of the SO-101's CAD (its URDF,
  so101_new_calib.urdf: the joints' origins, the links' masses, centres of mass and
  inertias), not from its files; collision shapes are boxes round each link's parts.

  Link frames are the standard (distal) DH frames (docs/design.md), with
  (alpha, a, d) = (pi/2, 0.0304, 0.1166), (0, 0.1160, 0), (0, 0.1350, 0), (0, 0.1892, 0) m:
  the shoulder axis 30.4 mm ahead of the pan axis and 54.2 mm above the pan joint
  (62.4 mm above the base), 116.0 mm from the shoulder to the elbow axis (112.57 mm and
  28 mm across the upper arm's bend), 135.0 mm to the wrist axis (134.9 and 5.2 mm), the
  roll axis through the wrist axis, 61.1 mm on to the roll joint, the jaws' tips 98.1 mm
  beyond it and 7.9 mm below the roll axis, the peg's tip 30 mm beyond them.
  A joint's zero here is its links' axis-to-axis line straight ahead and level (pegbot's
  DH table has no angle offsets); at the CAD's zero the angles are (0, 1.32701, -1.28848,
  -0.03853) rad: the STS3215's calibration maps its steps onto these angles.

  "base_link" is the arm's base frame B (x ahead, y left, z up), on the pan axis at the
  base's underside; "tool" is frame E on the roll axis above the peg's tip, the tool
  point 7.9 mm below it (robot.toml's [tool] p_ET). wrist_roll and gripper are held still
  by the task (the peg is round about its axis; the jaw stays closed on it).
  Units: m, kg, kg m^2, rad, rad/s, N m. Effort and velocity limits: the 12 V STS3215's
  (C018) datasheet figures (30 kg cm = 2.94 N m stall, 0.22 s/60 deg no load).
-->
<robot name="so101">
  <material name="pla_white"><color rgba="0.92 0.92 0.9 1"/></material>
  <material name="servo_black"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="peg_brass"><color rgba="0.85 0.65 0.2 1"/></material>

  <link name="base_link">
    <!-- the base and its motor holder round the pan servo -->
    <inertial>
      <origin xyz="-0.02512 -0.00005 0.03348"/>
      <mass value="0.147"/>
      <inertia ixx="0.0001147" ixy="-4.598e-07" ixz="4.972e-06" iyy="0.0001361" iyz="9.753e-08" izz="0.0001304"/>
    </inertial>
    <visual>
      <origin xyz="-0.012 0 0.03"/>
      <geometry><box size="0.09 0.064 0.06"/></geometry>
      <material name="pla_white"/>
    </visual>
    <collision name="base">
      <origin xyz="-0.012 0 0.03"/>
      <geometry><box size="0.09 0.064 0.06"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_pan" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.0624" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.91986" upper="1.91986" effort="2.94" velocity="4.76"/>
  </joint>

  <link name="shoulder_link">
    <!-- the rotating bracket and the shoulder lift servo -->
    <inertial>
      <origin xyz="0.03076 -0.00002 0.02527"/>
      <mass value="0.100006"/>
      <inertia ixx="8.376e-05" ixy="-7.554e-08" ixz="-1.163e-06" iyy="8.104e-05" iyz="-1.545e-07" izz="2.398e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.022 0 0.03"/>
      <geometry><box size="0.05 0.05 0.055"/></geometry>
      <material name="servo_black"/>
    </visual>
    <collision name="shoulder">
      <origin xyz="0.022 0 0.03"/>
      <geometry><box size="0.05 0.05 0.055"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_lift" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0.0304 0 0.0542" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.41832" upper="3.07234" effort="2.94" velocity="4.76"/>
  </joint>

  <link name="upper_arm_link">
    <!-- the bent upper arm (its body 13.6 mm above the axes' line) and the elbow servo -->
    <inertial>
      <origin xyz="0.08921 0.01355 -0.00013"/>
      <mass value="0.103"/>
      <inertia ixx="3.774e-05" ixy="-7.475e-06" ixz="-3.71e-08" iyy="0.0001504" iyz="-1.839e-08" izz="0.0001425"/>
    </inertial>
    <visual>
      <origin xyz="0.06 0.012 0"/>
      <geometry><box size="0.12 0.03 0.032"/></geometry>
      <material name="pla_white"/>
    </visual>
    <collision name="upper_arm">
      <origin xyz="0.06 0.012 0"/>
      <geometry><box size="0.11 0.03 0.032"/></geometry>
    </collision>
  </link>

  <joint name="elbow_flex" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="lower_arm_link"/>
    <origin xyz="0.1160 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.97848" upper="0.40152" effort="2.94" velocity="4.76"/>
  </joint>

  <link name="lower_arm_link">
    <!-- the forearm and the wrist flex servo -->
    <inertial>
      <origin xyz="0.09812 -0.00054 -0.00001"/>
      <mass value="0.104"/>
      <inertia ixx="2.837e-05" ixy="-2.344e-06" ixz="1.266e-06" iyy="0.0001602" iyz="3.494e-10" izz="0.0001453"/>
    </inertial>
    <visual>
      <origin xyz="0.07 0 0"/>
      <geometry><box size="0.13 0.028 0.032"/></geometry>
      <material name="pla_white"/>
    </visual>
    <collision name="lower_arm">
      <origin xyz="0.07 0 0"/>
      <geometry><box size="0.11 0.028 0.032"/></geometry>
    </collision>
  </link>

  <joint name="wrist_flex" type="revolute">
    <parent link="lower_arm_link"/>
    <child link="wrist_link"/>
    <origin xyz="0.1350 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.69659" upper="1.61953" effort="2.94" velocity="4.76"/>
  </joint>

  <link name="wrist_link">
    <!-- the wrist bracket and the roll servo -->
    <inertial>
      <origin xyz="0.03861 0.0001 -0.00984"/>
      <mass value="0.079"/>
      <inertia ixx="2.539e-05" ixy="1.784e-08" ixz="3.641e-06" iyy="3.683e-05" iyz="-5.276e-08" izz="2.1e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.032 0 -0.006"/>
      <geometry><box size="0.045 0.034 0.032"/></geometry>
      <material name="servo_black"/>
    </visual>
    <collision name="wrist">
      <origin xyz="0.032 0 -0.006"/>
      <geometry><box size="0.04 0.034 0.032"/></geometry>
    </collision>
  </link>

  <joint name="wrist_roll" type="revolute">
    <parent link="wrist_link"/>
    <child link="gripper_link"/>
    <origin xyz="0.0611 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.74385" upper="2.84121" effort="2.94" velocity="4.76"/>
  </joint>

  <link name="gripper_link">
    <!-- the gripper's servo and palm, the fixed jaw below the roll axis, the peg between
         the jaws (radius 4 mm, 50 mm long: 20 mm held, 30 mm beyond the jaws' tips, which
         are 98.1 mm beyond the roll joint) -->
    <inertial>
      <origin xyz="0.02519 0.00023 -0.00006"/>
      <mass value="0.087"/>
      <inertia ixx="3.451e-05" ixy="5.731e-06" ixz="2.275e-07" iyy="2.751e-05" iyz="-4.371e-07" izz="4.336e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.03 0.004 0"/>
      <geometry><box size="0.05 0.036 0.036"/></geometry>
      <material name="servo_black"/>
    </visual>
    <visual>
      <origin xyz="0.0731 -0.0149 0"/>
      <geometry><box size="0.05 0.006 0.02"/></geometry>
      <material name="pla_white"/>
    </visual>
    <visual>
      <origin xyz="0.1031 -0.0079 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.004" length="0.05"/></geometry>
      <material name="peg_brass"/>
    </visual>
    <collision name="palm">
      <origin xyz="0.03 0.004 0"/>
      <geometry><box size="0.05 0.036 0.036"/></geometry>
    </collision>
    <collision name="fixed_jaw">
      <origin xyz="0.0731 -0.0149 0"/>
      <geometry><box size="0.05 0.006 0.02"/></geometry>
    </collision>
    <collision name="peg">
      <origin xyz="0.1031 -0.0079 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.004" length="0.05"/></geometry>
    </collision>
  </link>

  <joint name="gripper" type="revolute">
    <parent link="gripper_link"/>
    <child link="moving_jaw_link"/>
    <origin xyz="0.0234 0.0211 -0.0176" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.174533" upper="1.74533" effort="2.94" velocity="4.76"/>
  </joint>

  <link name="moving_jaw_link">
    <!-- the moving jaw, closed on the peg at 0, its tip where the fixed jaw's is -->
    <inertial>
      <origin xyz="0.03002 -0.00252 0.01918"/>
      <mass value="0.012"/>
      <inertia ixx="1.89e-06" ixy="3.14e-07" ixz="1.254e-07" iyy="6.612e-06" iyz="5.861e-08" izz="5.29e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0497 -0.0220 0.0176"/>
      <geometry><box size="0.05 0.006 0.02"/></geometry>
      <material name="pla_white"/>
    </visual>
    <collision name="moving_jaw">
      <origin xyz="0.0497 -0.0220 0.0176"/>
      <geometry><box size="0.05 0.006 0.02"/></geometry>
    </collision>
  </link>

  <joint name="tool_mount" type="fixed">
    <parent link="gripper_link"/>
    <child link="tool"/>
    <origin xyz="0.1281 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>
