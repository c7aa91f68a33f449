"""Scenarios: the typed, composed configuration of a run and its loading.

- :mod:`.schema`: the :class:`Scenario` (the task and the shared blocks);
- :mod:`.blocks`: the shared blocks (camera, robot, controller, calibration, policy, estimator,
  stop);
- :mod:`.tasks`: one module per kind of task (its block, registered with its kind);
- :mod:`.registry`: the kinds of task, the controllers, the plugins;
- :mod:`.drake_configs`: the checks of Drake's configs; :mod:`.checks`: the error type;
- :mod:`.loading`: files and ``--set`` overrides;
- :mod:`.keys`: each field's meaning, unit and range; :mod:`.reference`: every ``--set`` path
  with them (the documentation's scenario reference, ``make docs``).
"""

from partial_servo.scenario.blocks import Calibration, Camera, Controller, Estimator, Policy, Robot, Stop
from partial_servo.scenario.checks import ScenarioError, require
from partial_servo.scenario.loading import load_scenario, parse_overrides, scenario_as_dict, variant
from partial_servo.scenario.registry import kind_of, register_controller, register_task, task_kinds
from partial_servo.scenario.schema import Scenario

__all__ = [
    "Calibration",
    "Camera",
    "Controller",
    "Estimator",
    "Policy",
    "Robot",
    "Scenario",
    "ScenarioError",
    "Stop",
    "kind_of",
    "load_scenario",
    "parse_overrides",
    "register_controller",
    "register_task",
    "require",
    "scenario_as_dict",
    "task_kinds",
    "variant",
]


def __getattr__(name):
    """The task blocks by name (``from partial_servo.scenario import RodTask``), from the registry."""
    kinds = task_kinds()
    if name in kinds:
        return kinds[name].block
    if name in ("Alignment", "Occlusion"):
        from partial_servo.scenario.tasks import cell, stereo

        return {"Alignment": cell.Alignment, "Occlusion": stereo.Occlusion}[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
