"""One look-and-move sample in plain Python floats: the float path of the Drake systems.

The systems of the kinematic diagrams (:mod:`partial_servo.systems`) are templated on the
scalar type. On AutoDiffXd (linearisation, the estimator's Jacobians) they call the general,
vectorised functions of :mod:`partial_servo.maths.frames`, :mod:`partial_servo.maths.projection`,
:mod:`partial_servo.maths.jacobians` and :mod:`partial_servo.maths.camera_policies`. On a single
sample their cost is numpy's per-call overhead (``np.stack``, ``np.where``, an SVD of a 3 x 5
matrix), most of a step's time (docs/PERFORMANCE.md). On float the systems call the kernels below instead: the same
equations, written out for one sample with the ``math`` module, each a few microseconds.
``tests/test_float_kernels.py`` checks every kernel against its general twin to round-off, on
random inputs including the invalid ones (a point behind the camera, an undefined slope).

What is specialised, and why it is exact:

- the weak-perspective controller (paper eqs. 2, 3, 8): the rows of J are mutually orthogonal
  (2-D: one row k (c, s); rod: rows k (c, 0, s, 0, 0), k (0, 1, 0, 0, 0), (0, 0, 0, c, s)), so
  pinv(J) = J^T diag(1 / |J_i|^2) and

      dP = -lam sum_i J_i^T E_i / |J_i|^2
         = -lam (c E_1 / k, E_2 / k, s E_1 / k, c E_3, s E_3)      (rod)
         = -lam (c E_1 / k, s E_1 / k)                             (point)

  The singular values of J are the row norms |J_i| = (|k|, |k|, 1); a row whose norm is not
  above ``rank_tolerance * max |J_i|`` is dropped, exactly as the SVD pseudo-inverse of
  :func:`partial_servo.maths.jacobians.pinv` drops its singular value. Stacked views (the stereo pair)
  and a Jacobian fed from outside (IBVS) have no orthogonal rows: they keep the SVD path.
- the projections (paper eqs. 3, 7, 8, 11; Appendix A) and the camera policies (paper secs. 4.1.3,
  4.2.3; eq. 5): the same arithmetic in the same order of operations where it matters for the
  validity tests, so the valid / invalid decision is the general path's.

Shapes are the general functions' for one sample: q (p,), X_WC a 12-sequence (row-major
``[R_WC | p_WC]``), E (m,). Inputs may be any float sequences (numpy arrays included); outputs
are tuples of floats (the systems copy them into their ports).
"""

import math

import numpy as np

from partial_servo.maths.camera_policies import camera_step as general_camera_step
from partial_servo.maths.camera_policies import user_rule
from partial_servo.maths.projection import MIN_DEPTH, MIN_SLOPE_DENOMINATOR
from partial_servo.maths.unobserved import MIN_SIN_CAMERA_TURN


