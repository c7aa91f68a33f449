"""The paper's look-and-move step in closed form on per-sample columns: the formulas of the
batch twin's fast path (:mod:`partial_servo.analysis.batch_kernels` runs them chunk by chunk).

Frame letters: T the task frame (origin at the goal, +y up the turntable's axis), the paper's
camera axes at angle theta (c = cos th, s = sin th; :mod:`partial_servo.maths.frames`):

    cx = (c, 0, s),  cy = (0, 1, 0),  cz = (-s, 0, c),  camera centre p_TC = (ox + r s, 0, oz - r c)

so a point p_T = (x, y, z) has the paper's camera coordinates (paper eq. 11 with the axis offset
(ox, oz)):

    cX = c (x - ox) + s (z - oz),   cY = y,   cZ = c (z - oz) - s (x - ox) + r.

Image points (:mod:`partial_servo.maths.projection`): ix = f cX / D, iy = f cY / D, with D = cZ
(perspective) or D = cZ of the goal (weak perspective; the constant r for the paper's axis
offset 0). Rod task: points 0, 1 the pipe's upper (the goal, T's
origin) and lower ends, points 2, 3 the rod's lower end (X, Y, Z) and upper end
(X, Y, Z) + L (alpha, 1, beta) / |(alpha, 1, beta)|; pixel noise (n0, n1, n2, n3) is added to
(ix2, iy2, ix3, iy3); then (paper eqs. 7-8)

    E = (ix2 - ix0,  iy2 - iy0,  (ix2 - ix3) / (iy2 - iy3) - (ix0 - ix1) / (iy0 - iy1)),

zero (and the image not valid) where a depth is at most ``MIN_DEPTH`` or a slope's denominator
at most ``MIN_SLOPE_DENOMINATOR``. Point task: point 0 the goal, point 1 (X, 0, Z);
E = ix1 - ix0 + n0.

Controller (paper eq. 2 with the weak-perspective Jacobian of eq. 3 or 8 at the believed scale
k = f_hat / r_hat). The rows J_i of J are mutually orthogonal, so pinv(J) = J^T diag(1/|J_i|^2)
and

    dP = -lam pinv(J) E = sum_i (-lam E_i / |J_i|^2) J_i^T:
    rod:   dP = (g0 E0 c, g1 E1, g0 E0 s, g2 E2 c, g2 E2 s),  g0 = g1 = -lam / k, g2 = -lam;
    point: dP = (g0 E0 c, g0 E0 s),                           g0 = -lam / k.

A row that the general pseudo-inverse drops under its rank tolerance has g_i = 0: the rank is
decided once, by :func:`partial_servo.maths.jacobians.pinv` itself (:func:`row_gains`), because the
row norms |J_i| (k, k, 1 or k) do not depend on theta.

Camera policy (:func:`partial_servo.maths.camera_policies.camera_step`): only the subtask that is the
target at step j is evaluated (the target is the same for every sample at a given step), with
the estimate of paper eq. 5 (:func:`partial_servo.maths.unobserved.estimate_unobserved`) written out
on the columns; the turn D = theta - theta_prev since the last valid image enters through
sin D = s c' - c s', cos D = c c' + s s' (c', s' of theta_prev, kept from that image), which
saves two of the four sines and cosines per sample and step.

Convergence: |(X, Y, Z)| < eps and the rod-pipe angle below the tolerance, tested as
cos(angle) > cos(tolerance) (the same set: arccos is decreasing on [-1, 1], and the tolerance
lies in (0, 180) degrees); the point: |(X, Z)| < eps.

Equal results: every formula above is the general path's to round-off, a few ulps per step
(theta, its sine and cosine, and the policy's arithmetic but sin D and cos D are even the same
operations in the same order). The validity flags and the camera directions sign(cX cZ) are
the same except where what they read is itself round-off: once a noise-free error that a
policy reads has decayed to about 1e-15 of its start, both paths choose the camera direction
from round-off and their camera paths part (tests/test_batch_twin.py). Pixel noise is drawn
exactly as the general path draws it, ``pixel_noise * rng.standard_normal((N, noise_size))`` at
every step for the whole batch, so the numbers do not depend on the chunks.
"""

