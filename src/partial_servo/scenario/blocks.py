"""The blocks every task shares: ``camera``, ``robot``, ``controller``, ``calibration``,
``policy``, ``estimator`` and ``stop`` (the scenario's sections besides ``task`` and
``simulator``). The imperfect truth (``robot.*``; ``camera.step_error``, ``camera.outlier_*``,
``camera.dropout_probability``) is off by default; its draws are
:mod:`partial_servo.maths.imperfect_truth`'s, from ``camera.seed``.

Every key's declared range is checked first (:mod:`partial_servo.scenario.ranges`); each block
checks what else it needs (``validate``); the checks across blocks are
:meth:`partial_servo.scenario.schema.Scenario.validate`'s and the task kind's
(:mod:`partial_servo.scenario.registry`). SI units: metres, radians, seconds; focal lengths and
image errors in pixels.

This module must not use ``from __future__ import annotations``: ``yaml_load_typed`` reads the
annotations as types.
"""

import math
from dataclasses import dataclass
from typing import List

from partial_servo.maths.camera_policies import policy_names
from partial_servo.maths.gains import (
    DEFAULT_GAIN_AT_INFINITY,
    DEFAULT_GAIN_AT_ZERO,
    DEFAULT_SLOPE_AT_ZERO,
    GAINS,
    adaptive_gain,
    slope_sign_message,
)
from partial_servo.maths.jacobians import DEFAULT_RANK_TOLERANCE
from partial_servo.maths.projection import MEASUREMENT_MODELS
from partial_servo.scenario import registry
from partial_servo.scenario.checks import finite, finite_list, require
from partial_servo.scenario.estimator_block import ESTIMATOR_MODELS, GATE_PROBABILITIES, Estimator  # noqa: F401
from partial_servo.scenario.keys import key

# The images the robot cell can measure (``camera.cell_image``).
CELL_IMAGES = ("colour", "label")


