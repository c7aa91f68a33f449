"""The multi-view estimator's measurement and its derivatives in closed form, on floats.

The estimator (:mod:`partial_servo.maths.estimating`) linearises its measurement h(x; theta) of
the state x = (P (p), rho, phi), with r = r_hat exp(rho) and f = f_hat exp(phi), at every
Gauss-Newton iterate. The general route is automatic differentiation (AutoDiffXd) of the
projection code of :mod:`partial_servo.maths.projection`; on floats the functions below give the
same h, H = dh/dx and G = dh/dv (v the pixel noise on the moving object's image points) from
the chain rule written out. ``tests/test_estimating_fast.py`` checks them against the AutoDiffXd
route to round-off. Sign conventions are projection's: E = M - M_d, image y up.

Frame letters: T the task frame (origin at the goal P_d); the paper's camera coordinates
(cX, cY, cZ) of a point p_T = (x, y, z) for the estimator's camera, on the circle of radius r
about T's y axis at angle theta and looking at the origin (paper eq. 11, ``axis_offset`` zero,
as in ``estimating.predict_measurement``), with c = cos theta, s = sin theta::

    a = cX = x c + z s,   b = cY = y,   d = cZ = -x s + z c + r.

A point's image is (u, w) = f (a, b) / D with D = d (perspective) or D = r, the depth of the
origin (weak perspective, paper eq. 8). Writing q = f / D, u_bar = u / D, w_bar = w / D and
(D_x, D_z) = dD/d(x, z) = (-s, c) (perspective) or (0, 0) (weak)::

    du/dx = q c - u_bar D_x,   du/dy = 0,   du/dz = q s - u_bar D_z
    dw/dx = -w_bar D_x,        dw/dy = q,   dw/dz = -w_bar D_z
    du/drho = -u_bar r,  dw/drho = -w_bar r       (dD/dr = 1 for both models: d = ... + r)
    du/dphi = u,         dw/dphi = w.

Rod (paper eq. 8, :func:`partial_servo.maths.projection.rod_image_error`): the pipe's top is the
origin (u0 = w0 = 0), its bottom B = -L_pipe n_d, the rod's lower end L = (X, Y, Z) and upper end
U = L + L_rod n, n = (alpha, 1, beta) / nu, nu = |(alpha, 1, beta)|, alpha = alpha_d + P_4,
beta = beta_d + P_5. With s_pipe = u_B / w_B = a_B / b_B (eq. 7; the depth cancels, so it does
not depend on x), s_rod = (u_L - u_U) / (w_L - w_U) and g the goal offset [px]::

    h = (u_L - g s_pipe,  w_L - g,  s_rod - s_pipe)
    H = (du_L,  dw_L,  (d(u_L - u_U) - s_rod d(w_L - w_U)) / (w_L - w_U))
    dU/dalpha = L_rod (e_x - n_x n) / nu,   dU/dbeta = L_rod (e_z - n_z n) / nu
    G = [[1, 0, 0, 0], [0, 1, 0, 0], [1, -s_rod, -1, s_rod] / (w_L - w_U)]

(v = the noise on (u_L, w_L, u_U, w_U)); ds_rod/dphi = 0 (f cancels in a slope). Point (paper
sec. 4.1): P = (X, Z), the point (X, 0, Z); h = u (the goal's image is 0), H = (du/dX, du/dZ,
du/drho, du/dphi), G = [[1]].

Validity is the general code's: every point in front of the camera (d > MIN_DEPTH, the origin's
d = r included) and, for the rod, both slopes' denominators |w0 - w_B|, |w_L - w_U| above
MIN_SLOPE_DENOMINATOR; where it fails h, H and G are zero.

Batches: every function takes a leading batch axis N and has no Python loop over it. Each
quantity is a column, an (N,) array, or for a batch of one a Python float: the same expressions
then run without numpy's per-call overhead (about a microsecond a call, most of the cost of a
batch of one), and only the results become arrays.
"""

import contextlib
import math

import numpy as np

from partial_servo.maths.projection import MIN_DEPTH, MIN_SLOPE_DENOMINATOR


def _columns(a):
    """The columns of an (N, k) array: floats for a batch of one, else (N,) views."""
    return a[0].tolist() if a.shape[0] == 1 else list(a.T)


def _column(a):
    """An (N,) array as one column: a float for a batch of one."""
    return float(a[0]) if a.shape[0] == 1 else a


def _functions(scalar):
    """(cos, sin, sqrt, exp) of floats (math) or of arrays (numpy)."""
    return (math.cos, math.sin, math.sqrt, math.exp) if scalar else (np.cos, np.sin, np.sqrt, np.exp)


