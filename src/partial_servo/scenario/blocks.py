"""The blocks every task shares: ``camera``, ``controller``, ``calibration``, ``policy``,
``estimator`` and ``stop`` (the scenario's sections besides ``task`` and ``simulator``).

Each block checks its own ranges (``validate``); the checks across blocks are
:meth:`partial_servo.scenario.schema.Scenario.validate`'s and the task kind's
(:mod:`partial_servo.scenario.registry`). SI units: metres, radians, seconds; focal lengths and
image errors in pixels.

This module must not use ``from __future__ import annotations``: ``yaml_load_typed`` reads the
annotations as types.
"""

import math
from dataclasses import dataclass, field
from typing import List

from partial_servo.maths.camera_policies import policy_names
from partial_servo.maths.jacobians import DEFAULT_RANK_TOLERANCE
from partial_servo.maths.projection import MEASUREMENT_MODELS
from partial_servo.scenario import registry
from partial_servo.scenario.checks import finite, finite_list, require


@dataclass
class Camera:
    """The true camera(s): on a turntable about the goal, or the stereo pair's fixed cameras.

    ``theta0``: initial angle [rad] (paper eq. 11); ``step``: the camera step per look [rad];
    ``r``: radius of the camera's circle [m]; ``f``: focal length [px]; ``measurement``: the
    true camera model, ``weak`` or ``perspective``; ``pixel_noise``: std of Gaussian image noise
    [px], seeded by ``seed``; ``axis_offset``: the turntable axis (x, z) in the task frame [m];
    ``period``: one look-and-move step [s] (the camera rate).
    """

    theta0: float = 0.0
    step: float = 0.2
    r: float = 0.35
    f: float = 600.0
    measurement: str = "weak"
    pixel_noise: float = 0.0
    seed: int = 0
    axis_offset: List[float] = field(default_factory=lambda: [0.0, 0.0])
    period: float = 1.0

    def validate(self):
        for name in ("theta0", "step", "r", "f", "pixel_noise", "period"):
            finite(f"camera.{name}", getattr(self, name))
        require(self.r > 0.0, f"camera.r (camera radius) must be positive; got {self.r}")
        require(self.f > 0.0, f"camera.f (focal length) must be positive; got {self.f}")
        require(0.0 <= self.step < math.pi, f"camera.step must lie in [0, pi) rad; got {self.step}")
        require(
            self.measurement in MEASUREMENT_MODELS,
            f"camera.measurement must be one of {', '.join(MEASUREMENT_MODELS)}; got {self.measurement!r}",
        )
        require(self.pixel_noise >= 0.0, f"camera.pixel_noise must be >= 0; got {self.pixel_noise}")
        require(self.seed is not None and 0 <= self.seed < 2**32, f"camera.seed must lie in [0, 2^32); got {self.seed}")
        finite_list("camera.axis_offset", self.axis_offset, 2)
        require(self.period > 0.0, f"camera.period must be positive; got {self.period}")


@dataclass
class Controller:
    """The controller: ``jacobian``, the paper's dP = -lam pinv(J) E (paper eq. 2), or
    ``estimating``, dP = -lam_estimate P_hat on the multi-view estimate when it is confident and
    the paper's law otherwise (:class:`partial_servo.systems.estimating.EstimatingController`).

    ``lam``: the gain lambda, in (0, 2) for convergence (Theorem 1; the IBVS task's is a gain
    [1/s], and lam x camera.period, its gain per step, must lie in (0, 2)); ``rank_tolerance``: the
    relative singular-value cut-off of pinv(J); ``lam_estimate``: lam_e, in (0, 2).
    """

    name: str = "jacobian"
    lam: float = 0.3
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE
    lam_estimate: float = 1.0

    def validate(self, check_gain=True):
        names = registry.controllers()
        require(self.name in names, f"controller.name must be one of {', '.join(names)}; got {self.name!r}")
        finite("controller.lam", self.lam)
        finite("controller.lam_estimate", self.lam_estimate)
        require(0.0 < self.lam_estimate < 2.0, f"controller.lam_estimate must lie in (0, 2); got {self.lam_estimate}")
        finite("controller.rank_tolerance", self.rank_tolerance)
        if check_gain:
            require(
                0.0 < self.lam < 2.0, f"controller.lam must lie in (0, 2) for convergence (Theorem 1); got {self.lam}"
            )
        else:
            require(self.lam > 0.0, f"controller.lam must be positive; got {self.lam}")
        require(
            0.0 < self.rank_tolerance < 1.0, f"controller.rank_tolerance must lie in (0, 1); got {self.rank_tolerance}"
        )


@dataclass
class Calibration:
    """The controller's beliefs: r_hat = r (1 + r_error), f_hat = f (1 + f_error). In the robot
    cell, ``base_to_table_error`` [m] (the lateral error of the measured base-to-table distance)
    turns the believed task frame by atan(error / base distance)."""

    r_error: float = 0.0
    f_error: float = 0.0
    base_to_table_error: float = 0.0

    def validate(self):
        for name in ("r_error", "f_error"):
            value = getattr(self, name)
            finite(f"calibration.{name}", value)
            require(value > -1.0, f"calibration.{name} must be > -1 (the belief must stay positive); got {value}")
        finite("calibration.base_to_table_error", self.base_to_table_error)

    def believed(self, camera):
        """(r_hat, f_hat): the controller's belief of the camera's radius and focal length."""
        return camera.r * (1.0 + self.r_error), camera.f * (1.0 + self.f_error)

    def believed_scale(self, camera):
        """k_hat = f_hat / r_hat [px/m]: the believed image scale of the weak-perspective model."""
        r_hat, f_hat = self.believed(camera)
        return f_hat / r_hat


