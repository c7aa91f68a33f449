"""Scenario files: typed dataclasses loaded with Drake's ``yaml_load_typed``.

A scenario file holds one mapping whose ``task`` key picks the schema: ``point_2d``
(:class:`PointScenario`, seed sec. 4.1) or ``rod_3d`` (:class:`RodScenario`, seed sec. 4.2).
Unknown keys and wrong types are rejected by ``yaml_load_typed``; values out of range by
:func:`validate`. Command-line overrides ``KEY=VALUE`` (VALUE parsed as YAML, dotted keys for
nested fields) are applied in a second pass with ``defaults=`` as in Drake's hardware_sim.

SI units throughout: metres, radians, seconds; focal lengths and image errors in pixels.
All poses ``p0`` are the initial pose *error* P (seed's notation): for the rod,
(X, Y, Z, alpha - alpha_d, beta - beta_d).

Note: this module must not use ``from __future__ import annotations`` (yaml_load_typed reads
the annotations as types).
"""

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import List

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed

from partial_servo.camera_policies import POLICIES, PolicyParameters
from partial_servo.frames import camera_pose_in_world
from partial_servo.projection import MEASUREMENT_MODELS
from partial_servo.systems.jacobian_controller import ControllerParameters
from partial_servo.systems.measurement import MeasurementParameters
from partial_servo.systems.turntable_camera import TurntableCameraParameters

_logger = logging.getLogger(__name__)


class ScenarioError(ValueError):
    """A scenario file or override that cannot be used; the message is one line for users."""


@dataclass
class Calibration:
    """The controller's beliefs: r_hat = r (1 + r_error), f_hat = f (1 + f_error)."""
    r_error: float = 0.0
    f_error: float = 0.0


@dataclass
class PointScenario:
    """The reduced 2-D task (seed sec. 4.1): a point on a plane, a camera on a circle about it."""
    task: str = "point_2d"
    lam: float = 0.3                  # controller gain lambda, in (0, 2)
    camera_step: float = 0.2          # constant camera step [rad]
    theta0: float = 0.0               # initial camera angle [rad]
    p0: List[float] = field(default_factory=lambda: [7.0, 7.0])  # initial (X, Z) [m]
    eps: float = 0.01                 # converged when |P| < eps [m]
    policy: str = "paper"             # one of camera_policies.POLICIES
    first_direction: float = 1.0      # direction of the first camera step, +1 or -1
    max_steps: int = 2000
    r: float = 20.0                   # camera radius [m]
    f: float = 800.0                  # focal length [px]
    measurement: str = "weak"         # the true camera: "weak" or "perspective"
    pixel_noise: float = 0.0          # std of Gaussian pixel noise [px]
    seed: int = 0                     # seed of the pixel noise
    calibration: Calibration = field(default_factory=Calibration)
    axis_offset: List[float] = field(default_factory=lambda: [0.0, 0.0])  # (x, z) [m]
    period: float = 1.0               # duration of one look-and-move step [s]
    rank_tolerance: float = 1e-9      # relative singular-value cut-off of pinv(J)


@dataclass
class RodScenario:
    """The 3-D rod task (seed sec. 4.2) with the kinematic (ideal) robot."""
    task: str = "rod_3d"
    lam: float = 0.3
    camera_step: float = 0.2
    theta0: float = 0.0
    # (X, Y, Z [m], alpha - alpha_d, beta - beta_d)
    p0: List[float] = field(default_factory=lambda: [0.05, 0.10, -0.06, 0.3, -0.2])
    policy: str = "time_sharing"
    first_direction: float = 1.0
    switch_period: int = 10           # time sharing: steps between target switches
    first_subtask: str = "endpoint"   # time sharing: "endpoint" or "slope"
    position_tolerance: float = 0.001  # converged when |(X, Y, Z)| < this [m] ...
    angle_tolerance_deg: float = 1.0  # ... and the rod-pipe angle < this [deg]
    max_steps: int = 2000
    r: float = 0.35
    f: float = 600.0
    alpha_d: float = 0.2              # the pipe's direction (alpha_d, 1, beta_d)
    beta_d: float = -0.1
    rod_length: float = 0.1
    pipe_length: float = 0.1
    measurement: str = "weak"
    pixel_noise: float = 0.0
    seed: int = 0
    calibration: Calibration = field(default_factory=Calibration)
    axis_offset: List[float] = field(default_factory=lambda: [0.0, 0.0])
    period: float = 1.0
    rank_tolerance: float = 1e-9