from types import SimpleNamespace

import numpy as np

from partial_servo.maths.camera_policies import active_subtask
from partial_servo.maths.projection import MIN_DEPTH, MIN_SLOPE_DENOMINATOR
from partial_servo.maths.unobserved import MIN_SIN_CAMERA_TURN

# The scratch columns of one chunk's step (Workspace): floats, then booleans.
FLOAT_BUFFERS = (
    "c",
    "s",
    "root",
    "dx",
    "dy",
    "dz",
    "a",
    "b",
    "x",
    "z",
    "cX0",
    "cZ0",
    "cX1",
    "cZ1",
    "cX2",
    "cZ2",
    "cX3",
    "cZ3",
    "upper_x",
    "upper_y",
    "upper_z",
    "iy1",
    "pipe_denominator",
    "rod_denominator",
    "E0",
    "E1",
    "E2",
    "move0",
    "move1",
    "move2",
    "move3",
    "move4",
    "observed_prev",
    "observed_now",
    "sin_turn",
    "cos_turn",
    "u_move",
    "n_move",
    "cz",
    "candidate",
    "step",
)
BOOL_BUFFERS = ("valid", "flag", "flag2", "use")
# Padding of each scratch row [elements], so that the rows do not all start at the same offset
# within a 4 KiB page (loads and stores 4 KiB apart look dependent to the CPU: 4K aliasing).
_ROW_PADDING = 8


class Workspace:
    """Preallocated scratch columns of the kernels, so that the loop allocates no array: fresh
    temporaries of a few tens of kB each make glibc's malloc give pages back to the system and
    fault them in again, which can cost as much as the arithmetic.

    Args:
        size: the most samples of a chunk.
    """

    def __init__(self, size):
        stride = size + _ROW_PADDING
        self._floats = np.empty((len(FLOAT_BUFFERS), stride))
        self._bools = np.empty((len(BOOL_BUFFERS), stride), dtype=bool)
        self._views = {}

    def columns(self, n):
        """A namespace of (n,) views, one per name of FLOAT_BUFFERS and BOOL_BUFFERS."""
        if n not in self._views:
            views = {name: self._floats[i, :n] for i, name in enumerate(FLOAT_BUFFERS)}
            views.update({name: self._bools[i, :n] for i, name in enumerate(BOOL_BUFFERS)})
            self._views[n] = SimpleNamespace(**views)
        return self._views[n]


def _scratch(n, work):
    return Workspace(n).columns(n) if work is None else work


def _has_axis_offset(constants):
    return constants.axis_offset[0] != 0.0 or constants.axis_offset[1] != 0.0


def _camera_coordinates(c, s, x, z, constants, cX, cZ, w):
    """cX = c (x - ox) + s (z - oz) and cZ = c (z - oz) - s (x - ox) + r (module docstring)
    into the (n,) buffers cX, cZ, for x, z columns or scalars; w: the scratch namespace."""
    if _has_axis_offset(constants):
        ox, oz = constants.axis_offset
        x = x - ox if np.isscalar(x) else np.subtract(x, ox, out=w.x)
        z = z - oz if np.isscalar(z) else np.subtract(z, oz, out=w.z)
    np.multiply(c, x, out=cX)
    cX += np.multiply(s, z, out=w.a)
    np.multiply(c, z, out=cZ)
    cZ -= np.multiply(s, x, out=w.a)
    cZ += constants.r
    return cX, cZ


def _goal_camera_coordinates(c, s, constants, w):
    """(cX0, cZ0) of the goal (T's origin): the scalars (0, r) for a zero axis offset, else
    the columns w.cX0, w.cZ0."""
    if not _has_axis_offset(constants):
        return 0.0, constants.r
    return _camera_coordinates(c, s, 0.0, 0.0, constants, w.cX0, w.cZ0, w)


def rod_direction_columns(q, work=None):
    """(dx, dy, dz): the rod's unit direction (alpha, 1, beta) / |(alpha, 1, beta)|
    (:func:`partial_servo.maths.projection.rod_direction`) from the pose columns q, in scratch."""
    w = _scratch(len(q[3]), work)
    alpha, beta = q[3], q[4]
    root = np.multiply(alpha, alpha, out=w.root)
    root += 1.0
    root += np.multiply(beta, beta, out=w.a)
    np.sqrt(root, out=root)
    return np.divide(alpha, root, out=w.dx), np.divide(1.0, root, out=w.dy), np.divide(beta, root, out=w.dz)