@dataclass
class Camera:
    """The true camera(s): on a turntable about the goal, or the stereo pair's fixed cameras
    (the free-flying IBVS camera uses ``f`` and ``period`` only)."""

    theta0: float = key(
        0.0, "The turntable camera's initial angle theta on its circle (paper eq. 11).", unit="rad", range="[-2pi, 2pi]"
    )
    step: float = key(
        0.2,
        "The camera step per look: how far the camera policy turns the camera between images.",
        unit="rad",
        range="[0, pi)",
    )
    r: float = key(0.35, "The radius of the camera's circle about the goal.", unit="m", range="(0, 1000]")
    f: float = key(600.0, "The focal length.", unit="px", range="(0, 1e6]")
    measurement: str = key(
        "weak",
        "The true camera model: `weak` perspective (the paper's model) or full `perspective`.",
        choices=MEASUREMENT_MODELS,
    )
    pixel_noise: float = key(
        0.0, "The standard deviation of the Gaussian image noise (seed: `camera.seed`).", unit="px", range="[0, 1000]"
    )
    image_noise: float = key(
        0.0,
        "The robot cell only: the standard deviation of the Gaussian noise added to each colour channel "
        "of every rendered colour image before it is measured (rounded, clipped to [0, 255]; image j's "
        "noise depends only on `camera.seed` and j). It needs `camera.cell_image: colour`.",
        unit="grey levels",
        range="[0, 255]",
    )
    cell_image: str = key(
        "colour",
        "The robot cell only: the rendered image it measures, `colour` (the rods found by their colour, "
        "edges to sub-pixel, with `camera.image_noise`) or `label` (the renderer's label image, a perfect "
        "segmentation).",
        choices=CELL_IMAGES,
    )
    seed: int = key(
        0,
        "The seed of the image noise and of the imperfect truth's draws (`robot.*`, `camera.step_error`, "
        "outliers, dropouts): step j's draw depends only on the seed, the knob and j.",
        range="[0, 2^32)",
    )
    axis_offset: List[float] = key(
        factory=lambda: [0.0, 0.0],
        doc="The turntable's axis (x, z) in the task frame: 0 puts it through the goal.",
        unit="m",
        range="[-1000, 1000]",
    )
    period: float = key(
        1.0,
        "One look-and-move step, the camera's rate (the IBVS task's sampling time dt; the robot "
        "cell needs at least 0.3 s and 20 plant steps).",
        unit="s",
        range="(0, 3600]",
    )
    step_error: float = key(
        0.0,
        "The turntable's systematic error: each executed camera step is the commanded one times "
        "(1 + g), g drawn once per run, uniform in +-step_error. The image is taken at the true "
        "angle; the controllers know the commanded one.",
        range="[0, 1)",
    )
    outlier_probability: float = key(
        0.0,
        "The probability per image that one image point of the moving object (the rod: its lower or "
        "upper end, at random; the point task: its point; the robot cell: the rod point that E's "
        "(ix, iy) reads) is off by `camera.outlier_px`.",
        range="[0, 1]",
    )
    outlier_px: float = key(
        40.0,
        "How far an outlier's image point is off, in a uniformly random direction (the point task's "
        "image line: left or right).",
        unit="px",
        range="[0, 1e5]",
    )
    dropout_probability: float = key(
        0.0,
        "The probability per image that the image is lost: not measurable (valid 0, E = 0), as an occluded view.",
        range="[0, 1)",
    )

    def validate(self):
        for name in (
            "theta0",
            "step",
            "r",
            "f",
            "pixel_noise",
            "image_noise",
            "period",
            "step_error",
            "outlier_probability",
            "outlier_px",
            "dropout_probability",
        ):
            finite(f"camera.{name}", getattr(self, name))
        require(self.r > 0.0, f"camera.r (camera radius) must be positive; got {self.r}")
        require(self.f > 0.0, f"camera.f (focal length) must be positive; got {self.f}")
        require(0.0 <= self.step < math.pi, f"camera.step must lie in [0, pi) rad; got {self.step}")
        require(
            self.measurement in MEASUREMENT_MODELS,
            f"camera.measurement must be one of {', '.join(MEASUREMENT_MODELS)}; got {self.measurement!r}",
        )
        require(self.pixel_noise >= 0.0, f"camera.pixel_noise must be >= 0; got {self.pixel_noise}")
        require(
            0.0 <= self.image_noise <= 255.0,
            f"camera.image_noise must lie in [0, 255] grey levels; got {self.image_noise}",
        )
        require(
            self.cell_image in CELL_IMAGES,
            f"camera.cell_image must be one of {', '.join(CELL_IMAGES)}; got {self.cell_image!r}",
        )
        require(
            self.image_noise == 0.0 or self.cell_image == "colour",
            "camera.image_noise is added to the colour image: it needs camera.cell_image: colour "
            f"(got {self.cell_image!r})",
        )
        require(self.seed is not None and 0 <= self.seed < 2**32, f"camera.seed must lie in [0, 2^32); got {self.seed}")
        finite_list("camera.axis_offset", self.axis_offset, 2, ("x", "z"))
        require(self.period > 0.0, f"camera.period must be positive; got {self.period}")
        require(0.0 <= self.step_error < 1.0, f"camera.step_error must lie in [0, 1); got {self.step_error}")
        require(
            0.0 <= self.outlier_probability <= 1.0,
            f"camera.outlier_probability must lie in [0, 1]; got {self.outlier_probability}",
        )
        require(self.outlier_px >= 0.0, f"camera.outlier_px must be >= 0; got {self.outlier_px}")
        require(
            0.0 <= self.dropout_probability < 1.0,
            f"camera.dropout_probability must lie in [0, 1); got {self.dropout_probability}",
        )

    @property
    def corrupts_images(self):
        """Whether images may be outliers or lost (``camera.outlier_probability`` with a
        non-zero ``camera.outlier_px``, or ``camera.dropout_probability``)."""
        return (self.outlier_probability > 0.0 and self.outlier_px > 0.0) or self.dropout_probability > 0.0