@dataclass
class Occlusion:
    """Which cameras of the stereo pair are available at each step."""
    probability: float = 0.5          # each camera occluded independently with this probability
    pattern: list[list[float]] = field(default_factory=list)  # rows of 0/1, cycled; overrides
    seed: int = 0


@dataclass
class StereoScenario:
    """The rod task with two fixed cameras, occluded in turn (seed secs. 1 and 3): each step the
    same generic controller uses the rows of the cameras that see the rods."""
    task: str = "stereo_rod_3d"
    lam: float = 0.5
    p0: List[float] = field(default_factory=lambda: [0.05, 0.10, -0.06, 0.3, -0.2])
    camera_angles: List[float] = field(default_factory=lambda: [0.0, 1.2])  # theta of each camera
    occlusion: Occlusion = field(default_factory=Occlusion)
    position_tolerance: float = 0.001
    angle_tolerance_deg: float = 1.0
    max_steps: int = 500
    r: float = 0.35
    f: float = 600.0
    alpha_d: float = 0.2
    beta_d: float = -0.1
    rod_length: float = 0.1
    pipe_length: float = 0.1
    measurement: str = "weak"
    calibration: Calibration = field(default_factory=Calibration)
    period: float = 1.0
    rank_tolerance: float = 1e-9


@dataclass
class CellCalibration:
    """The cell's rough calibration (seed sec. 5): the controller believes the camera radius
    r (1 + r_error) and the focal length f (1 + f_error); an error of the measured base-to-table
    distance's lateral component [m] turns its task frame by atan(error / base distance)."""
    r_error: float = 0.0
    f_error: float = 0.0
    base_to_table_error: float = 0.0


@dataclass
class InsertionScenario:
    """The robot cell (seed sec. 5): a MultibodyPlant arm, a rendered camera on a turntable,
    crossing-point measurements, alignment then insertion."""
    task: str = "rod_insertion"
    lam: float = 0.3
    camera_step: float = 0.2
    theta0: float = 0.0
    # Start: the rod's lower end and direction relative to the pipe top (tilted, above it).
    p0: List[float] = field(default_factory=lambda: [0.03, 0.08, -0.03, 0.3, -0.25])
    policy: str = "time_sharing"
    first_direction: float = 1.0
    switch_period: int = 10
    first_subtask: str = "endpoint"
    r: float = 0.35                   # camera radius [m]
    f: float = 500.0                  # focal length [px]
    width: int = 640
    height: int = 480
    alpha_d: float = 0.2              # the pipe's direction (alpha_d, 1, beta_d)
    beta_d: float = -0.1
    pipe_length: float = 0.12
    bore_radius: float = 0.007        # the rod's radius is 0.005 m (models/arm6.urdf)
    outer_radius: float = 0.010
    pipe_top_height: float = 0.30     # [m] above the floor
    base_distance: float = 0.65       # the arm's base from the table's centre [m]
    line_spacing: int = 20            # crossing-point lines [px]
    goal_offset_px: float = 80.0      # alignment goal above the pipe's upper end [px]
    aligned_px: float = 1.5           # stage switch: |ix|, |iy| errors below this ...
    aligned_slope: float = 0.01       # ... and the slope error below this ...
    aligned_steps: int = 6            # ... on this many consecutive images ...
    aligned_span: float = 0.6         # ... whose camera angles span this much [rad]
    insertion_depth: float = 0.02     # stop when the rod's end is this deep in the pipe [m]
    push_along_rod: bool = True       # insertion: make the vertical move along the rod's axis
    period: float = 0.4               # one look-and-move step [s] (the camera rate)
    plant_time_step: float = 0.002
    max_steps: int = 200
    calibration: CellCalibration = field(default_factory=CellCalibration)
    rank_tolerance: float = 1e-9


SCHEMAS = {"point_2d": PointScenario, "rod_3d": RodScenario, "stereo_rod_3d": StereoScenario,
           "rod_insertion": InsertionScenario}
POSE_SIZES = {"point_2d": 2, "rod_3d": 5, "stereo_rod_3d": 5, "rod_insertion": 5}
SUBTASKS = {"point_2d": ("endpoint",), "rod_3d": ("endpoint", "slope"), "stereo_rod_3d": (),
            "rod_insertion": ("endpoint", "slope")}


