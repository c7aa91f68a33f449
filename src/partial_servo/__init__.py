"""partial-servo: robotic control with partial visual information (Kinoshita & Lindenbaum).

The layers, lowest first (docs/ARCHITECTURE.md): :mod:`partial_servo.maths` (pure functions of
arrays), :mod:`partial_servo.scenario` (the typed scenario and the registry of tasks,
controllers and plugins), :mod:`partial_servo.files` (output folders), :mod:`partial_servo.systems`
(Drake LeafSystems), :mod:`partial_servo.diagrams` and :mod:`partial_servo.cell` (the diagram
factories), :mod:`partial_servo.pipeline` (build and run one scenario),
:mod:`partial_servo.analysis` and :mod:`partial_servo.campaign` (studies of many runs),
:mod:`partial_servo.report` (outputs and figures) and :mod:`partial_servo.cli`.
"""

__version__ = "0.1.0"