_FLOAT_ARITHMETIC = contextlib.nullcontext()


def _quiet(scalar):
    """No floating-point warnings from the invalid entries of a batch (their results are then
    replaced by zeros); a batch of one stops before any division by zero."""
    return _FLOAT_ARITHMETIC if scalar else np.errstate(divide="ignore", invalid="ignore", over="ignore")


def _calibration(x, p, r_hat, f_hat, exp):
    """(r, f) = (r_hat exp(rho), f_hat exp(phi)) of the state's columns p, p + 1."""
    return r_hat * exp(x[p]), f_hat * exp(x[p + 1])


def _arrays(count, valid, *blocks):
    """Each block (nested lists of columns, the innermost axes of the result) as an array
    (N, ...), zero where not valid; and valid (N,) as an array."""
    if count == 1:
        return (*(np.array([block]) for block in blocks), np.array([valid]))
    out = []
    for block in blocks:
        array = np.array(block)
        array = np.moveaxis(array, -1, 0)
        out.append(np.where(valid.reshape((count,) + (1,) * (array.ndim - 1)), array, 0.0))
    return (*out, valid)


def _invalid(count, *shapes):
    """Zero blocks of the given shapes and valid = False, for a batch of one."""
    return (*(np.zeros((count,) + shape) for shape in shapes), np.zeros(count, dtype=bool))


def point_linearization(x, theta, r_hat, f_hat, model):
    """h, H, G and validity of the point task's image error (paper sec. 4.1) for the estimator.

    Args:
        x: (N, 4) states (X, Z [m], rho, phi); theta: (N,) camera angles [rad]; r_hat, f_hat:
            the believed camera radius [m] and focal length [px] (r = r_hat e^rho, f = f_hat
            e^phi); model: "perspective" or "weak".

    Returns:
        (h (N, 1), H (N, 1, 4) = dh/dx, G (N, 1, 1) = dh/dv, valid (N,) bool).
    """
    count = x.shape[0]
    scalar = count == 1
    cos, sin, _, exp = _functions(scalar)
    columns = _columns(x)
    X, Z = columns[:2]
    r, f = _calibration(columns, 2, r_hat, f_hat, exp)
    theta = _column(theta)
    c, s = cos(theta), sin(theta)
    a = X * c + Z * s
    d = -X * s + Z * c + r
    valid = (r > MIN_DEPTH) & (d > MIN_DEPTH)
    if scalar and not valid:
        return _invalid(count, (1,), (1, 4), (1, 1))
    with _quiet(scalar):
        D = d if model == "perspective" else r
        q = f / D
        u = q * a
        u_bar = u / D
        if model == "perspective":
            du_dX, du_dZ = q * c + u_bar * s, q * s - u_bar * c
        else:
            du_dX, du_dZ = q * c, q * s
        one = 0.0 * c + 1.0
        return _arrays(count, valid, [u], [[du_dX, du_dZ, -u_bar * r, u]], [[one]])


