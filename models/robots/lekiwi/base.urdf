<?xml version="1.0"?>
<!--
  LeKiwi's base as pegbot models it: two round plates on standoffs over three 4-inch
  omniwheels (radius 50.8 mm) 120 degrees apart, 125 mm from the centre, each on an
  STS3215 in velocity mode. Frame "car": on the floor under the base's centre, x ahead
  (towards the arm, which stands between the two front wheels), y left, z up. The wheels
  stand at 60, 180 and 300 degrees from x; each drives along its rim, 90 degrees before
  its position (robot.toml's [omni]). The arm's base frame B sits on the top plate
  (robot.toml's [car] p_CarB). Masses: the plates, standoffs, three servos and wheels,
  the 12 V battery and a Raspberry Pi 5 (estimates: weigh yours). Units: m, kg, kg m^2.
-->
<robot name="lekiwi_base">
  <material name="pla_white"><color rgba="0.92 0.92 0.9 1"/></material>
  <material name="wheel_grey"><color rgba="0.25 0.25 0.28 1"/></material>
  <link name="car">
    <inertial>
      <origin xyz="0 0 0.07"/>
      <mass value="1.6"/>
      <inertia ixx="0.0082" ixy="0" ixz="0" iyy="0.0082" iyz="0" izz="0.0135"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.063"/>
      <geometry><cylinder radius="0.13" length="0.006"/></geometry>
      <material name="pla_white"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.117"/>
      <geometry><cylinder radius="0.13" length="0.006"/></geometry>
      <material name="pla_white"/>
    </visual>
    <collision name="plates">
      <origin xyz="0 0 0.09"/>
      <geometry><cylinder radius="0.13" length="0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0625 0.108253 0.0508" rpy="0 1.5707963267948966 1.0471975511965976"/>
      <geometry><cylinder radius="0.0508" length="0.03"/></geometry>
      <material name="wheel_grey"/>
    </visual>
    <visual>
      <origin xyz="-0.125 0 0.0508" rpy="0 1.5707963267948966 3.141592653589793"/>
      <geometry><cylinder radius="0.0508" length="0.03"/></geometry>
      <material name="wheel_grey"/>
    </visual>
    <visual>
      <origin xyz="0.0625 -0.108253 0.0508" rpy="0 1.5707963267948966 -1.0471975511965976"/>
      <geometry><cylinder radius="0.0508" length="0.03"/></geometry>
      <material name="wheel_grey"/>
    </visual>
  </link>
</robot>
