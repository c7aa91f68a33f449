"""partial-servo: robotic control with partial visual information (Kinoshita & Lindenbaum).

The paper's mathematics lives in flat, pure modules (:mod:`frames`, :mod:`projection`,
:mod:`jacobians`, :mod:`estimation`, :mod:`camera_policies`, :mod:`tasks`); the typed scenario
in :mod:`partial_servo.scenario`; the Drake systems in :mod:`partial_servo.systems` and the robot
cell in :mod:`partial_servo.cell`; diagrams are built and run by :mod:`partial_servo.pipeline`;
:mod:`partial_servo.analysis` studies stability and :mod:`partial_servo.report` writes outputs.
See docs/ARCHITECTURE.md.
"""

__version__ = "0.1.0"
