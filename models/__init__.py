"""The robot cell's models (package ``partial_servo_models``, see package.xml): installed with
partial-servo as package data and loaded by ``package://partial_servo_models/...`` URLs
(:func:`partial_servo.cell.model.configure_package_map`)."""
