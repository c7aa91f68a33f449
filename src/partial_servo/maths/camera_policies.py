"""Camera-moving policies (paper secs. 4.1.3 and 4.2.3) as pure, vectorised functions.

Every policy turns the camera by a constant step ``camera_step`` [rad] (or not at all); only the
direction is chosen:

- ``paper`` (paper sec. 4.1.3): first step ``first_direction * camera_step``; then
  ``camera_step * sign(cX_j * cZ_j)`` for the endpoint subtask, cX_j = E/k, cZ_j from two
  consecutive images (:mod:`partial_servo.maths.unobserved`).
- ``time_sharing`` (paper sec. 4.2.3): the same rule, applied to the subtask that is the current
  target; the target alternates between the endpoint subtask (its ideal angle puts the (X, Z)
  error perpendicular to the optical axis) and the slope subtask (same for the angle pair) every
  ``switch_period`` steps, starting with ``first_subtask``.
- ``fixed_rotation``: always ``first_direction * camera_step``.
- ``static``: never moves. With a rank-deficient J the loop then cannot converge (paper sec. 3).

Why sign(cX cZ) is "towards the ideal angle": turning by D changes the unobserved component to
cZ' = -sin D cX + cos D cZ, which vanishes at tan D = cZ / cX; the nearest such D has the sign of
cX cZ. This holds with theta as defined by paper eq. 11 (cX = X cos th + Z sin th). The caption of
paper Fig. 3 ("cX > 0 and cZ > 0 ... counterclockwise (Delta theta < 0)") gives the opposite sign: it
matches the rule only if theta is measured the other way round; we follow the rule and eq. 5.

When the estimate is not available (first image, the camera did not turn, an unmeasurable image)
or the sign is zero, the previous direction is kept.

A user's policy is a rule with :func:`camera_step`'s arguments and result, registered by name
(:func:`register_policy`); the ``CameraPolicy`` system and the numpy twin then run it as they
run these (on float, on AutoDiffXd, vectorised over samples: write it with numpy).
"""

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from partial_servo.maths.unobserved import estimate_unobserved

POLICIES = ("paper", "time_sharing", "fixed_rotation", "static")  # the built-in rules
_USER_RULES: dict[str, Callable] = {}  # name -> rule, registered by users (register_policy)


def register_policy(name: str, rule: Callable) -> Callable:
    """Register a camera policy ``rule`` under ``name`` (a value of ``policy.name``).

    ``rule(params, task, step_index, has_previous, previous_direction, E_prev, E_now,
    theta_prev, theta_now, move_since_prev) -> (step [rad], direction)`` takes and returns what
    :func:`camera_step` does, vectorised over leading sample dimensions (numpy; it runs on
    floats, AutoDiffXd objects and (N,) batches). ``params`` is the scenario's
    :class:`PolicyParameters` (``camera_step``, ``first_direction``, ``k``, ...)."""
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"a policy's name must be an identifier; got {name!r}")
    if name in POLICIES or name == "active":
        raise ValueError(f"policy {name!r} is built in")
    if not callable(rule):
        raise TypeError(f"policy {name!r}: the rule must be callable")
    _USER_RULES[name] = rule
    return rule


def policy_names():
    """Every name ``policy.name`` may take for a pure rule: the built-in ones, then the users'."""
    return POLICIES + tuple(_USER_RULES)


def user_rules():
    """{name: rule} of the users' registered policies."""
    return dict(_USER_RULES)


def user_rule(name):
    """The registered user's rule of ``name``, or None (a built-in one)."""
    return _USER_RULES.get(name)


def check_policy(name):
    if name not in policy_names():
        raise ValueError(f"unknown camera policy {name!r}; expected one of {', '.join(policy_names())}")


