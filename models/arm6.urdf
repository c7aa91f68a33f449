<?xml version="1.0"?>
<!-- A 6-DOF arm of industrial proportions (PUMA-like: yaw, shoulder, elbow, spherical wrist),
     primitive shapes only. Frames: base frame at the floor, z up; the flange (link6) frame's +x
     axis is the tool axis, its origin the flange face. The tool (models/rod.urdf) is welded to
     the flange by a model directive (models/arm6_station.yaml). Link masses are nominal.
     Collision geometry (the forearm, the wrist and the flange) repeats the visual shapes. Joint
     effort limits are the actuators' torque limits (enforced by the plant's PD). -->
<robot name="arm6" xmlns:drake="http://drake.mit.edu">
  <material name="arm_grey"><color rgba="0.55 0.57 0.60 1"/></material>
  <material name="arm_dark"><color rgba="0.25 0.26 0.28 1"/></material>

  <link name="base">
    <inertial><mass value="10"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.09" length="0.1"/></geometry><material name="arm_dark"/></visual>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 0.17"/><mass value="4"/><inertia ixx="0.04" iyy="0.04" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.17"/><geometry><cylinder radius="0.06" length="0.35"/></geometry><material name="arm_grey"/></visual>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.2 0 0"/><mass value="3"/><inertia ixx="0.005" iyy="0.05" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.2 0 0"/><geometry><box size="0.44 0.07 0.07"/></geometry><material name="arm_grey"/></visual>
  </link>
  <link name="link3">
    <inertial><origin xyz="0.17 0 0"/><mass value="2"/><inertia ixx="0.003" iyy="0.03" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.17 0 0"/><geometry><box size="0.36 0.05 0.05"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0.17 0 0"/><geometry><box size="0.36 0.05 0.05"/></geometry><drake:proximity_properties><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
  <link name="link4">
    <inertial><origin xyz="0.03 0 0"/><mass value="0.5"/><inertia ixx="0.0005" iyy="0.0005" izz="0.0005" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.03 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.03" length="0.06"/></geometry><material name="arm_dark"/></visual>
    <collision><origin xyz="0.03 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.03" length="0.06"/></geometry><drake:proximity_properties><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
  <link name="link5">
    <inertial><origin xyz="0.03 0 0"/><mass value="0.4"/><inertia ixx="0.0004" iyy="0.0004" izz="0.0004" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.02 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.025" length="0.05"/></geometry><material name="arm_dark"/></visual>
    <collision><origin xyz="0.02 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.025" length="0.05"/></geometry><drake:proximity_properties><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
  <link name="link6">
    <inertial><origin xyz="0.02 0 0"/><mass value="0.2"/><inertia ixx="0.0002" iyy="0.0002" izz="0.0002" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.015 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.02" length="0.03"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0.015 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.02" length="0.03"/></geometry><drake:proximity_properties><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>

  <joint name="joint1" type="revolute"><parent link="base"/><child link="link1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="200" velocity="2.0"/></joint>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0 0 0.35"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="200" velocity="2.0"/></joint>
  <joint name="joint3" type="revolute"><parent link="link2"/><child link="link3"/><origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="150" velocity="2.0"/></joint>
  <joint name="joint4" type="revolute"><parent link="link3"/><child link="link4"/><origin xyz="0.34 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.1" upper="3.1" effort="50" velocity="3.0"/></joint>
  <joint name="joint5" type="revolute"><parent link="link4"/><child link="link5"/><origin xyz="0.06 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.2" upper="2.2" effort="50" velocity="3.0"/></joint>
  <joint name="joint6" type="revolute"><parent link="link5"/><child link="link6"/><origin xyz="0.04 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.1" upper="3.1" effort="30" velocity="3.0"/></joint>

  <transmission type="SimpleTransmission" name="t1"><actuator name="a1"/><joint name="joint1"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t2"><actuator name="a2"/><joint name="joint2"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t3"><actuator name="a3"/><joint name="joint3"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t4"><actuator name="a4"/><joint name="joint4"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t5"><actuator name="a5"/><joint name="joint5"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t6"><actuator name="a6"/><joint name="joint6"/><mechanicalReduction>1</mechanicalReduction></transmission>
</robot>
