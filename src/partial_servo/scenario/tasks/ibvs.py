"""Image-based visual servoing of point features (ViSP's 4-point tutorial) as a scenario block:
``task: !IbvsPoints``."""

import logging
import math
from dataclasses import dataclass
from typing import List

import numpy as np

from partial_servo.maths import ibvs
from partial_servo.maths.sequencing import DEFAULT_SMOOTH_START_RATE, VelocityShaping
from partial_servo.scenario.checks import finite_list, require
from partial_servo.scenario.keys import key
from partial_servo.scenario.registry import TaskKind, register_task

_logger = logging.getLogger("partial_servo.scenario")


# The order of a ViSP pose vector (task.desired_pose, task.p0).
_POSE_ORDER = ("tx", "ty", "tz", "tux", "tuy", "tuz")


@dataclass
class IbvsPoints:
    """Image-based visual servoing of point features with a free-flying eye-in-hand camera
    (ViSP's ``tutorial-ibvs-4pts``; the mathematics in :mod:`partial_servo.maths.ibvs`): the paper's
    general controller dP = -lam pinv(J) E on its classic full-information instance, J the
    interaction matrix L of the points' normalised image coordinates.

    The shared blocks: camera.period is the sampling time dt [s]; controller.lam the gain
    [1/s] of V = -lam pinv(L) E (the paper's gain per step is lam dt); stop.eps the tolerance on
    |E| (normalised image units); stop.max_steps the most velocity commands.
    """

    points: list[list[float]] = key(
        factory=lambda: [[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]],
        doc="The object's points (x, y, z) in its frame O, 1 to 1000 distinct points (four for ViSP's "
        "square; two give the partial-information variant, rank 4 of 6).",
        unit="m",
        range="[-100, 100]",
    )
    desired_pose: List[float] = key(
        factory=lambda: [0.0, 0.0, 0.75, 0.0, 0.0, 0.0],
        doc="The desired camera pose cdMo as ViSP's pose vector (tx, ty, tz, tux, tuy, tuz): a "
        "translation [m] and a theta-u rotation vector [rad].",
        unit="m, rad",
        range="[-100, 100]",
    )
    p0: List[float] = key(
        factory=lambda: [0.15, -0.1, 0.25, 10 * math.pi / 180, -10 * math.pi / 180, 50 * math.pi / 180],
        doc="The initial pose error in the same order (tx, ty, tz, tux, tuy, tuz): the initial cMo is "
        "desired_pose + p0, entry by entry.",
        unit="m, rad",
        range="[-1000, 1000]",
    )
    interaction: str = key(
        "current",
        "The interaction matrix fed to the controller: `current` (at the current features and true "
        "depths), `desired` or `mean` (ViSP's CURRENT, DESIRED, MEAN).",
        choices=ibvs.INTERACTIONS,
    )
    principal_point: List[float] = key(
        factory=lambda: [320.0, 240.0],
        doc="(u0, v0) of the pixel figures (the focal length is camera.f).",
        unit="px",
        range="[-1e5, 1e5]",
    )
    image_size: List[int] = key(
        factory=lambda: [640, 480],
        doc="(width, height) of the pixel figures, each in [16, 16384].",
        unit="px",
        range="[16, 16384]",
    )
    max_linear_velocity: float = key(
        0.0,
        "The camera's velocity limit on each linear component (0: none). A command over a limit is "
        "scaled down whole, keeping its direction (ViSP's vpRobot::saturateVelocities; Corke's vmax).",
        unit="m/s",
        range="[0, 100]",
    )
    max_angular_velocity: float = key(
        0.0,
        "The limit on each angular component, as task.max_linear_velocity (0: none).",
        unit="rad/s",
        range="[0, 100]",
    )
    smooth_start: bool = key(
        False,
        "Start the command from rest: V = -lam (e1 - e1(0) exp(-mu t)), e1 = pinv(L) E (ViSP's continuous "
        "sequencing, vpServo::computeControlLaw(t)).",
    )
    smooth_start_rate: float = key(
        DEFAULT_SMOOTH_START_RATE,
        "The smooth start's mu (ViSP's vpServo::setMu): the command's rise has time constant 1 / mu.",
        unit="1/s",
        range="(0, 1e4]",
    )

    label = "IBVS task"
    unmeasurable = "a point is behind the camera"

    @property
    def maths(self):
        """The task's sizes, pose 6 and E 2n (:func:`partial_servo.maths.ibvs.point_feature_task`)."""
        return ibvs.point_feature_task(len(self.points))

    def validate(self):
        require(
            self.points is not None and 1 <= len(self.points) <= 1000, "task.points must list between 1 and 1000 points"
        )
        for index, point in enumerate(self.points):
            finite_list(f"task.points[{index}]", point, 3)
        require(
            len({tuple(point) for point in self.points}) == len(self.points),
            "task.points must be distinct (a repeated point repeats its rows of L)",
        )
        finite_list("task.desired_pose", self.desired_pose, 6, _POSE_ORDER)
        finite_list("task.p0", self.p0, 6, _POSE_ORDER)
        require(
            self.interaction in ibvs.INTERACTIONS,
            f"task.interaction must be one of {', '.join(ibvs.INTERACTIONS)}; got {self.interaction!r}",
        )
        for name in ("max_linear_velocity", "max_angular_velocity", "smooth_start_rate"):
            value = getattr(self, name)
            require(
                isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0,
                f"task.{name} must be a finite number >= 0; got {value}",
            )
        require(self.smooth_start_rate > 0.0, f"task.smooth_start_rate must be positive; got {self.smooth_start_rate}")
        require(
            isinstance(self.smooth_start, bool), f"task.smooth_start must be true or false; got {self.smooth_start!r}"
        )
        finite_list("task.principal_point", self.principal_point, 2, ("u0", "v0"))
        require(
            self.image_size is not None
            and len(self.image_size) == 2
            and all(isinstance(v, int) and 16 <= v <= 16384 for v in self.image_size),
            f"task.image_size must be two whole numbers of pixels in [16, 16384]; got {self.image_size}",
        )
        for name, pose in (
            ("task.desired_pose", self.goal_pose()),
            ("task.p0 (the initial pose is task.desired_pose + task.p0)", self.initial_pose()),
        ):
            _, _, valid = ibvs.project_points(ibvs.camera_pose_vector(pose), self.object_points())
            require(valid, f"{name}: {self.unmeasurable} (every point needs a positive depth)")

    def velocity_shaping(self):
        """The command's :class:`partial_servo.maths.sequencing.VelocityShaping` (limits, smooth start)."""
        return VelocityShaping(
            max_linear=float(self.max_linear_velocity),
            max_angular=float(self.max_angular_velocity),
            smooth_start_rate=float(self.smooth_start_rate) if self.smooth_start else 0.0,
        )

    def object_points(self):
        """(n, 3) the points in O [m] (O is the IBVS diagram's world frame)."""
        return np.asarray(self.points, dtype=float)

    def goal_pose(self):
        """The desired pose vector of cMo (6,)."""
        return np.asarray(self.desired_pose, dtype=float)

    def initial_pose(self):
        """The initial pose vector of cMo, goal + p0 (6,)."""
        return self.goal_pose() + np.asarray(self.p0, dtype=float)

    def desired_features(self):
        """(s* (2n,), Z* (n,) [m]) of the points seen from the desired pose."""
        s_star, Z_star, _ = ibvs.project_points(ibvs.camera_pose_vector(self.goal_pose()), self.object_points())
        return s_star, Z_star

    def errors(self, q):
        """Named true errors of pose vectors q (..., 6): the camera's ``translation`` [m] and
        ``rotation`` [rad] from the desired camera pose (:func:`partial_servo.maths.ibvs.camera_pose_error`)."""
        q = np.asarray(q, dtype=float)
        rows = np.array([ibvs.camera_pose_error(row, self.goal_pose()) for row in q.reshape(-1, 6)])
        return {"translation": rows[:, 0].reshape(q.shape[:-1]), "rotation": rows[:, 1].reshape(q.shape[:-1])}

    def done(self, image_error, stop):
        """Whether |E| < stop.eps (normalised image units), for E (..., 2n)."""
        return np.linalg.norm(np.asarray(image_error), axis=-1) < stop.eps

    def travel(self, q):
        """The camera centre's path length [m] through pose vectors q (n, 6)."""
        centres = np.array([ibvs.camera_centre(row) for row in np.asarray(q, dtype=float).reshape(-1, 6)])
        return float(np.sum(np.linalg.norm(np.diff(centres, axis=0), axis=1)))