def _one_line(error):
    return " ".join(str(error).split())


def _nested(dotted_key, value):
    data = value
    for part in reversed(dotted_key.split(".")):
        data = {part: data}
    return data


def _merge(into, data):
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def parse_overrides(overrides):
    """["a.b=1", "p0=[7,7]"] -> nested dict; VALUE parsed as YAML."""
    data = {}
    for item in overrides or []:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(f"override {item!r} is not KEY=VALUE")
        try:
            value = yaml_load(data=f"value: {text}")["value"]
        except Exception as error:  # yaml parser errors are RuntimeError
            raise ScenarioError(f"override {item!r}: cannot parse the value: {_one_line(error)}")
        _merge(data, _nested(key, value))
    return data


def _typed_load(schema, data, defaults, where):
    """yaml_load_typed with a message that names the offending key when it can."""
    try:
        if defaults is None:
            return yaml_load_typed(schema=schema, data=yaml_dump(data))
        return yaml_load_typed(schema=schema, data=yaml_dump(data), defaults=defaults)
    except Exception as error:
        message = _one_line(error)
        base = defaults if defaults is not None else schema()
        for key, value in data.items():
            try:
                yaml_load_typed(schema=schema, data=yaml_dump({key: value}), defaults=base)
            except Exception as key_error:
                if "unknown to the schema" not in str(key_error):
                    message = f"key {key!r}: {_one_line(key_error)}"
                break
        raise ScenarioError(f"{where}: {message}")


def load_scenario(path, overrides=None):
    """Load, override and validate a scenario file.

    Args:
        path: YAML file with one mapping; its ``task`` picks the schema.
        overrides: list of "KEY=VALUE" strings.

    Returns:
        A validated :class:`PointScenario` or :class:`RodScenario`.

    Raises:
        ScenarioError: with a one-line message naming the file and the problem.
    """
    try:
        with open(path, encoding="utf-8") as stream:
            text = stream.read()
    except OSError as error:
        raise ScenarioError(f"cannot read scenario file {path}: {error.strerror}")
    try:
        raw = yaml_load(data=text)
    except Exception as error:
        raise ScenarioError(f"{path}: not valid YAML: {_one_line(error)}")
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: expected a mapping of scenario keys")
    task = raw.get("task")
    if task not in SCHEMAS:
        raise ScenarioError(f"{path}: 'task' must be one of {', '.join(SCHEMAS)} (got {task!r})")
    schema = SCHEMAS[task]
    scenario = _typed_load(schema, raw, None, path)
    override_data = parse_overrides(overrides)
    if override_data:
        if "task" in override_data and override_data["task"] != task:
            raise ScenarioError("override: 'task' cannot be changed, use another scenario file")
        scenario = _typed_load(schema, override_data, scenario, "override")
    validate(scenario)
    return scenario


def _require(condition, message):
    if not condition:
        raise ScenarioError(message)