@dataclass
class Policy:
    """The camera-moving policy (paper secs. 4.1.3, 4.2.3).

    ``name``: paper | time_sharing | fixed_rotation | static | active (the most informative next
    view for the multi-view estimator, :func:`partial_servo.maths.estimating.choose_camera_step`);
    ``first_direction``: the first
    camera step's direction, +1 or -1; ``switch_period``: time sharing: steps between target
    switches; ``first_subtask``: time sharing's first target, ``endpoint`` or ``slope``.
    """

    name: str = "time_sharing"
    first_direction: float = 1.0
    switch_period: int = 10
    first_subtask: str = "endpoint"

    def validate(self, task):
        names = policy_names() + ("active",)
        require(self.name in names, f"policy.name must be one of {', '.join(names)}; got {self.name!r}")
        require(
            self.first_direction in (1.0, -1.0), f"policy.first_direction must be +1 or -1; got {self.first_direction}"
        )
        require(
            self.switch_period is not None and self.switch_period >= 1,
            f"policy.switch_period must be at least 1; got {self.switch_period}",
        )
        names = [subtask.name for subtask in task.maths.subtasks]
        require(
            self.first_subtask in names,
            f"policy.first_subtask must be one of {', '.join(names)} for the {task.label}; got {self.first_subtask!r}",
        )

    def first_subtask_index(self, task):
        return [subtask.name for subtask in task.maths.subtasks].index(self.first_subtask)


ESTIMATOR_MODELS = ("perspective", "weak")
GATE_PROBABILITIES = (0.99, 0.999, 0.9999)


@dataclass
class Estimator:
    """The multi-view estimator (:mod:`partial_servo.maths.estimating`), used by ``controller.name:
    estimating`` and ``policy.name: active``.

    ``model``: its measurement model, ``perspective`` or ``weak``; ``pixel_noise``: the image
    noise it assumes [px] (> 0); ``prior_position_std`` [m], ``prior_slope_std``: its prior on
    P; ``calibration_std``: its prior on the relative errors of r and f; ``move_noise``,
    ``move_noise_abs`` [m]: a move dP is executed to within move_noise |dP| + move_noise_abs;
    ``gate_probability``: the chi^2 probability of the innovation test (0.99, 0.999, 0.9999);
    ``confident_std``: the estimate moves the robot once every direction of P is known to within
    this many stop tolerances (one sigma); ``iterations``: Gauss-Newton iterations per image.
    """

    model: str = "perspective"
    pixel_noise: float = 0.5
    prior_position_std: float = 0.1
    prior_slope_std: float = 0.5
    calibration_std: float = 0.2
    move_noise: float = 0.02
    move_noise_abs: float = 1e-4
    gate_probability: float = 0.999
    confident_std: float = 10.0
    iterations: int = 5

    def validate(self):
        require(
            self.model in ESTIMATOR_MODELS,
            f"estimator.model must be one of {', '.join(ESTIMATOR_MODELS)}; got {self.model!r}",
        )
        for name in (
            "pixel_noise",
            "prior_position_std",
            "prior_slope_std",
            "calibration_std",
            "move_noise",
            "move_noise_abs",
            "confident_std",
        ):
            finite(f"estimator.{name}", getattr(self, name))
        for name in ("pixel_noise", "prior_position_std", "prior_slope_std", "calibration_std", "confident_std"):
            require(getattr(self, name) > 0.0, f"estimator.{name} must be positive; got {getattr(self, name)}")
        require(self.move_noise >= 0.0 and self.move_noise_abs >= 0.0, "estimator.move_noise must be >= 0")
        require(
            self.gate_probability in GATE_PROBABILITIES,
            f"estimator.gate_probability must be one of {', '.join(map(str, GATE_PROBABILITIES))}",
        )
        require(
            self.iterations is not None and 1 <= self.iterations <= 50,
            f"estimator.iterations must lie in [1, 50]; got {self.iterations}",
        )


@dataclass
class Stop:
    """When a run ends: converged (true error within tolerance) or after ``max_steps`` looks.

    ``eps``: the position tolerance [m] (point: |P|; rod: |(X, Y, Z)|); ``angle_tolerance_deg``:
    the rod-pipe angle tolerance [deg] (rod tasks; the cell's ``converged`` also needs it).
    """

    eps: float = 0.001
    angle_tolerance_deg: float = 1.0
    max_steps: int = 2000

    def validate(self):
        finite("stop.eps", self.eps)
        finite("stop.angle_tolerance_deg", self.angle_tolerance_deg)
        require(self.eps > 0.0, f"stop.eps must be positive; got {self.eps}")
        require(
            0.0 < self.angle_tolerance_deg < 90.0,
            f"stop.angle_tolerance_deg must lie in (0, 90); got {self.angle_tolerance_deg}",
        )
        require(
            self.max_steps is not None and 1 <= self.max_steps <= 1_000_000,
            f"stop.max_steps must lie in [1, 1000000]; got {self.max_steps}",
        )
