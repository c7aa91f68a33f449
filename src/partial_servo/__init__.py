"""partial-servo: robotic control with partial visual information (Kinoshita & Lindenbaum).

Pure mathematics lives in :mod:`frames`, :mod:`projection`, :mod:`jacobians`,
:mod:`estimation` and :mod:`camera_policies`; the Drake systems in :mod:`partial_servo.systems`;
diagram factories in :mod:`kinematic_diagram`; runs and outputs in :mod:`simulation`.
"""

__version__ = "0.1.0"
