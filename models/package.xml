<?xml version="1.0"?>
<package format="2">
  <name>partial_servo_models</name>
  <version>0.1.0</version>
  <description>Models of the partial-servo robot cell: a 6-DOF arm holding a rod, and a turntable carrying the camera.</description>
  <maintainer email="none@example.com">partial-servo</maintainer>
  <license>BSD-3-Clause</license>
</package>
