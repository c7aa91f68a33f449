<?xml version="1.0"?>
<!-- A pedestal for an arm: a column of radius 0.08 m and height 0.35 m standing on the floor, its
     top the arm's mounting face (diagrams/rod_insertion_7dof.yaml welds models/arm7.urdf there).
     Visual only: nothing touches it. -->
<robot name="pedestal">
  <material name="pedestal_grey"><color rgba="0.35 0.36 0.38 1"/></material>
  <link name="pedestal">
    <inertial><origin xyz="0 0 0.175"/><mass value="20"/><inertia ixx="0.24" iyy="0.24" izz="0.064" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.175"/><geometry><cylinder radius="0.08" length="0.35"/></geometry><material name="pedestal_grey"/></visual>
  </link>
</robot>
