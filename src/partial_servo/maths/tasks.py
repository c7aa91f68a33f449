"""The two tasks of the paper as data: sizes, subprocesses and weak-perspective Jacobians.

- ``point_2d`` (paper sec. 4.1): pose P = (X, Z) [m], error E = (ix,) [px].
- ``rod_3d`` (paper sec. 4.2): pose P = (X, Y, Z, alpha - alpha_d, beta - beta_d), error
  E = (ix, iy, i_alpha - i_alpha_d) [px, px, 1].

A *subtask* is one of the 2-D "point on a plane" subprocesses of paper sec. 4.2.2, observed
through one error row: ``observed = E[row] / k`` (or ``E[row]`` for the slope), with pose
components ``pose_indices`` playing the roles of (X, Z) in paper sec. 4.1. The 3-D task's Y is
observed fully through iy and needs no subtask.
"""

from dataclasses import dataclass
from typing import Callable

from partial_servo.maths.float_kernels import point_weak_move, rod_weak_move
from partial_servo.maths.jacobians import weak_jacobian_2d, weak_jacobian_3d


@dataclass(frozen=True)
class Subtask:
    name: str
    error_row: int
    pose_indices: tuple
    divide_by_k: bool


@dataclass(frozen=True)
class Task:
    """One task's sizes and Jacobian. ``position_size``: the leading pose entries that are a
    position (the controlled point's travel is measured on them); ``float_move``: the
    controller's step on one float sample in closed form (:func:`partial_servo.maths.float_kernels.weak_move`),
    or None (the general pseudo-inverse serves); ``title``: its name in figures; ``point_size``:
    the coordinates of one image point in the pixel noise (the rod's (ix, iy): 2; the point
    task's image line, ix: 1), where an image outlier moves one point
    (:func:`partial_servo.maths.imperfect_truth.image_outlier`)."""

    name: str
    pose_size: int
    error_size: int
    noise_size: int
    subtasks: tuple
    pose_labels: tuple
    error_labels: tuple
    position_size: int
    jacobian: Callable
    float_move: Callable = None
    title: str = ""
    point_size: int = 2

    def weak_jacobian(self, theta, k):
        """(..., error_size, pose_size) weak-perspective Jacobian (paper eq. 3 or 8)."""
        return self.jacobian(theta, k)

    @property
    def rank(self):
        """Rank of one view's weak-perspective Jacobian (its rows are orthogonal)."""
        return self.error_size

    def subtask(self, name):
        for subtask in self.subtasks:
            if subtask.name == name:
                return subtask
        raise ValueError(
            f"task {self.name} has no subtask {name!r}; expected one of {', '.join(s.name for s in self.subtasks)}"
        )


POINT_2D = Task(
    name="point_2d",
    title="2-D point task",
    pose_size=2,
    error_size=1,
    noise_size=1,
    subtasks=(Subtask("endpoint", 0, (0, 1), True),),
    pose_labels=("X", "Z"),
    error_labels=("ix",),
    position_size=2,
    jacobian=weak_jacobian_2d,
    float_move=point_weak_move,
    point_size=1,
)

ROD_3D = Task(
    name="rod_3d",
    title="3-D rod task",
    pose_size=5,
    error_size=3,
    noise_size=4,
    subtasks=(Subtask("endpoint", 0, (0, 2), True), Subtask("slope", 2, (3, 4), False)),
    pose_labels=("X", "Y", "Z", "dalpha", "dbeta"),
    error_labels=("ix", "iy", "i_alpha"),
    position_size=3,
    jacobian=weak_jacobian_3d,
    float_move=rod_weak_move,
)
