"""The kinds of task that ship with the package: one module each (its scenario block and its
:class:`partial_servo.scenario.registry.TaskKind`, registered on import)."""
