<?xml version="1.0"?>
<!-- A 7-DOF arm written for partial-servo with the kinematics, joint limits and torque limits of
     a common 7-joint industrial arm, the KUKA LBR iiwa 14 R820: the axes z, y, z, y, z, y, z
     (shoulder yaw and pitch, upper-arm roll, elbow, forearm roll, wrist pitch, flange roll); the
     shoulder 0.36 m above the floor, the elbow 0.42 m and the wrist 0.40 m further, the flange
     face 0.126 m beyond the wrist; limits +-170, 120, 170, 120, 170, 120, 175 degrees; torques
     320, 320, 176, 176, 110, 40, 40 N m; speeds 85, 85, 100, 75, 130, 135, 135 degrees/s.
     Primitive shapes (a cylinder per link), masses of that arm's order, inertias of the
     cylinders; the forearm, the wrist and the flange carry collision geometry. At zero the arm
     stands straight up; each link frame sits at its joint, z along the arm. Frames: base at the
     floor, z up; the flange (link7) at the flange face is z along joint 7's axis; its frame
     `tool_flange` (in the station's directives) turns x onto it, as models/arm6.urdf's flange.
     Joint effort limits are the actuators' torque limits (enforced by the plant's PD). -->
<robot name="arm7" xmlns:drake="http://drake.mit.edu">
  <material name="arm_grey"><color rgba="0.55 0.57 0.60 1"/></material>
  <material name="arm_orange"><color rgba="0.90 0.55 0.15 1"/></material>
  <material name="arm_dark"><color rgba="0.25 0.26 0.28 1"/></material>

  <link name="base">
    <inertial><origin xyz="0 0 0.08"/><mass value="5"/><inertia ixx="0.03" iyy="0.03" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.07875"/><geometry><cylinder radius="0.08" length="0.1575"/></geometry><material name="arm_dark"/></visual>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 0.10125"/><mass value="4.0"/><inertia ixx="0.018569" iyy="0.018569" izz="0.0098" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.10125"/><geometry><cylinder radius="0.07" length="0.2025"/></geometry><material name="arm_grey"/></visual>
  </link>
  <link name="link2">
    <inertial><origin xyz="0 0 0.10225"/><mass value="4.0"/><inertia ixx="0.01884" iyy="0.01884" izz="0.0098" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.10225"/><geometry><cylinder radius="0.07" length="0.2045"/></geometry><material name="arm_orange"/></visual>
  </link>
  <link name="link3">
    <inertial><origin xyz="0 0 0.10775"/><mass value="3.0"/><inertia ixx="0.014779" iyy="0.014779" izz="0.0063375" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.10775"/><geometry><cylinder radius="0.065" length="0.2155"/></geometry><material name="arm_grey"/></visual>
  </link>
  <link name="link4">
    <inertial><origin xyz="0 0 0.09225"/><mass value="2.7"/><inertia ixx="0.010089" iyy="0.010089" izz="0.00486" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.09225"/><geometry><cylinder radius="0.06" length="0.1845"/></geometry><material name="arm_orange"/></visual>
    <collision><origin xyz="0 0 0.09225"/><geometry><cylinder radius="0.06" length="0.1845"/></geometry><drake:proximity_properties><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
  <link name="link5">
    <inertial><origin xyz="0 0 0.10775"/><mass value="1.7"/><inertia ixx="0.0078647" iyy="0.0078647" izz="0.0025712" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.10775"/><geometry><cylinder radius="0.055" length="0.2155"/></geometry><material name="arm_grey"/></visual>
    <collision><origin xyz="0 0 0.10775"/><geometry><cylinder radius="0.055" length="0.2155"/></geometry><drake:proximity_properties><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
  <link name="link6">
    <inertial><origin xyz="0 0 0.0405"/><mass value="1.8"/><inertia ixx="0.0021092" iyy="0.0021092" izz="0.00225" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.0405"/><geometry><cylinder radius="0.05" length="0.081"/></geometry><material name="arm_orange"/></visual>
    <collision><origin xyz="0 0 0.0405"/><geometry><cylinder radius="0.05" length="0.081"/></geometry><drake:proximity_properties><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
  <link name="link7">
    <inertial><origin xyz="0 0 0.0225"/><mass value="0.3"/><inertia ixx="0.00017062" iyy="0.00017062" izz="0.00024" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.0225"/><geometry><cylinder radius="0.04" length="0.045"/></geometry><material name="arm_dark"/></visual>
    <collision><origin xyz="0 0 0.0225"/><geometry><cylinder radius="0.04" length="0.045"/></geometry><drake:proximity_properties><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
  <joint name="joint1" type="revolute"><parent link="base"/><child link="link1"/><origin xyz="0 0 0.1575"/><axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" effort="320" velocity="1.4835"/></joint>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0 0 0.2025"/><axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" effort="320" velocity="1.4835"/></joint>
  <joint name="joint3" type="revolute"><parent link="link2"/><child link="link3"/><origin xyz="0 0 0.2045"/><axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" effort="176" velocity="1.7453"/></joint>
  <joint name="joint4" type="revolute"><parent link="link3"/><child link="link4"/><origin xyz="0 0 0.2155"/><axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" effort="176" velocity="1.3090"/></joint>
  <joint name="joint5" type="revolute"><parent link="link4"/><child link="link5"/><origin xyz="0 0 0.1845"/><axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" effort="110" velocity="2.2689"/></joint>
  <joint name="joint6" type="revolute"><parent link="link5"/><child link="link6"/><origin xyz="0 0 0.2155"/><axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" effort="40" velocity="2.3562"/></joint>
  <joint name="joint7" type="revolute"><parent link="link6"/><child link="link7"/><origin xyz="0 0 0.081"/><axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" effort="40" velocity="2.3562"/></joint>

  <transmission type="SimpleTransmission" name="t1"><actuator name="a1"/><joint name="joint1"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t2"><actuator name="a2"/><joint name="joint2"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t3"><actuator name="a3"/><joint name="joint3"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t4"><actuator name="a4"/><joint name="joint4"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t5"><actuator name="a5"/><joint name="joint5"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t6"><actuator name="a6"/><joint name="joint6"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t7"><actuator name="a7"/><joint name="joint7"/><mechanicalReduction>1</mechanicalReduction></transmission>
</robot>