def validate(scenario):
    """Check ranges; raise ScenarioError naming the key. Warn about a static camera."""
    task = scenario.task
    _require(task in SCHEMAS, f"task must be one of {', '.join(SCHEMAS)} (got {task!r})")
    numbers = {name: value for name, value in dataclasses.asdict(scenario).items()
               if isinstance(value, (int, float)) and not isinstance(value, bool)}
    for name, value in numbers.items():
        _require(math.isfinite(value), f"{name} must be a finite number (got {value})")
    _require(0.0 < scenario.lam < 2.0,
             f"lam must lie in (0, 2) for convergence (Theorem 1); got {scenario.lam}")
    _require(scenario.r > 0.0, f"r (camera radius) must be positive; got {scenario.r}")
    _require(scenario.f > 0.0, f"f (focal length) must be positive; got {scenario.f}")
    model = getattr(scenario, "measurement", "weak")  # the cell renders: always a real camera
    _require(model in MEASUREMENT_MODELS,
             f"measurement must be one of {', '.join(MEASUREMENT_MODELS)}; got {model!r}")
    _require(len(scenario.p0) == POSE_SIZES[task],
             f"p0 must have {POSE_SIZES[task]} entries for task {task}; got {len(scenario.p0)}")
    _require(all(math.isfinite(v) for v in scenario.p0), "p0 must hold finite numbers")
    _require(scenario.max_steps >= 1, f"max_steps must be at least 1; got {scenario.max_steps}")
    _require(scenario.period > 0.0, f"period must be positive; got {scenario.period}")
    _require(0.0 < scenario.rank_tolerance < 1.0,
             f"rank_tolerance must lie in (0, 1); got {scenario.rank_tolerance}")
    for name in ("r_error", "f_error"):
        value = getattr(scenario.calibration, name)
        _require(value is not None, f"calibration.{name} must be set")
        _require(math.isfinite(value) and value > -1.0,
                 f"calibration.{name} must be > -1 (the belief must stay positive); got {value}")
    if task == "point_2d":
        _require(scenario.eps > 0.0, f"eps must be positive; got {scenario.eps}")
    elif task == "rod_insertion":
        _validate_cell(scenario)
    else:
        _require(scenario.position_tolerance > 0.0, "position_tolerance must be positive")
        _require(0.0 < scenario.angle_tolerance_deg < 90.0, "angle_tolerance_deg must lie in (0, 90)")
        _require(scenario.rod_length > 0.0 and scenario.pipe_length > 0.0,
                 "rod_length and pipe_length must be positive")
    if task == "rod_insertion":
        _validate_moving_camera(scenario)
        return scenario
    if task == "stereo_rod_3d":
        _validate_stereo(scenario)
    else:
        _validate_moving_camera(scenario)
    _check_initial_view(scenario)
    if task != "stereo_rod_3d" and scenario.policy == "static":
        _logger.warning(
            "policy 'static' with a rank-deficient image Jacobian (rank %d < %d): the pose error "
            "along the null space is never corrected, the loop cannot converge",
            POSE_SIZES[task] - (1 if task == "point_2d" else 2), POSE_SIZES[task])
    return scenario


def _validate_moving_camera(scenario):
    task = scenario.task
    _require(scenario.camera_step >= 0.0 and scenario.camera_step < math.pi,
             f"camera_step must lie in [0, pi) rad; got {scenario.camera_step}")
    _require(scenario.policy in POLICIES,
             f"policy must be one of {', '.join(POLICIES)}; got {scenario.policy!r}")
    _require(scenario.first_direction in (1.0, -1.0),
             f"first_direction must be +1 or -1; got {scenario.first_direction}")
    if task != "rod_insertion":
        _require(len(scenario.axis_offset) == 2, "axis_offset must be [x, z]")
        _require(scenario.pixel_noise >= 0.0, f"pixel_noise must be >= 0; got {scenario.pixel_noise}")
    if task in ("rod_3d", "rod_insertion"):
        _require(scenario.switch_period >= 1,
                 f"switch_period must be at least 1; got {scenario.switch_period}")
        _require(scenario.first_subtask in SUBTASKS[task],
                 f"first_subtask must be one of {', '.join(SUBTASKS[task])}; got {scenario.first_subtask!r}")
    if scenario.policy != "static":
        _require(scenario.camera_step > 0.0,
                 f"camera_step must be positive for policy {scenario.policy!r}")


def _validate_cell(scenario):
    _require(scenario.width >= 64 and scenario.height >= 64, "width and height must be at least 64 px")
    _require(scenario.r > scenario.outer_radius + 0.05,
             f"r = {scenario.r} m puts the camera inside or against the pipe (outer radius "
             f"{scenario.outer_radius} m): the camera's circle must clear it by 5 cm")
    _require(0.005 < scenario.bore_radius < scenario.outer_radius,
             "bore_radius must exceed the rod's radius (0.005 m) and be below outer_radius")
    _require(scenario.pipe_length > 0.0 and scenario.pipe_top_height > scenario.pipe_length,
             "the pipe must have a positive length and stand above the floor")
    _require(scenario.line_spacing >= 2, "line_spacing must be at least 2 px")
    _require(scenario.goal_offset_px > 0.0, "goal_offset_px must be positive")
    _require(scenario.aligned_px > 0.0 and scenario.aligned_slope > 0.0 and scenario.aligned_steps >= 1
             and scenario.aligned_span >= 0.0,
             "the alignment criterion (aligned_px, aligned_slope, aligned_steps, aligned_span) must be positive")
    _require(0.0 < scenario.insertion_depth < scenario.pipe_length,
             "insertion_depth must lie between 0 and the pipe's length")
    _require(scenario.plant_time_step > 0.0 and scenario.period >= 20 * scenario.plant_time_step,
             "period must hold at least 20 plant steps (the plant settles between images)")
    _require(scenario.base_distance > 0.3, "base_distance must exceed 0.3 m")
    _require(math.isfinite(scenario.calibration.base_to_table_error), "base_to_table_error must be finite")