@dataclass
class Robot:
    """How the true robot executes a commanded move dP: component i is dP_i (1 + g_i) + n_i,
    g_i drawn once per run uniform in +-``move_error`` (a systematic gain error), n_i Gaussian
    of std ``move_noise``, drawn per move (seed: ``camera.seed``); a zero move (after a lost
    image) is not made. The controller and the estimator see the commanded move."""

    move_error: float = key(
        0.0,
        "The relative systematic error of the executed move: each component is the commanded one "
        "times (1 + g), g drawn once per run and component, uniform in +-move_error.",
        range="[0, 1)",
    )
    move_noise: float = key(
        0.0,
        "The standard deviation of the Gaussian noise added to each executed move, per component "
        "(the rod's slopes get the same number); a zero move is not made, so it gets none.",
        unit="m",
        range="[0, 10]",
    )

    def validate(self):
        """Nothing beyond the keys' declared ranges (:mod:`partial_servo.scenario.ranges`)."""

    @property
    def imperfect(self):
        """Whether the executed move differs from the commanded one."""
        return self.move_error > 0.0 or self.move_noise > 0.0


def _adaptive_range(task):
    return "(0, 2 / camera.period)" if registry.kind_of(task).own_gain_check else "(0, 2)"


@dataclass
class Controller:
    """The controller: ``jacobian``, the paper's dP = -lam pinv(J) E (paper eq. 2), or
    ``estimating``, dP = -lam_estimate P_hat on the multi-view estimate when it is confident and
    the paper's law otherwise (:class:`partial_servo.systems.estimating.EstimatingController`),
    or a user's registered controller."""

    name: str = key(
        "jacobian",
        "The controller: `jacobian` (the paper's law, eq. 2), `estimating` (moves on the multi-view "
        "estimate once it is confident), or one a plugin registers.",
        choices=lambda: tuple(registry.controllers()),
    )
    lam: float = key(
        0.3,
        "The gain lambda of dP = -lam pinv(J) E, in (0, 2) for convergence (Theorem 1); the IBVS "
        "task's lam is a gain [1/s], and lam * camera.period, its gain per step, must lie in (0, 2).",
        range=lambda task: "lam * camera.period in (0, 2)" if registry.kind_of(task).own_gain_check else "(0, 2)",
    )
    rank_tolerance: float = key(
        DEFAULT_RANK_TOLERANCE, "The relative singular-value cut-off of pinv(J).", range="(0, 1)"
    )
    lam_estimate: float = key(1.0, "The estimating controller's gain lam_e of dP = -lam_e P_hat.", range="(0, 2)")
    gain: str = key(
        "constant",
        "The gain of every law with `controller.lam` (the paper's law, the estimating controller's "
        "fallback, IBVS): `constant` (`controller.lam`) or `adaptive`, ViSP's vpAdaptiveGain "
        "lam(x) = (l0 - linf) exp(-l0' x / (l0 - linf)) + linf of x = max abs(pinv(J) E), the largest "
        "entry of the step at gain 1 (`controller.lam` is then unused).",
        choices=GAINS,
    )
    gain_at_zero: float = key(
        DEFAULT_GAIN_AT_ZERO,
        "The adaptive gain's l0 = lam(0), the gain near the goal (ViSP's gain_at_zero); in the units of "
        "`controller.lam`.",
        range=lambda task: _adaptive_range(task),
    )
    gain_at_infinity: float = key(
        DEFAULT_GAIN_AT_INFINITY,
        "The adaptive gain's linf = lam(inf), the gain far from the goal (ViSP's gain_at_infinity).",
        range=lambda task: _adaptive_range(task),
    )
    slope_at_zero: float = key(
        DEFAULT_SLOPE_AT_ZERO,
        "The adaptive gain's l0' = -d lam / dx at x = 0 (ViSP's slope_at_zero): how fast it moves from "
        "l0 towards linf; of the sign of l0 - linf (negative for a gain that rises away from the goal), "
        "else lam(x) turns negative.",
        range="[-1e4, 1e4]",
    )

    def adaptive_gain(self):
        """The :class:`partial_servo.maths.gains.AdaptiveGain` of ``gain: adaptive``, else None."""
        if self.gain != "adaptive":
            return None
        return adaptive_gain(self.gain_at_zero, self.gain_at_infinity, self.slope_at_zero)

    def validate(self, check_gain=True):
        names = registry.controllers()
        require(self.name in names, f"controller.name must be one of {', '.join(names)}; got {self.name!r}")
        finite("controller.lam", self.lam)
        finite("controller.lam_estimate", self.lam_estimate)
        require(0.0 < self.lam_estimate < 2.0, f"controller.lam_estimate must lie in (0, 2); got {self.lam_estimate}")
        finite("controller.rank_tolerance", self.rank_tolerance)
        require(self.gain in GAINS, f"controller.gain must be one of {', '.join(GAINS)}; got {self.gain!r}")
        # The adaptive gain's keys are checked whatever controller.gain is, as every key's range is.
        for name in ("gain_at_zero", "gain_at_infinity", "slope_at_zero"):
            finite(f"controller.{name}", getattr(self, name))
        for name in ("gain_at_zero", "gain_at_infinity"):  # Theorem 1: lam(x) lies between the ends
            value = getattr(self, name)
            require(value > 0.0, f"controller.{name} must be positive; got {value}")
            require(not check_gain or value < 2.0, f"controller.{name} must lie in (0, 2) (Theorem 1); got {value}")
        zero, infinity, slope = self.gain_at_zero, self.gain_at_infinity, self.slope_at_zero
        require(slope * (zero - infinity) >= 0.0, slope_sign_message(zero, infinity, slope, "controller.slope_at_zero"))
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
    """The controller's beliefs: r_hat = r (1 + r_error), f_hat = f (1 + f_error); in the robot
    cell also the measured distance from the arm's base to the table."""

    r_error: float = key(
        0.0, "The relative error of the believed camera radius: r_hat = r (1 + r_error).", range="(-1, 10]"
    )
    f_error: float = key(
        0.0, "The relative error of the believed focal length: f_hat = f (1 + f_error).", range="(-1, 10]"
    )
    base_to_table_error: float = key(
        0.0,
        "The robot cell only: the lateral error of the measured base-to-table distance; it turns "
        "the believed task frame by atan(error / task.base_distance).",
        unit="m",
        range="[-0.5, 0.5]",
    )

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
    """The camera-moving policy of the turntable camera (paper secs. 4.1.3, 4.2.3)."""

    name: str = key(
        "time_sharing",
        "The rule that turns the camera: the paper's four (`paper`, `time_sharing`, "
        "`fixed_rotation`, `static`), `active` (the most informative next view for the multi-view "
        "estimator, `maths.estimating.choose_camera_step`), or one a plugin registers.",
        choices=lambda: policy_names() + ("active",),
    )
    first_direction: float = key(1.0, "The direction of the first camera step, +1 or -1.", choices=(1.0, -1.0))
    switch_period: int = key(10, "Time sharing: the steps between switches of the target subtask.", range="[1, 1e6]")
    first_subtask: str = key(
        "endpoint",
        "Time sharing's first target subtask (the rod: `endpoint` or `slope`).",
        choices=lambda task: tuple(subtask.name for subtask in task.maths.subtasks),
    )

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


@dataclass
class Stop:
    """When a run ends: converged (true error within tolerance) or after ``max_steps`` looks."""

    eps: float = key(
        0.001,
        "The position tolerance: the point's distance, the rod's end from the pipe's, in m; the IBVS "
        "task's image error |E| in normalised image units.",
        unit="m",
        range="(0, 1000]",
    )
    angle_tolerance_deg: float = key(
        1.0,
        "The rod-pipe angle tolerance (the rod tasks; the cell's `converged` also needs it).",
        unit="deg",
        range="(0, 90)",
    )
    max_steps: int = key(2000, "The most looks (images, moves) of a run.", range="[1, 1000000]")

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