def check_ibvs(scenario, check_gain, warn):
    """The IBVS task's checks across blocks: the gain per sampling period lam dt in (0, 2) (the
    paper's gain of the twist V dt; for the adaptive gain, both of its ends), and a warning when
    fewer than three points leave the pose
    partly unobserved."""
    task, controller = scenario.task, scenario.controller
    for name in ("lam", "gain_at_zero", "gain_at_infinity") if check_gain else ():
        value = getattr(controller, name)
        gain = value * scenario.camera.period
        require(
            0.0 < gain < 2.0,
            f"controller.{name} * camera.period (the gain per step, lam dt) must lie in (0, 2) for "
            f"convergence (Theorem 1); got {value:g} * {scenario.camera.period:g} = {gain:g}",
        )
    rank = task.maths.rank
    if warn and rank < task.maths.pose_size:
        _logger.warning(
            "%d point(s): the interaction matrix has rank at most %d < %d; the features can converge but "
            "the camera's pose along its %d-D null space is never observed (it ends where the loop "
            "leaves it, not at task.desired_pose)",
            len(task.points),
            rank,
            task.maths.pose_size,
            task.maths.pose_size - rank,
        )


_FREE = "the IBVS camera flies freely"
_PAPER_LAW = "the IBVS task runs the paper's Jacobian controller"
_EXACT = "the IBVS task measures every image, exactly, as ViSP's tutorial"
register_task(
    TaskKind(
        block=IbvsPoints,
        diagram="partial_servo.diagrams.ibvs:build_ibvs_diagram",
        summary_line="partial_servo.report.summary_lines:camera_pose_line",
        turntable=False,
        on_circle=False,
        own_gain_check=True,
        not_applicable={
            "cell": "it is the robot cell's interface (a station and a controller over LCM)",
            "camera.theta0": f"{_FREE} (its start is task.desired_pose + task.p0)",
            "camera.step": f"{_FREE} (the controller commands its velocity)",
            "camera.r": f"{_FREE} (no turntable)",
            "camera.axis_offset": f"{_FREE} (no turntable)",
            "camera.measurement": "the IBVS features are perspective projections (normalised image coordinates)",
            "camera.pixel_noise": "the IBVS task measures noise-free features, as ViSP's tutorial",
            "camera.seed": "the IBVS task measures noise-free features, as ViSP's tutorial",
            "calibration": "the IBVS controller uses the true depths and normalised coordinates",
            "camera.step_error": f"{_FREE} (no turntable)",
            "camera.outlier_probability": _EXACT,
            "camera.outlier_px": _EXACT,
            "camera.dropout_probability": _EXACT,
            "camera.image_noise": "it applies only to the robot cell",
            "camera.cell_image": "it applies only to the robot cell",
            "robot": f"{_FREE}: the controller commands its velocity, which it executes exactly",
            "policy": "the IBVS camera is moved by the controller itself",
            "estimator": "the multi-view estimator runs with a turntable camera",
            "controller.name": _PAPER_LAW,
            "controller.lam_estimate": _PAPER_LAW,
            "stop.angle_tolerance_deg": "the IBVS task stops on the image error, |E| < stop.eps",
        },
        validate=check_ibvs,
        figures="partial_servo.report.ibvs_figures:point_feature_figures",
        sweep_rows="partial_servo.report.ibvs_figures:plot_point_feature_rows",
    )
)