@dataclass(frozen=True)
class PolicyParameters:
    """Args:
    name: one of POLICIES.
    camera_step: constant camera step [rad], > 0.
    first_direction: +1 or -1, the direction of the first step (paper: arbitrary).
    switch_period: steps between target switches of ``time_sharing`` (paper: 10).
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
        subtask: a :class:`partial_servo.maths.tasks.Subtask`.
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
        params: :class:`PolicyParameters`; task: :class:`partial_servo.maths.tasks.Task`.
        step_index: (...) index j of the current image (0 for the first).
        has_previous: (...) bool, whether a previous valid image is stored.
        previous_direction: (...) the last direction used (+1 or -1).
        E_prev, E_now, theta_prev, theta_now, move_since_prev: see :func:`subtask_direction`.

    Returns:
        (step (...) [rad], direction (...)): the camera step and the direction to remember.
    """
    rule = _USER_RULES.get(params.name)
    if rule is not None:
        return rule(
            params,
            task,
            step_index,
            has_previous,
            previous_direction,
            E_prev,
            E_now,
            theta_prev,
            theta_now,
            move_since_prev,
        )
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


class PolicyMemory(NamedTuple):
    """What a camera policy remembers between images (leading sample dimensions (...) allowed):
    ``E_prev`` (..., m) and ``theta_prev`` (...) of the last valid image, ``move_since`` (..., p)
    the robot's total move since it, ``step_index`` (...) the index j of the next image,
    ``direction`` (...) the last direction used (+1 or -1), ``has_previous`` (...) whether a valid
    image is stored."""

    E_prev: object
    theta_prev: object
    move_since: object
    step_index: object
    direction: object
    has_previous: object


def policy_state_view(task):
    """The ``namedview`` of the ``CameraPolicy`` system's state vector: E_prev_<error label> (m),
    theta_prev, move_since_<pose label> (p), step_index, direction, has_previous."""
    from pydrake.common.containers import namedview

    fields = (
        [f"E_prev_{label}" for label in task.error_labels]
        + ["theta_prev"]
        + [f"move_since_{label}" for label in task.pose_labels]
        + ["step_index", "direction", "has_previous"]
    )
    return namedview("CameraPolicyState", fields)


def initial_memory(params, task, shape=()):
    """The memory before the first image: nothing stored, ``params.first_direction``."""
    return PolicyMemory(
        E_prev=np.zeros(shape + (task.error_size,)),
        theta_prev=np.zeros(shape),
        move_since=np.zeros(shape + (task.pose_size,)),
        step_index=np.zeros(shape, dtype=int) if shape else 0,
        direction=np.full(shape, float(params.first_direction)) if shape else float(params.first_direction),
        has_previous=np.zeros(shape, dtype=bool) if shape else False,
    )


def remember(memory, E_now, theta_now, move, valid, step):
    """The memory after image j (the one written update of every policy's memory).

    A valid image replaces the stored one (its error and angle; the move since it is this
    step's move dP_j); an invalid one keeps it and adds dP_j to the moves since. The direction
    becomes the sign of a non-zero camera step (a zero step, policy ``static``, keeps it); the
    step index advances. One sample (``valid`` a bool: the systems) or a batch ((...) arrays:
    the numpy twin); values may be AutoDiffXd.

    Args:
        memory: :class:`PolicyMemory`; E_now (..., m), theta_now (...), move (..., p): this
        step's image error, camera angle and commanded move; valid (...): whether the image was
        measurable; step (...): the camera step taken [rad].
    """
    if isinstance(valid, (bool, np.bool_)):
        if valid:
            stored = (E_now, theta_now, move, True)
        else:
            stored = (memory.E_prev, memory.theta_prev, np.add(memory.move_since, move), memory.has_previous)
        direction = (1.0 if step > 0.0 else -1.0) if step != 0.0 else memory.direction
    else:
        valid = np.asarray(valid, dtype=bool)
        stored = (
            np.where(valid[..., None], E_now, memory.E_prev),
            np.where(valid, theta_now, memory.theta_prev),
            np.where(valid[..., None], move, memory.move_since + move),
            memory.has_previous | valid,
        )
        direction = np.where(step != 0.0, np.sign(step), memory.direction)
    return PolicyMemory(stored[0], stored[1], stored[2], memory.step_index + 1, direction, stored[3])
