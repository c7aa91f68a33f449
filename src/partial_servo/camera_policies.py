"""Camera-moving policies (seed secs. 4.1.3 and 4.2.3) as pure, vectorised functions.

Every policy turns the camera by a constant step ``camera_step`` [rad] (or not at all); only the
direction is chosen:

- ``paper`` (seed sec. 4.1.3): first step ``first_direction * camera_step``; then
  ``camera_step * sign(cX_j * cZ_j)`` for the endpoint subtask, cX_j = E/k, cZ_j from two
  consecutive images (:mod:`partial_servo.estimation`).
- ``time_sharing`` (seed sec. 4.2.3): the same rule, applied to the subtask that is the current
  target; the target alternates between the endpoint subtask (its ideal angle puts the (X, Z)
  error perpendicular to the optical axis) and the slope subtask (same for the angle pair) every
  ``switch_period`` steps, starting with ``first_subtask``.
- ``fixed_rotation``: always ``first_direction * camera_step``.
- ``static``: never moves. With a rank-deficient J the loop then cannot converge (seed sec. 3).

Why sign(cX cZ) is "towards the ideal angle": turning by D changes the unobserved component to
cZ' = -sin D cX + cos D cZ, which vanishes at tan D = cZ / cX; the nearest such D has the sign of
cX cZ. This holds with theta as defined by seed eq. 11 (cX = X cos th + Z sin th). The caption of
seed Fig. 3 ("cX > 0 and cZ > 0 ... counterclockwise (Delta theta < 0)") gives the opposite sign: it
matches the rule only if theta is measured the other way round; we follow the rule and eq. 5.

When the estimate is not available (first image, the camera did not turn, an unmeasurable image)
or the sign is zero, the previous direction is kept.
"""

from dataclasses import dataclass

import numpy as np

from partial_servo.estimation import estimate_unobserved

POLICIES = ("paper", "time_sharing", "fixed_rotation", "static")


def check_policy(name):
    if name not in POLICIES:
        raise ValueError(f"unknown camera policy {name!r}; expected one of {', '.join(POLICIES)}")


@dataclass(frozen=True)
class PolicyParameters:
    """Args:
    name: one of POLICIES.
    camera_step: constant camera step [rad], > 0.
    first_direction: +1 or -1, the direction of the first step (seed: arbitrary).
    switch_period: steps between target switches of ``time_sharing`` (seed: 10).
    first_subtask: index of the first target subtask of ``time_sharing``.
    k: the controller's belief of f / r [px/m], converts ix to cX.
    """

    name: str
    camera_step: float
    first_direction: float = 1.0
    switch_period: int = 10
    first_subtask: int = 0
    k: float = 1.0


def subtask_direction(subtask, k, E_prev, E_now, theta_prev, theta_now, move_since_prev):
    """Preferred camera direction sign(cX cZ) for one subtask, and whether it is defined.

    Args:
        subtask: a :class:`partial_servo.tasks.Subtask`.
        k: belief of f / r [px/m].
        E_prev, E_now: (..., m) the two images' errors.
        theta_prev, theta_now: (...) the two camera angles.
        move_since_prev: (..., p) the robot's total move between the two images.

    Returns:
        (direction (...) in {-1, 0, 1}, defined (...) bool).
    """
    scale = 1.0 / k if subtask.divide_by_k else 1.0
    observed_prev = scale * np.asarray(E_prev)[..., subtask.error_row]
    observed_now = scale * np.asarray(E_now)[..., subtask.error_row]
    move = np.asarray(move_since_prev)[..., list(subtask.pose_indices)]
    unobserved_now, valid = estimate_unobserved(observed_prev, observed_now, theta_prev, theta_now, move)
    direction = np.sign(observed_now * unobserved_now)
    return direction, valid & (direction != 0)


def active_subtask(params, step_index, subtask_count):
    """Index of the subtask whose ideal angle is the current target (vectorised in step_index)."""
    if params.name == "time_sharing":
        return (params.first_subtask + np.asarray(step_index) // params.switch_period) % subtask_count
    return np.zeros_like(np.asarray(step_index)) + params.first_subtask % subtask_count


def camera_step(
    params, task, step_index, has_previous, previous_direction, E_prev, E_now, theta_prev, theta_now, move_since_prev
):
    """The camera step of one look-and-move step.

    Args:
        params: :class:`PolicyParameters`; task: :class:`partial_servo.tasks.Task`.
        step_index: (...) index j of the current image (0 for the first).
        has_previous: (...) bool, whether a previous valid image is stored.
        previous_direction: (...) the last direction used (+1 or -1).
        E_prev, E_now, theta_prev, theta_now, move_since_prev: see :func:`subtask_direction`.

    Returns:
        (step (...) [rad], direction (...)): the camera step and the direction to remember.
    """
    previous_direction = np.asarray(previous_direction, dtype=float)
    if params.name == "static":
        return 0.0 * previous_direction, previous_direction
    if params.name == "fixed_rotation":
        direction = 0.0 * previous_direction + params.first_direction
        return params.camera_step * direction, direction
    active = active_subtask(params, step_index, len(task.subtasks))
    direction = previous_direction
    for index, subtask in enumerate(task.subtasks):
        candidate, defined = subtask_direction(subtask, params.k, E_prev, E_now, theta_prev, theta_now, move_since_prev)
        use = (active == index) & defined & np.asarray(has_previous, dtype=bool)
        direction = np.where(use, candidate, direction)
    return params.camera_step * direction, direction