def _rod_converged(q, direction, constants, w):
    """|(X, Y, Z)| < eps and cos(rod-pipe angle) > cos(tolerance), into w.flag."""
    X, Y, Z = q[0], q[1], q[2]
    squares = np.multiply(X, X, out=w.a)
    squares += np.multiply(Y, Y, out=w.b)
    squares += np.multiply(Z, Z, out=w.b)
    converged = np.less(np.sqrt(squares, out=squares), constants.eps, out=w.flag)
    (gx, gy, gz), (dx, dy, dz) = constants.goal_direction, direction
    cosine = np.multiply(dx, gx, out=w.a)
    cosine += np.multiply(dy, gy, out=w.b)
    cosine += np.multiply(dz, gz, out=w.b)
    converged &= np.greater(cosine, constants.cos_angle_tolerance, out=w.flag2)
    return converged


def _point_converged(q, constants, w):
    """|(X, Z)| < eps, into w.flag."""
    X, Z = q
    squares = np.multiply(X, X, out=w.a)
    squares += np.multiply(Z, Z, out=w.b)
    return np.less(np.sqrt(squares, out=squares), constants.eps, out=w.flag)


def _zero_where_not_valid(columns, valid, w):
    if not valid.all():
        invalid = np.logical_not(valid, out=w.flag)
        for column in columns:
            np.copyto(column, 0.0, where=invalid)


def rod_image_error_columns(c, s, q, direction, constants, noise=None, work=None):
    """The paper's eq. 8's E of the rod task on columns (module docstring).

    Args:
        c, s: (n,) cos and sin of the camera angle.
        q: five (n,) columns of the absolute pose (X, Y, Z, alpha, beta).
        direction: (dx, dy, dz) (n,) columns of the rod's unit direction.
        constants: :class:`LoopConstants`.
        noise: None or (n, 4) pixel noise on (ix, iy) of the rod's lower and upper ends.
        work: the scratch namespace (:meth:`Workspace.columns`); a new one when None.

    Returns:
        (E0, E1, E2, valid): three (n,) columns (0 where not valid) and (n,) bool, all views of
        the scratch (the next step overwrites them).
    """
    w = _scratch(len(c), work)
    f, L = constants.f, constants.rod_length
    X, Y, Z = q[0], q[1], q[2]
    dx, dy, dz = direction
    (bx, by, bz) = constants.pipe[1]
    cX0, cZ0 = _goal_camera_coordinates(c, s, constants, w)
    cX1, cZ1 = _camera_coordinates(c, s, bx, bz, constants, w.cX1, w.cZ1, w)
    cX2, cZ2 = _camera_coordinates(c, s, X, Z, constants, w.cX2, w.cZ2, w)
    upper_x = np.multiply(dx, L, out=w.upper_x)
    upper_x += X
    upper_y = np.multiply(dy, L, out=w.upper_y)
    upper_y += Y
    upper_z = np.multiply(dz, L, out=w.upper_z)
    upper_z += Z
    cX3, cZ3 = _camera_coordinates(c, s, upper_x, upper_z, constants, w.cX3, w.cZ3, w)
    # The depths' test comes first: below, the depths become the image scales f / D in place.
    valid = np.greater(cZ1, MIN_DEPTH, out=w.valid)
    for depth in (cZ2, cZ3) + ((cZ0,) if np.ndim(cZ0) else ()):
        valid &= np.greater(depth, MIN_DEPTH, out=w.flag)
    if np.ndim(cZ0) == 0 and not cZ0 > MIN_DEPTH:
        valid[...] = False
    g0 = f / cZ0 if np.ndim(cZ0) == 0 else np.divide(f, cZ0, out=cZ0)
    if constants.measurement == "perspective":
        g1, g2, g3 = (np.divide(f, depth, out=depth) for depth in (cZ1, cZ2, cZ3))
    else:
        g1 = g2 = g3 = g0
    ix0 = g0 * cX0 if np.ndim(cX0) == 0 else np.multiply(cX0, g0, out=cX0)
    ix1 = np.multiply(cX1, g1, out=cX1)
    iy1 = g1 * by if np.ndim(g1) == 0 else np.multiply(g1, by, out=w.iy1)
    ix2 = np.multiply(cX2, g2, out=cX2)
    iy2 = np.multiply(Y, g2, out=w.E1)
    ix3 = np.multiply(cX3, g3, out=cX3)
    iy3 = np.multiply(upper_y, g3, out=upper_y)
    if noise is not None:
        ix2 += noise[:, 0]
        iy2 += noise[:, 1]
        ix3 += noise[:, 2]
        iy3 += noise[:, 3]
    # The pipe's upper end is T's origin: cY0 = 0, so iy0 = 0 and E1 = iy2.
    pipe_denominator = -iy1 if np.ndim(iy1) == 0 else np.negative(iy1, out=w.pipe_denominator)
    rod_denominator = np.subtract(iy2, iy3, out=w.rod_denominator)
    if np.ndim(pipe_denominator) == 0:
        if not abs(pipe_denominator) > MIN_SLOPE_DENOMINATOR:
            valid[...] = False
    else:
        valid &= np.greater(np.abs(pipe_denominator, out=w.a), MIN_SLOPE_DENOMINATOR, out=w.flag)
    valid &= np.greater(np.abs(rod_denominator, out=w.a), MIN_SLOPE_DENOMINATOR, out=w.flag)
    E0 = np.subtract(ix2, ix0, out=w.E0)
    slope_rod = np.subtract(ix2, ix3, out=ix3)
    slope_rod /= rod_denominator
    slope_pipe = np.subtract(ix0, ix1, out=ix1)
    slope_pipe /= pipe_denominator
    E2 = np.subtract(slope_rod, slope_pipe, out=w.E2)
    _zero_where_not_valid((E0, iy2, E2), valid, w)
    return E0, iy2, E2, valid