def sign(x):
    """np.sign of a float: -1.0, 0.0, 1.0, or NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x * 0.0 if x != x else 0.0


def cross(a, b):
    """a x b (3,) of two 3-vectors (any float sequences): np.cross without its axis handling,
    which costs some thirty times as much a call (the robot cell's wrist sensor and force-guided
    insertion call it at every plant step; docs/PERFORMANCE.md)."""
    a0, a1, a2 = np.asarray(a, dtype=float).tolist()
    b0, b1, b2 = np.asarray(b, dtype=float).tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def camera_pose_vector(theta, r, axis_offset=(0.0, 0.0), p_WT=(0.0, 0.0, 0.0)):
    """:func:`partial_servo.maths.frames.camera_pose_in_world` of one angle: the 12-tuple X_WC.

    With c = cos theta, s = sin theta: R_WC has rows (-c, 0, -s), (s, 0, -c), (0, -1, 0)
    (Drake's camera axes x_C = -cx, y_C = -cy, z_C = cz of paper eq. 11, mapped by R_WT), and
    p_WC = (ox + r s, -(oz - r c), 0) + p_WT.
    """
    c, s = math.cos(theta), math.sin(theta)
    ox, oz = axis_offset
    return (-c, 0.0, -s, ox + r * s + p_WT[0], s, 0.0, -c, -(oz - r * c) + p_WT[1], 0.0, -1.0, 0.0, p_WT[2])


def _paper_point(x, y, z, X_WC, p_WT):
    """Paper camera coordinates (cX, cY, cZ) of the point (x, y, z) of T (frames.paper_coordinates)."""
    # T -> W: (x, -z, y) + p_WT; then p_C = R_WC^T (p_W - p_WC); paper = (-x_C, -y_C, z_C).
    dx = x + p_WT[0] - X_WC[3]
    dy = -z + p_WT[1] - X_WC[7]
    dz = y + p_WT[2] - X_WC[11]
    return (
        -(dx * X_WC[0] + dy * X_WC[4] + dz * X_WC[8]),
        -(dx * X_WC[1] + dy * X_WC[5] + dz * X_WC[9]),
        dx * X_WC[2] + dy * X_WC[6] + dz * X_WC[10],
    )


def _unit_direction(alpha, beta):
    """:func:`partial_servo.maths.projection.rod_direction`: (alpha, 1, beta) / |(alpha, 1, beta)|."""
    norm = math.sqrt(alpha * alpha + 1.0 + beta * beta)
    return alpha / norm, 1.0 / norm, beta / norm


def point_image_error(q, X_WC, f, model, p_WT=(0.0, 0.0, 0.0), noise=None):
    """:func:`partial_servo.maths.projection.point_image_error` of one sample: ((E,), valid).

    E = ix(P) - ix(P_d) (+ noise), P = (X, 0, Z); weak perspective divides both by cZ(P_d).
    Not valid (E = 0) when a point is not in front of the camera (cZ <= MIN_DEPTH).
    """
    goal = _paper_point(0.0, 0.0, 0.0, X_WC, p_WT)
    point = _paper_point(q[0], 0.0, q[1], X_WC, p_WT)
    if not (goal[2] > MIN_DEPTH and point[2] > MIN_DEPTH):
        return (0.0,), False
    depth = point[2] if model == "perspective" else goal[2]
    E = f * point[0] / depth - f * goal[0] / goal[2]
    if noise is not None:
        E = E + noise[0]
    return (E,), True


def rod_image_error(
    q, X_WC, f, model, alpha_d, beta_d, rod_length, pipe_length, p_WT=(0.0, 0.0, 0.0), noise=None, goal_offset=0.0
):
    """:func:`partial_servo.maths.projection.rod_image_error` of one sample: ((ix, iy, di_alpha), valid).

    The four points (pipe top = goal, pipe bottom, rod lower P, rod upper P_0) projected with
    cZ of the goal (weak) or their own cZ (perspective); ``noise`` (4,) [px] on the rod's two
    image points; slopes by paper eq. 7; E = (ix_P - ix_goal - g s_pipe, iy_P - iy_goal - g,
    s_rod - s_pipe). Not valid (E = 0) when a point is not in front of the camera or a slope's
    denominator |iy - iy0| is not above MIN_SLOPE_DENOMINATOR.
    """
    ua, ub, uc = _unit_direction(alpha_d, beta_d)
    da, db, dc = _unit_direction(q[3], q[4])
    x, y, z = q[0], q[1], q[2]
    points = (
        _paper_point(0.0, 0.0, 0.0, X_WC, p_WT),
        _paper_point(-pipe_length * ua, -pipe_length * ub, -pipe_length * uc, X_WC, p_WT),
        _paper_point(x, y, z, X_WC, p_WT),
        _paper_point(x + rod_length * da, y + rod_length * db, z + rod_length * dc, X_WC, p_WT),
    )
    if not all(point[2] > MIN_DEPTH for point in points):
        return (0.0, 0.0, 0.0), False
    reference = points[0][2]
    image = []
    for point in points:
        depth = point[2] if model == "perspective" else reference
        image.append([f * point[0] / depth, f * point[1] / depth])
    if noise is not None:
        image[2][0] += noise[0]
        image[2][1] += noise[1]
        image[3][0] += noise[2]
        image[3][1] += noise[3]
    pipe_denominator = image[0][1] - image[1][1]
    rod_denominator = image[2][1] - image[3][1]
    if not (abs(pipe_denominator) > MIN_SLOPE_DENOMINATOR and abs(rod_denominator) > MIN_SLOPE_DENOMINATOR):
        return (0.0, 0.0, 0.0), False
    slope_pipe = (image[0][0] - image[1][0]) / pipe_denominator
    slope_rod = (image[2][0] - image[3][0]) / rod_denominator
    return (
        (
            image[2][0] - image[0][0] - goal_offset * slope_pipe,
            image[2][1] - image[0][1] - goal_offset,
            slope_rod - slope_pipe,
        ),
        True,
    )


def weak_move(task, E, theta, k, lam, rank_tolerance):
    """dP = -lam pinv(J_weak(theta; k)) E in closed form (see the module docstring), a tuple:
    the task's own ``float_move`` (:func:`point_weak_move`, :func:`rod_weak_move`).

    Args:
        task: a :class:`partial_servo.maths.tasks.Task` with a ``float_move``.
        E: the image error; theta: camera angle [rad]; k: the controller's f / r [px/m];
        lam: gain; rank_tolerance: relative cut-off of J's singular values |J_i|.
    """
    if task.float_move is None:
        raise ValueError(f"no closed-form controller for task {task.name!r}")
    return task.float_move(E, theta, k, lam, rank_tolerance)


def point_weak_move(E, theta, k, lam, rank_tolerance):
    """:func:`weak_move` of the point task: E (1,), dP (2,) = (X, Z)."""
    c, s = math.cos(theta), math.sin(theta)
    # A row is kept when its singular value |J_i| is above the cut-off (jacobians._svd_pinv).
    position = -lam * E[0] / k if abs(k) > rank_tolerance * abs(k) else 0.0
    return (position * c, position * s)


def rod_weak_move(E, theta, k, lam, rank_tolerance):
    """:func:`weak_move` of the rod task: E (3,), dP (5,) = (X, Y, Z, alpha, beta)."""
    c, s = math.cos(theta), math.sin(theta)
    norm = abs(k)
    largest = max(norm, 1.0)
    position = -lam * E[0] / k if norm > rank_tolerance * largest else 0.0
    height = -lam * E[1] / k if norm > rank_tolerance * largest else 0.0
    slope = -lam * E[2] if 1.0 > rank_tolerance * largest else 0.0
    return (position * c, height, position * s, slope * c, slope * s)


def estimate_unobserved(observed_prev, observed_now, theta_prev, theta_now, move_x, move_z):
    """:func:`partial_servo.maths.unobserved.estimate_unobserved` of one sample: (cz_now, valid)."""
    turn = theta_now - theta_prev
    sin_turn, cos_turn = math.sin(turn), math.cos(turn)
    if not abs(sin_turn) > MIN_SIN_CAMERA_TURN:
        return 0.0, False
    c_now, s_now = math.cos(theta_now), math.sin(theta_now)
    u_move = c_now * move_x + s_now * move_z
    n_move = -s_now * move_x + c_now * move_z
    cz_prev = (observed_now - u_move - cos_turn * observed_prev) / sin_turn
    return -sin_turn * observed_prev + cos_turn * cz_prev + n_move, True


def camera_step(
    params, task, step_index, has_previous, previous_direction, E_prev, E_now, theta_prev, theta_now, move_since_prev
):
    """:func:`partial_servo.maths.camera_policies.camera_step` of one sample: (step [rad], direction).

    Only the active subtask's estimate is formed (the general function forms every subtask's
    and selects the active one's). A user's rule (:func:`partial_servo.maths.camera_policies.register_policy`)
    runs as it is, on floats.
    """
    if user_rule(params.name) is not None:
        step, direction = general_camera_step(
            params,
            task,
            step_index,
            has_previous,
            previous_direction,
            np.asarray(E_prev, dtype=float),
            np.asarray(E_now, dtype=float),
            theta_prev,
            theta_now,
            np.asarray(move_since_prev, dtype=float),
        )
        return float(step), float(direction)
    if params.name == "static":
        return 0.0 * previous_direction, previous_direction
    if params.name == "fixed_rotation":
        return params.camera_step * params.first_direction, params.first_direction
    count = len(task.subtasks)
    if params.name == "time_sharing":
        active = (params.first_subtask + step_index // params.switch_period) % count
    else:
        active = params.first_subtask % count
    direction = previous_direction
    if has_previous:
        subtask = task.subtasks[active]
        scale = 1.0 / params.k if subtask.divide_by_k else 1.0
        observed_now = scale * E_now[subtask.error_row]
        unobserved, defined = estimate_unobserved(
            scale * E_prev[subtask.error_row],
            observed_now,
            theta_prev,
            theta_now,
            move_since_prev[subtask.pose_indices[0]],
            move_since_prev[subtask.pose_indices[1]],
        )
        candidate = sign(observed_now * unobserved)
        if defined and candidate != 0.0:
            direction = candidate
    return params.camera_step * direction, direction
