"""The 3-D rod task (paper sec. 4.2) as a scenario block: ``task: !RodTask``, and the rod
geometry that the stereo pair and the robot cell share."""

from dataclasses import dataclass
from functools import partial
from typing import List

import numpy as np

from partial_servo.maths.measurement_derivatives import rod_linearization
from partial_servo.maths.projection import rod_direction, rod_image_error
from partial_servo.maths.tasks import ROD_3D
from partial_servo.scenario.checks import check_kinematic, finite, finite_list, require
from partial_servo.scenario.keys import key
from partial_servo.scenario.registry import TaskKind, register_task


def rod_angle_error_deg(q, alpha_d, beta_d):
    """Angle [deg] between the rod's direction (alpha, 1, beta) and the pipe's, for q (..., 5)."""
    q = np.asarray(q)
    cosine = np.sum(
        rod_direction(q[..., 3], q[..., 4]) * rod_direction(np.asarray(alpha_d), np.asarray(beta_d)), axis=-1
    )
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


ROD_P0_DOC = (
    "The initial pose error P = (X, Y, Z, alpha - alpha_d, beta - beta_d): the rod's lower end from "
    "the pipe's upper end [m] and the slope errors of its direction (alpha, 1, beta)."
)


@dataclass
class RodGeometry:
    """What the rod tasks share: a rod to align with a pipe whose direction is (alpha_d, 1,
    beta_d), its pose error P = (X, Y, Z [m], alpha - alpha_d, beta - beta_d), the errors and
    the convergence test. Not a task of its own (no YAML tag).
    """

    p0: List[float] = key(
        factory=lambda: [0.05, 0.10, -0.06, 0.3, -0.2],
        doc=ROD_P0_DOC,
        unit="m (slopes: 1)",
        range="[-1000, 1000]",
    )
    alpha_d: float = key(0.2, "The pipe's direction (alpha_d, 1, beta_d): its x slope.", range="[-5, 5]")
    beta_d: float = key(-0.1, "The pipe's direction (alpha_d, 1, beta_d): its z slope.", range="[-5, 5]")
    rod_length: float = key(0.1, "The rod's length.", unit="m", range="(0, 10]")
    pipe_length: float = key(0.1, "The pipe's length.", unit="m", range="(0, 10]")

    maths = ROD_3D
    label = "rod task"
    unmeasurable = "a point of the rods is behind the camera, or a rod is horizontal in the image"

    def validate(self):
        finite_list("task.p0", self.p0, self.maths.pose_size, self.maths.pose_labels)
        finite("task.alpha_d", self.alpha_d)
        finite("task.beta_d", self.beta_d)
        finite("task.rod_length", self.rod_length)
        finite("task.pipe_length", self.pipe_length)
        require(
            self.rod_length > 0.0 and self.pipe_length > 0.0, "task.rod_length and task.pipe_length must be positive"
        )

    def goal_pose(self):
        """Absolute pose of the goal in T: the pipe's upper end and direction."""
        return np.array([0.0, 0.0, 0.0, self.alpha_d, self.beta_d])

    def initial_pose(self):
        return self.goal_pose() + np.asarray(self.p0, dtype=float)

    def errors(self, q):
        """Named true errors of poses q (..., 5): ``position`` [m] of the rod's lower end from
        the pipe's upper end, ``angle_deg`` between the rod and the pipe."""
        P = np.asarray(q) - self.goal_pose()
        return {
            "position": np.linalg.norm(P[..., :3], axis=-1),
            "angle_deg": rod_angle_error_deg(q, self.alpha_d, self.beta_d),
        }

    def converged(self, q, stop):
        """|(X, Y, Z)| < ``stop.eps`` and the rod-pipe angle < ``stop.angle_tolerance_deg``."""
        errors = self.errors(q)
        return (errors["position"] < stop.eps) & (errors["angle_deg"] < stop.angle_tolerance_deg)

    def image_error(self, q, X_WC, camera, noise=None):
        """(E, valid) of the true pose q seen from X_WC by ``camera`` (paper eq. 8's measurements)."""
        return rod_image_error(
            q,
            X_WC,
            camera.f,
            camera.measurement,
            self.alpha_d,
            self.beta_d,
            self.rod_length,
            self.pipe_length,
            (0.0, 0.0, 0.0),
            noise,
        )

    def float_image_error(self, camera):
        """:meth:`image_error` on one float sample (:mod:`partial_servo.maths.float_kernels`), as
        (q, X_WC, noise) -> (E tuple, valid)."""
        from partial_servo.maths import float_kernels

        if type(self).image_error is not RodGeometry.image_error:  # a subclass measures its own way
            return None
        geometry = (self.alpha_d, self.beta_d, self.rod_length, self.pipe_length)
        return lambda q, X_WC, noise: float_kernels.rod_image_error(
            q, X_WC, camera.f, camera.measurement, *geometry, (0.0, 0.0, 0.0), noise
        )

    def linearized_image_error(self):
        """The estimator's :meth:`image_error` of the pose error with its derivatives in closed
        form (:func:`partial_servo.maths.measurement_derivatives.rod_linearization`), as (x, theta,
        r_hat, f_hat, model, gram=False) -> (h, H, G, valid[, G G^T]); None for a subclass that
        measures its own way."""
        if type(self).image_error is not RodGeometry.image_error or type(self).goal_pose is not RodGeometry.goal_pose:
            return None
        return partial(
            rod_linearization,
            alpha_d=self.alpha_d,
            beta_d=self.beta_d,
            rod_length=self.rod_length,
            pipe_length=self.pipe_length,
        )


@dataclass
class RodTask(RodGeometry):
    """The 3-D rod task (paper sec. 4.2) with the kinematic (ideal) robot and one camera on a
    turntable."""


register_task(
    TaskKind(
        block=RodTask,
        diagram="partial_servo.diagrams.kinematic:build_kinematic_diagram",
        summary_line="partial_servo.report.summary_lines:position_line",
        estimator=True,
        twin=True,
        not_applicable={
            "cell": "it is the robot cell's interface (a station and a controller over LCM)",
            "calibration.base_to_table_error": "it applies only to the robot cell",
            "camera.image_noise": "it applies only to the robot cell",
            "camera.cell_image": "it applies only to the robot cell",
        },
        validate=check_kinematic,
    )
)
