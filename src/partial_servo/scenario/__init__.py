"""Scenarios: the typed, composed configuration of a run (:mod:`.schema`) and its loading
(:mod:`.loading`). See the README's scenario contract for the ``--set`` paths."""

from partial_servo.scenario.loading import load_scenario, parse_overrides, scenario_as_dict, variant
from partial_servo.scenario.schema import (
    Alignment,
    Calibration,
    Camera,
    Controller,
    IbvsPoints,
    InsertionCell,
    Occlusion,
    PointTask,
    Policy,
    RodTask,
    Scenario,
    ScenarioError,
    StereoRods,
    Stop,
    require,
)

__all__ = [
    "Alignment",
    "Calibration",
    "Camera",
    "Controller",
    "IbvsPoints",
    "InsertionCell",
    "Occlusion",
    "PointTask",
    "Policy",
    "RodTask",
    "Scenario",
    "ScenarioError",
    "StereoRods",
    "Stop",
    "load_scenario",
    "parse_overrides",
    "require",
    "scenario_as_dict",
    "variant",
]
