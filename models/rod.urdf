<?xml version="1.0"?>
<!-- The cell's tool: a rod of radius 5 mm and length 0.10 m, from 0.03 m to 0.13 m along its
     frame's +x axis (its far end, x = 0.13, is the controlled point: the station's tip frame).
     Welded to an arm's flange by a model directive (add_weld, parent the flange, child rod::rod),
     so that the weld is the wrist force-torque sensor's joint. Its own body gives it its own
     render label; its diffuse colour is the one the colour-image measurement looks for
     (task.station.tool.colour). The collision cylinder is also a compliant hydroelastic one
     (used only when task.plant.contact_model asks for hydroelastic contact). -->
<robot name="rod" xmlns:drake="http://drake.mit.edu">
  <material name="rod_red"><color rgba="0.85 0.10 0.10 1"/></material>
  <link name="rod">
    <inertial><origin xyz="0.08 0 0"/><mass value="0.02"/><inertia ixx="1e-6" iyy="2e-5" izz="2e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.08 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.005" length="0.10"/></geometry><material name="rod_red"/></visual>
    <collision><origin xyz="0.08 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.005" length="0.10"/></geometry><drake:proximity_properties><drake:compliant_hydroelastic/><drake:hydroelastic_modulus value="5e7"/><drake:mesh_resolution_hint value="0.002"/><drake:point_contact_stiffness value="1e5"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
</robot>
