"""The reduced 2-D task (paper sec. 4.1) as a scenario block: ``task: !PointTask``."""

from dataclasses import dataclass
from typing import List

import numpy as np

from partial_servo.maths.measurement_derivatives import point_linearization
from partial_servo.maths.projection import point_image_error
from partial_servo.maths.tasks import POINT_2D
from partial_servo.scenario.checks import check_kinematic, finite_list
from partial_servo.scenario.keys import key
from partial_servo.scenario.registry import TaskKind, register_task


@dataclass
class PointTask:
    """The reduced 2-D task (paper sec. 4.1): a point on a plane, a camera on a circle about it."""

    p0: List[float] = key(
        factory=lambda: [7.0, 7.0],
        doc="The initial pose error P = (X, Z), the point's position from the goal (the paper: (7, 7)).",
        unit="m",
        range="[-1000, 1000]",
    )

    maths = POINT_2D
    label = "point task"
    unmeasurable = "the point is behind the camera"

    def validate(self):
        finite_list("task.p0", self.p0, self.maths.pose_size, self.maths.pose_labels)

    def goal_pose(self):
        """Absolute pose of the goal in T: the origin."""
        return np.zeros(2)

    def initial_pose(self):
        """Absolute initial pose q0 = goal + p0."""
        return self.goal_pose() + np.asarray(self.p0, dtype=float)

    def errors(self, q):
        """Named true errors of poses q (..., 2): ``distance`` [m] to the goal."""
        return {"distance": np.linalg.norm(np.asarray(q) - self.goal_pose(), axis=-1)}

    def converged(self, q, stop):
        """Whether poses q (..., 2) are within ``stop.eps`` of the goal."""
        return self.errors(q)["distance"] < stop.eps

    def image_error(self, q, X_WC, camera, noise=None):
        """(E, valid) of the true pose q seen from X_WC by ``camera`` (paper eq. 3's ix)."""
        return point_image_error(q, X_WC, camera.f, camera.measurement, (0.0, 0.0, 0.0), noise)

    def float_image_error(self, camera):
        """:meth:`image_error` on one float sample (:mod:`partial_servo.maths.float_kernels`), as
        (q, X_WC, noise) -> (E tuple, valid)."""
        from partial_servo.maths import float_kernels

        if type(self).image_error is not PointTask.image_error:  # a subclass measures its own way
            return None
        return lambda q, X_WC, noise: float_kernels.point_image_error(
            q, X_WC, camera.f, camera.measurement, (0.0, 0.0, 0.0), noise
        )

    def linearized_image_error(self):
        """The estimator's :meth:`image_error` of the pose error with its derivatives in closed
        form (:func:`partial_servo.maths.measurement_derivatives.point_linearization`), as (x,
        theta, r_hat, f_hat, model, gram=False) -> (h, H, G, valid[, G G^T]); None for a subclass
        that measures its own way."""
        if type(self).image_error is not PointTask.image_error or type(self).goal_pose is not PointTask.goal_pose:
            return None
        return point_linearization


register_task(
    TaskKind(
        block=PointTask,
        diagram="partial_servo.diagrams.kinematic:build_kinematic_diagram",
        summary_line="partial_servo.report.summary_lines:distance_line",
        estimator=True,
        twin=True,
        not_applicable={
            "cell": "it is the robot cell's interface (a station and a controller over LCM)",
            "stop.angle_tolerance_deg": "the point task has no angle",
            "policy.switch_period": "the point task has one subtask",
            "calibration.base_to_table_error": "it applies only to the robot cell",
            "camera.image_noise": "it applies only to the robot cell",
            "camera.cell_image": "it applies only to the robot cell",
        },
        validate=check_kinematic,
    )
)
