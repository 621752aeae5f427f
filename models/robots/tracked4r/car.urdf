<?xml version="1.0"?>
<!--
  pegbot tracked car. Frame "car": on the floor, under the arm's yaw axis, x ahead,
  y left, z up. The arm's base frame B is mounted 0.10 m above it (robot.toml [car]).
  Units: m, kg, kg m^2.
-->
<robot name="pegbot_car">
  <material name="chassis"><color rgba="0.15 0.35 0.6 1"/></material>
  <material name="track"><color rgba="0.05 0.05 0.05 1"/></material>
  <link name="car">
    <inertial>
      <origin xyz="0 0 0.035"/>
      <mass value="2.0"/>
      <inertia ixx="0.0079" ixy="0" ixz="0" iyy="0.0160" iyz="0" izz="0.0213"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0385"/>
      <geometry><box size="0.30 0.16 0.037"/></geometry>
      <material name="chassis"/>
    </visual>
    <visual>
      <origin xyz="0 0.095 0.03"/>
      <geometry><box size="0.32 0.035 0.06"/></geometry>
      <material name="track"/>
    </visual>
    <visual>
      <origin xyz="0 -0.095 0.03"/>
      <geometry><box size="0.32 0.035 0.06"/></geometry>
      <material name="track"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0385"/>
      <geometry><box size="0.30 0.16 0.037"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.095 0.03"/>
      <geometry><box size="0.32 0.035 0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.095 0.03"/>
      <geometry><box size="0.32 0.035 0.06"/></geometry>
    </collision>
  </link>
</robot>