def point_image_error_columns(c, s, q, constants, noise=None, work=None):
    """The paper's eq. 3's E = ix(P) - ix(P_d) (+ noise) of the point task on columns.

    Args:
        c, s: (n,) cos and sin of the camera angle; q: the two (n,) columns (X, Z).
        constants: :class:`LoopConstants`; noise: None or (n, 1) pixel noise on E.
        work: the scratch namespace (:meth:`Workspace.columns`); a new one when None.

    Returns:
        (E0 (n,), valid (n,) bool), E0 = 0 where not valid (a point behind the camera); views
        of the scratch.
    """
    w = _scratch(len(c), work)
    f = constants.f
    cX0, cZ0 = _goal_camera_coordinates(c, s, constants, w)
    cX1, cZ1 = _camera_coordinates(c, s, q[0], q[1], constants, w.cX1, w.cZ1, w)
    valid = np.greater(cZ1, MIN_DEPTH, out=w.valid)
    if np.ndim(cZ0):
        valid &= np.greater(cZ0, MIN_DEPTH, out=w.flag)
    elif not cZ0 > MIN_DEPTH:
        valid[...] = False
    g0 = f / cZ0 if np.ndim(cZ0) == 0 else np.divide(f, cZ0, out=cZ0)
    g1 = np.divide(f, cZ1, out=cZ1) if constants.measurement == "perspective" else g0
    E0 = np.multiply(g1, cX1, out=w.E0)
    E0 -= g0 * cX0 if np.ndim(cX0) == 0 else np.multiply(g0, cX0, out=cX0)
    if noise is not None:
        E0 += noise[:, 0]
    _zero_where_not_valid((E0,), valid, w)
    return E0, valid


