<?xml version="1.0"?>
<!-- The rotating table: a platter turning about the vertical axis (joint axis -z, so that the
     joint angle is the paper's camera angle theta), a post at the rim and a bar carrying the
     camera and its light. The camera body "camera" is where the RgbdSensor is mounted; its
     pose at the bar's end (radius and height) is set by the cell builder, which welds it. -->
<robot name="turntable" xmlns:drake="http://drake.mit.edu">
  <material name="table_blue"><color rgba="0.20 0.30 0.55 1"/></material>
  <material name="camera_black"><color rgba="0.05 0.05 0.05 1"/></material>
  <link name="table_base">
    <inertial><mass value="5"/><inertia ixx="0.05" iyy="0.05" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="platter">
    <inertial><mass value="2"/><inertia ixx="0.05" iyy="0.05" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.42" length="0.02"/></geometry><material name="table_blue"/></visual>
    <collision><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.42" length="0.02"/></geometry><drake:proximity_properties><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
  <joint name="table_joint" type="revolute"><parent link="table_base"/><child link="platter"/><origin xyz="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-1000" upper="1000" effort="100" velocity="3.0"/></joint>
  <transmission type="SimpleTransmission" name="tt"><actuator name="table_motor"/><joint name="table_joint"/><mechanicalReduction>1</mechanicalReduction></transmission>
</robot>