def _validate_stereo(scenario):
    _require(len(scenario.camera_angles) >= 1, "camera_angles must name at least one camera")
    _require(all(math.isfinite(a) for a in scenario.camera_angles), "camera_angles must be finite")
    occlusion = scenario.occlusion
    _require(0.0 <= occlusion.probability < 1.0,
             f"occlusion.probability must lie in [0, 1); got {occlusion.probability}")
    for row in occlusion.pattern:
        _require(len(row) == len(scenario.camera_angles) and all(v in (0.0, 1.0) for v in row),
                 f"occlusion.pattern rows must hold one 0 or 1 per camera; got {row}")


def _check_initial_view(scenario):
    """The object must start in front of the camera (else nothing is ever measured)."""
    for camera in camera_parameters_list(scenario):
        X_WC = camera_pose_in_world(camera.theta0, camera.r, camera.axis_offset, camera.p_WT)
        _, valid = measurement_parameters(scenario).image_error(initial_pose(scenario), X_WC)
        _require(bool(valid), "the initial pose p0 is not measurable from the initial camera "
                 f"at theta = {camera.theta0:g} (behind the camera, or the rod is horizontal in the image)")


def scenario_as_dict(scenario):
    """Plain-JSON dictionary of the fully resolved scenario."""
    return dataclasses.asdict(scenario)


def goal_pose(scenario):
    """Absolute pose of the goal in T: the origin (and the pipe's direction for the rod)."""
    if scenario.task == "point_2d":
        return np.zeros(2)
    return np.array([0.0, 0.0, 0.0, scenario.alpha_d, scenario.beta_d])


def initial_pose(scenario):
    """Absolute initial pose q0 = goal + p0."""
    return goal_pose(scenario) + np.asarray(scenario.p0, dtype=float)


def camera_parameters(scenario):
    """The true turntable camera."""
    return TurntableCameraParameters(r=scenario.r, theta0=scenario.theta0, period=scenario.period,
                                     axis_offset=tuple(scenario.axis_offset))


def camera_parameters_list(scenario):
    """Every camera of the scenario (the stereo pair's fixed cameras, or the turntable's)."""
    if scenario.task == "stereo_rod_3d":
        return [TurntableCameraParameters(r=scenario.r, theta0=float(theta), period=scenario.period)
                for theta in scenario.camera_angles]
    return [camera_parameters(scenario)]


def measurement_parameters(scenario):
    """The true camera model (geometric measurement)."""
    if scenario.task == "point_2d":
        return MeasurementParameters(task="point_2d", model=scenario.measurement, f=scenario.f)
    # The rod task and the stereo pair's cameras measure the same rod.
    return MeasurementParameters(task="rod_3d", model=scenario.measurement, f=scenario.f,
                                 alpha_d=scenario.alpha_d, beta_d=scenario.beta_d,
                                 rod_length=scenario.rod_length, pipe_length=scenario.pipe_length)


def controller_parameters(scenario):
    """The controller with its (possibly wrong) beliefs of r and f."""
    stereo = scenario.task == "stereo_rod_3d"
    return ControllerParameters(task="rod_3d" if stereo else scenario.task, lam=scenario.lam,
                                r=scenario.r * (1.0 + scenario.calibration.r_error),
                                f=scenario.f * (1.0 + scenario.calibration.f_error),
                                rank_tolerance=scenario.rank_tolerance,
                                camera_count=len(scenario.camera_angles) if stereo else 1)


def policy_parameters(scenario):
    """The camera policy; it converts ix to cX with the controller's belief of f / r."""
    first_subtask = SUBTASKS[scenario.task].index(getattr(scenario, "first_subtask", "endpoint"))
    return PolicyParameters(name=scenario.policy, camera_step=scenario.camera_step,
                            first_direction=scenario.first_direction,
                            switch_period=getattr(scenario, "switch_period", 10),
                            first_subtask=first_subtask, k=controller_parameters(scenario).k)