def rod_linearization(x, theta, r_hat, f_hat, model, alpha_d, beta_d, rod_length, pipe_length, goal_offset=0.0):
    """h, H, G and validity of the rod task's image error (paper eq. 8) for the estimator.

    Args:
        x: (N, 7) states (X, Y, Z [m], alpha - alpha_d, beta - beta_d, rho, phi); theta: (N,)
            camera angles [rad]; r_hat, f_hat: the believed camera radius [m] and focal length
            [px] (r = r_hat e^rho, f = f_hat e^phi); model: "perspective" or "weak".
        alpha_d, beta_d: the pipe's direction (alpha_d, 1, beta_d); rod_length, pipe_length [m];
        goal_offset: g [px], the goal g above the pipe's top along its image line (the robot
            cell's alignment stage).

    Returns:
        (h (N, 3), H (N, 3, 7) = dh/dx, G (N, 3, 4) = dh/dv, valid (N,) bool), v
        the pixel noise on (ix, iy) of the rod's lower and upper ends.
    """
    count = x.shape[0]
    scalar = count == 1
    cos, sin, sqrt, exp = _functions(scalar)
    columns = _columns(x)
    X, Y, Z, d_alpha, d_beta = columns[:5]
    r, f = _calibration(columns, 5, r_hat, f_hat, exp)
    theta = _column(theta)
    c, s = cos(theta), sin(theta)
    # The pipe's bottom B = -L_pipe n_d (a constant point of T) and the rod's ends L and U.
    nu_d = math.sqrt(alpha_d * alpha_d + 1.0 + beta_d * beta_d)
    Bx, By, Bz = -pipe_length * alpha_d / nu_d, -pipe_length / nu_d, -pipe_length * beta_d / nu_d
    a_B, d_B = Bx * c + Bz * s, -Bx * s + Bz * c + r
    alpha, beta = alpha_d + d_alpha, beta_d + d_beta
    nu = sqrt(alpha * alpha + 1.0 + beta * beta)
    nx, ny, nz = alpha / nu, 1.0 / nu, beta / nu
    tx, ty, tz = rod_length * nx, rod_length * ny, rod_length * nz
    a_L, d_L = X * c + Z * s, -X * s + Z * c + r
    a_U, b_U, d_U = a_L + tx * c + tz * s, Y + ty, d_L - tx * s + tz * c
    valid = (r > MIN_DEPTH) & (d_B > MIN_DEPTH) & (d_L > MIN_DEPTH) & (d_U > MIN_DEPTH)
    if scalar and not valid:
        return _invalid(count, (3,), (3, 7), (3, 4))
    perspective = model == "perspective"
    with _quiet(scalar):
        D_B, D_L, D_U = (d_B, d_L, d_U) if perspective else (r, r, r)
        w_B = f * By / D_B
        q_L, q_U = f / D_L, f / D_U
        u_L, w_L, u_U, w_U = q_L * a_L, q_L * Y, q_U * a_U, q_U * b_U
        du, dw = u_L - u_U, w_L - w_U
        valid = valid & (abs(w_B) > MIN_SLOPE_DENOMINATOR) & (abs(dw) > MIN_SLOPE_DENOMINATOR)
        if scalar and not valid:
            return _invalid(count, (3,), (3, 7), (3, 4))
        slope_pipe = a_B / By
        slope_rod = du / dw
        ub_L, wb_L, ub_U, wb_U = u_L / D_L, w_L / D_L, u_U / D_U, w_U / D_U
        # dU/d(alpha, beta) in T, then in (a, b, d).
        scale = rod_length / nu
        ta = (scale * (1.0 - nx * nx), -scale * nx * ny, -scale * nx * nz)
        tb = (-scale * nz * nx, -scale * nz * ny, scale * (1.0 - nz * nz))
        da_dalpha, da_dbeta = ta[0] * c + ta[2] * s, tb[0] * c + tb[2] * s
        if perspective:
            Dx, Dz = -s, c
            dD_dalpha, dD_dbeta = -ta[0] * s + ta[2] * c, -tb[0] * s + tb[2] * c
            du_L = (q_L * c - ub_L * Dx, q_L * s - ub_L * Dz)  # d/dX, d/dZ
            du_U = (q_U * c - ub_U * Dx, q_U * s - ub_U * Dz)
            dw_L, dw_U = (-wb_L * Dx, -wb_L * Dz), (-wb_U * Dx, -wb_U * Dz)
            du_U_slopes = (q_U * da_dalpha - ub_U * dD_dalpha, q_U * da_dbeta - ub_U * dD_dbeta)
            dw_U_slopes = (q_U * ta[1] - wb_U * dD_dalpha, q_U * tb[1] - wb_U * dD_dbeta)
        else:
            zero = 0.0 * c
            du_L, du_U = (q_L * c, q_L * s), (q_U * c, q_U * s)
            dw_L = dw_U = (zero, zero)
            du_U_slopes = (q_U * da_dalpha, q_U * da_dbeta)
            dw_U_slopes = (q_U * ta[1], q_U * tb[1])
        zero = 0.0 * c
        # The rod's slope: d s_rod = (d du - s_rod d dw) / dw, du = u_L - u_U, dw = w_L - w_U.
        k = 1.0 / dw
        slope_row = [
            ((du_L[0] - du_U[0]) - slope_rod * (dw_L[0] - dw_U[0])) * k,
            -slope_rod * (q_L - q_U) * k,
            ((du_L[1] - du_U[1]) - slope_rod * (dw_L[1] - dw_U[1])) * k,
            (slope_rod * dw_U_slopes[0] - du_U_slopes[0]) * k,
            (slope_rod * dw_U_slopes[1] - du_U_slopes[1]) * k,
            (-(ub_L - ub_U) + slope_rod * (wb_L - wb_U)) * r * k,
            zero,
        ]
        H = [
            [du_L[0], zero, du_L[1], zero, zero, -ub_L * r, u_L],
            [dw_L[0], q_L, dw_L[1], zero, zero, -wb_L * r, w_L],
            slope_row,
        ]
        one = zero + 1.0
        G = [[one, zero, zero, zero], [zero, one, zero, zero], [k, -slope_rod * k, -k, slope_rod * k]]
        h = [u_L - goal_offset * slope_pipe, w_L - goal_offset, slope_rod - slope_pipe]
        return _arrays(count, valid, h, H, G)
