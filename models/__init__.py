"""The robot cell's models (package ``partial_servo_models``, see package.xml): the arms
(arm6.urdf, arm7.urdf), the rod they hold (rod.urdf), a pedestal, the turntable, and the
shipped cell's station (arm6_station.yaml, ``task.station``'s default); installed with
partial-servo as package data and loaded by ``package://partial_servo_models/...`` URLs
(:func:`partial_servo.cell.model.configure_package_map`)."""