def controller_move_columns(gains, E, c, s, work=None):
    """The paper's eq. 2, dP = -lam pinv(J_weak(theta; k)) E, in closed form (module docstring).

    Args:
        gains: :func:`row_gains`; E: the error_size (n,) columns; c, s: (n,) cos, sin of theta.
        work: the scratch namespace (:meth:`Workspace.columns`); a new one when None.

    Returns:
        the pose_size (n,) columns of dP: (dX, dZ) for the point task, (dX, dY, dZ, dalpha,
        dbeta) for the rod; views of the scratch.
    """
    w = _scratch(len(c), work)
    if len(gains) == 1:
        t0 = np.multiply(E[0], gains[0], out=w.a)
        return np.multiply(t0, c, out=w.move0), np.multiply(t0, s, out=w.move1)
    g0, g1, g2 = gains
    t0 = np.multiply(E[0], g0, out=w.a)
    t2 = np.multiply(E[2], g2, out=w.b)
    return (
        np.multiply(t0, c, out=w.move0),
        np.multiply(E[1], g1, out=w.move1),
        np.multiply(t0, s, out=w.move2),
        np.multiply(t2, c, out=w.move3),
        np.multiply(t2, s, out=w.move4),
    )


def camera_step_columns(constants, j, view, E, valid, c, s, work=None):
    """The policy's camera step (:func:`partial_servo.maths.camera_policies.camera_step`) on columns;
    updates ``view.direction`` in place.

    Args:
        constants: :class:`LoopConstants`; j: the step index; view: :class:`ChunkState`.
        E: the (n,) error columns of this image; valid: (n,) bool; c, s: (n,) cos, sin of theta.
        work: the scratch namespace (:meth:`Workspace.columns`); a new one when None.

    Returns:
        the camera step [rad]: an (n,) column (a view of the scratch), or a float when it is
        the same for every sample.
    """
    policy = constants.policy
    if policy.name == "static":
        return 0.0
    if policy.name == "fixed_rotation":
        view.direction[...] = policy.first_direction
        return policy.camera_step * float(policy.first_direction)
    w = _scratch(len(c), work)
    subtasks = constants.task.subtasks
    subtask = subtasks[int(active_subtask(policy, j, len(subtasks)))]
    scale = 1.0 / policy.k if subtask.divide_by_k else 1.0
    observed_prev = np.multiply(view.E_prev[subtask.error_row], scale, out=w.observed_prev)
    observed_now = np.multiply(E[subtask.error_row], scale, out=w.observed_now)
    first, second = subtask.pose_indices
    move_first, move_second = view.move_since[first], view.move_since[second]
    # The paper's eq. 5 (estimation.estimate_unobserved): cZ at this image from the last valid one. The
    # turn D = theta - theta_prev enters by sin D = s c' - c s' and cos D = c c' + s s' (c', s' of
    # theta_prev): a few ulps from sin and cos of the rounded difference, and half the cost.
    sin_turn = np.multiply(s, view.cos_prev, out=w.sin_turn)
    sin_turn -= np.multiply(c, view.sin_prev, out=w.a)
    cos_turn = np.multiply(c, view.cos_prev, out=w.cos_turn)
    cos_turn += np.multiply(s, view.sin_prev, out=w.a)
    use = np.greater(np.abs(sin_turn, out=w.a), MIN_SIN_CAMERA_TURN, out=w.use)  # the camera turned
    u_move = np.multiply(c, move_first, out=w.u_move)
    u_move += np.multiply(s, move_second, out=w.a)
    # c m2 - s m1 is -s m1 + c m2 to the last bit (negation and addition commute exactly).
    n_move = np.multiply(c, move_second, out=w.n_move)
    n_move -= np.multiply(s, move_first, out=w.a)
    # cz_prev = (cX_now - u.move - cos D cX_prev) / sin D; where the camera did not turn the
    # quotient is inf or NaN, and ``use`` leaves it out.
    cz = np.subtract(observed_now, u_move, out=w.cz)
    cz -= np.multiply(cos_turn, observed_prev, out=w.a)
    cz /= sin_turn
    # cz_now = -sin D cX_prev + cos D cz_prev + n.move; the direction is sign(cX_now cz_now).
    np.multiply(cos_turn, cz, out=cz)
    cz -= np.multiply(sin_turn, observed_prev, out=w.a)
    cz += n_move
    cz *= observed_now
    candidate = np.sign(cz, out=w.candidate)
    use &= np.not_equal(candidate, 0.0, out=w.flag)
    use &= view.has_previous
    use &= valid
    if use.all():
        view.direction[...] = candidate
    else:
        np.copyto(view.direction, candidate, where=use)
    return np.multiply(view.direction, policy.camera_step, out=w.step)
