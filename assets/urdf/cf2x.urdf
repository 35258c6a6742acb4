<?xml version="1.0"?>
<!--
  Crazyflie 2.x in "X" configuration, written for gym_uav_formation from public figures
  (Bitcraze data sheet; Foerster 2015, "System identification of the Crazyflie 2.0";
  the parameter set also used by gym-pybullet-drones).

  This file is the single source of truth for the vehicle's numbers. The simulator reads
  them by element and attribute name (gym_uav_formation/sim/crazyflie.py):
    robot/link[@name='base_link']/inertial/mass@value          mass [kg]
    robot/link[@name='base_link']/inertial/inertia@ixx,iyy,izz  inertia [kg m^2]
    robot/properties@arm                 centre-to-motor distance [m]
    robot/properties@kf                  thrust coefficient [N / rpm^2]
    robot/properties@km                  yaw-torque coefficient [N m / rpm^2]
    robot/properties@thrust2weight       max total thrust / weight [-]
    robot/properties@max_speed_kmh       top speed [km/h]
    robot/properties@prop_radius         propeller radius [m]
    robot/properties@drag_coeff_xy, drag_coeff_z
                                         rotor-drag coefficients [N / (rad/s) / (m/s)]
    robot/rotor[@name='rotorK']@angle_deg, spin
                                         motor azimuth in the body frame (x forward, z up) and
                                         spin (+1 counter-clockwise seen from above, -1 clockwise)
  The collision cylinder (radius 0.065 m) covers the airframe plus propeller discs
  (arm + prop_radius = 0.0628 m).
-->
<robot name="cf2x">
  <properties arm="0.0397" kf="3.16e-10" km="7.94e-12" thrust2weight="2.25"
              max_speed_kmh="30" prop_radius="0.0231"
              drag_coeff_xy="9.1785e-7" drag_coeff_z="10.311e-7"/>
  <rotor name="rotor0" angle_deg="-45"  spin="-1"/>
  <rotor name="rotor1" angle_deg="-135" spin="1"/>
  <rotor name="rotor2" angle_deg="135"  spin="-1"/>
  <rotor name="rotor3" angle_deg="45"   spin="1"/>

  <material name="body_grey"><color rgba="0.25 0.25 0.28 1"/></material>
  <material name="prop_blue"><color rgba="0.2 0.45 0.9 0.9"/></material>

  <link name="base_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <mass value="0.027"/>
      <inertia ixx="1.4e-5" ixy="0.0" ixz="0.0" iyy="1.4e-5" iyz="0.0" izz="2.17e-5"/>
    </inertial>
    <visual>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <geometry><box size="0.03 0.03 0.012"/></geometry>
      <material name="body_grey"/>
    </visual>
    <visual>
      <origin rpy="0 0 0.7854" xyz="0 0 0"/>
      <geometry><box size="0.0794 0.006 0.004"/></geometry>
      <material name="body_grey"/>
    </visual>
    <visual>
      <origin rpy="0 0 -0.7854" xyz="0 0 0"/>
      <geometry><box size="0.0794 0.006 0.004"/></geometry>
      <material name="body_grey"/>
    </visual>
    <visual>
      <origin rpy="0 0 0" xyz="0.02807 -0.02807 0.008"/>
      <geometry><cylinder radius="0.0231" length="0.002"/></geometry>
      <material name="prop_blue"/>
    </visual>
    <visual>
      <origin rpy="0 0 0" xyz="-0.02807 -0.02807 0.008"/>
      <geometry><cylinder radius="0.0231" length="0.002"/></geometry>
      <material name="prop_blue"/>
    </visual>
    <visual>
      <origin rpy="0 0 0" xyz="-0.02807 0.02807 0.008"/>
      <geometry><cylinder radius="0.0231" length="0.002"/></geometry>
      <material name="prop_blue"/>
    </visual>
    <visual>
      <origin rpy="0 0 0" xyz="0.02807 0.02807 0.008"/>
      <geometry><cylinder radius="0.0231" length="0.002"/></geometry>
      <material name="prop_blue"/>
    </visual>
    <collision>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.03"/></geometry>
    </collision>
  </link>
</robot>
