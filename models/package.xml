<?xml version="1.0"?>
<package format="2">
  <name>partial_servo_models</name>
  <version>0.1.0</version>
  <description>Models of the partial-servo robot cell: a 6-DOF and a 7-DOF arm, the rod they hold, a pedestal, a turntable carrying the camera, and the shipped cell's station (arm6_station.yaml).</description>
  <maintainer email="none@example.com">partial-servo</maintainer>
  <license>BSD-3-Clause</license>
</package>
