"""The occluded stereo pair (paper secs. 1 and 3) as a scenario block: ``task: !StereoRods``."""

import logging
from dataclasses import dataclass
from typing import List

import numpy as np

from partial_servo.maths.jacobians import DEFAULT_RANK_TOLERANCE, numerical_rank
from partial_servo.scenario.checks import check_initial_view, finite_list, require
from partial_servo.scenario.keys import key
from partial_servo.scenario.registry import TaskKind, register_task
from partial_servo.scenario.registry import controllers as registry_controllers
from partial_servo.scenario.tasks.rod import RodGeometry

_logger = logging.getLogger("partial_servo.scenario")


@dataclass
class Occlusion:
    """Which cameras of the stereo pair are available at each step."""

    probability: float = key(
        0.5, "Each camera is occluded independently with this probability per step.", range="[0, 1)"
    )
    pattern: list[list[float]] = key(
        factory=list,
        doc="Rows of 0/1, one entry per camera, cycled step by step (overrides the probability); "
        "empty: random occlusions.",
    )
    seed: int = key(
        0, "The seed of the random occlusions (step j's draw depends only on the seed and j).", range="[0, 2^32)"
    )

    def validate(self, camera_count):
        require(
            self.probability is not None and 0.0 <= self.probability < 1.0,
            f"task.occlusion.probability must lie in [0, 1); got {self.probability}",
        )
        for row in self.pattern:
            require(
                len(row) == camera_count and all(v in (0.0, 1.0) for v in row),
                f"task.occlusion.pattern rows must hold one 0 or 1 per camera; got {row}",
            )
        require(self.seed is not None and self.seed >= 0, f"task.occlusion.seed must be >= 0; got {self.seed}")

    def available(self, step_index, camera_count):
        """(n,) bool availability of each of ``camera_count`` cameras at step j."""
        if self.pattern:
            return np.asarray(self.pattern[step_index % len(self.pattern)], dtype=float) > 0.5
        draw = np.random.default_rng([self.seed, step_index]).random(camera_count)
        return draw >= self.probability


@dataclass
class StereoRods(RodGeometry):
    """The rod task with fixed cameras occluded in turn (paper secs. 1 and 3): each step the same
    generic controller uses the rows of the cameras that see the rods.
    """

    camera_angles: List[float] = key(
        factory=lambda: [0.0, 1.2],
        doc="The angle theta of each fixed camera (at least one) on the circle of radius camera.r.",
        unit="rad",
        range="[-2pi, 2pi]",
    )
    occlusion: Occlusion = key(factory=Occlusion, doc="Which cameras are available at each step.")

    label = "stereo pair"

    def validate(self):
        RodGeometry.validate(self)
        require(len(self.camera_angles) >= 1, "task.camera_angles must name at least one camera")
        finite_list("task.camera_angles", self.camera_angles)
        self.occlusion.validate(len(self.camera_angles))

    def spanning_problem(self, k, rank_tolerance=DEFAULT_RANK_TOLERANCE):
        """Why no block of views can span the pose space (Theorem 1), or None.

        Every view the loop ever gets is one of the cameras that the occlusion makes available
        at some step: all of them with a random occlusion (its probability is below 1), those of
        the pattern's rows with a pattern. The weak-perspective Jacobians of those cameras
        (``k``: the controller's image scale f / r [px/m]), stacked, must have rank
        ``pose_size``; else the pose error along their common null space is never measured and
        the loop cannot converge, however long it runs."""
        size = self.maths.pose_size
        if self.occlusion.pattern:
            seen = sorted({i for row in self.occlusion.pattern for i, v in enumerate(row) if v > 0.5})
            where = f"task.occlusion.pattern {self.occlusion.pattern} makes " + (
                f"only camera(s) {', '.join(str(i + 1) for i in seen)} available" if seen else "no camera available"
            )
        else:
            seen = list(range(len(self.camera_angles)))
            where = f"task.camera_angles {list(self.camera_angles)}"
        if seen:
            stacked = np.concatenate([self.maths.weak_jacobian(float(self.camera_angles[i]), k) for i in seen])
            rank = numerical_rank(stacked, rank_tolerance)
        else:
            rank = 0
        if rank >= size:
            return None
        if seen and self.occlusion.pattern:
            # Say whether the cameras themselves could span it, had the pattern used them all.
            every = np.concatenate([self.maths.weak_jacobian(float(t), k) for t in self.camera_angles])
            if numerical_rank(every, rank_tolerance) < size:
                where += f" (and task.camera_angles {list(self.camera_angles)} could not either)"
        reason = ""
        if len(seen) > 1:
            reason = "; cameras at the same angle, or pi apart (theta and theta + pi see the same rows), add no rows"
        return (
            f"{where}: the stacked weak-perspective Jacobian of every view the loop ever gets has "
            f"rank {rank} < {size}, so no block of views spans the {size}-D pose space (Theorem 1)"
            f"{reason}; the pose error along its null space is never measured and the loop cannot "
            "converge"
        )


def check_stereo(scenario, check_gain, warn):
    """The stereo pair's checks across blocks: the start in view of every camera; with ``warn``,
    fixed cameras whose views never span the pose space (Theorem 1: :meth:`StereoRods.spanning_problem`)."""
    check_initial_view(scenario)
    require(
        registry_controllers()[scenario.controller.name].system is None,
        f"controller.name: {scenario.controller.name!r} is a user's one-camera controller; the stereo pair runs "
        "the paper's controller on the rows of every available view (controller.name: jacobian)",
    )
    if warn:
        problem = scenario.task.spanning_problem(
            scenario.calibration.believed_scale(scenario.camera), scenario.controller.rank_tolerance
        )
        if problem is not None:
            _logger.warning("%s", problem)


_FIXED = "the stereo pair's cameras are fixed (task.camera_angles)"
register_task(
    TaskKind(
        block=StereoRods,
        diagram="partial_servo.diagrams.stereo:build_stereo_diagram",
        summary_line="partial_servo.report.summary_lines:position_line",
        turntable=False,
        not_applicable={
            "cell": "it is the robot cell's interface (a station and a controller over LCM)",
            "camera.theta0": _FIXED,
            "camera.step": _FIXED,
            "camera.axis_offset": _FIXED,
            "camera.step_error": _FIXED,
            "policy": _FIXED,
            "estimator": "the multi-view estimator runs with a turntable camera",
            "calibration.base_to_table_error": "it applies only to the robot cell",
            "camera.image_noise": "it applies only to the robot cell",
            "camera.cell_image": "it applies only to the robot cell",
        },
        validate=check_stereo,
    )
)
