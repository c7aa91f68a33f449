"""The diagram factories: :mod:`.loop` (the one wiring of the look-and-move loop, shared by every
factory and the robot cell's), :mod:`.kinematic` (the point and rod tasks, and the fixed-camera
diagram for linearisation), :mod:`.stereo` (the occluded pair), :mod:`.ibvs` (point features).
The robot cell's factory is :mod:`partial_servo.cell.diagram`, beside it in the same layer."""
