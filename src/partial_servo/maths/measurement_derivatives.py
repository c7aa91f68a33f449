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
then run without numpy's per-call overhead (most of the cost of a batch of one:
docs/PERFORMANCE.md), and only the results become arrays. ``gram=True`` adds G G^T (the
estimator's R = sigma^2 G G^T + floor), written out as well.
"""

import contextlib
import math
import struct

import numpy as np

from partial_servo.maths.projection import MIN_DEPTH, MIN_SLOPE_DENOMINATOR

_FLOATS = contextlib.nullcontext()
# struct layouts of the packed results of a batch of one, by their number of floats.
_LAYOUTS = {}


def _inputs(x, theta, r_hat, f_hat, p):
    """(scalar, columns of x's pose entries, c, s, r, f, math functions): for a batch of one
    Python floats and ``math``, else (N,) arrays and numpy; c, s = cos, sin theta; r = r_hat
    e^rho, f = f_hat e^phi."""
    if x.shape[0] == 1:
        columns, angle = x[0].tolist(), float(theta[0])
        r, f = r_hat * math.exp(columns[p]), f_hat * math.exp(columns[p + 1])
        return True, columns[:p], math.cos(angle), math.sin(angle), r, f, math.sqrt
    r, f = r_hat * np.exp(x[:, p]), f_hat * np.exp(x[:, p + 1])
    return False, list(x[:, :p].T), np.cos(theta), np.sin(theta), r, f, np.sqrt


def _quiet(scalar):
    """No floating-point warnings from a batch's invalid entries (their results are replaced by
    zeros afterwards); a batch of one stops before any division by zero."""
    return _FLOATS if scalar else np.errstate(divide="ignore", invalid="ignore", over="ignore")


def _pack(scalar, valid, rows, n, gram):
    """(h (N, m), H (N, m, n), G (N, m, k), valid (N,)), and G G^T (N, m, m) after G with
    ``gram``: views of one array (N, m, 1 + n + k [+ m]) made of ``rows`` [h_i, H_i, G_i,
    (G G^T)_i] of columns, zero where not valid (one numpy call for a batch of one)."""
    if scalar:
        values = [value for row in rows for value in row]
        layout = _LAYOUTS.get(len(values))
        if layout is None:
            layout = _LAYOUTS[len(values)] = struct.Struct(f"{len(values)}d")
        # Packed as bytes: faster than numpy's conversion of a list of floats, element by element.
        packed = np.frombuffer(bytearray(layout.pack(*values))).reshape(1, len(rows), -1)
        valid = np.array([valid])
    else:
        packed = np.where(valid[:, None, None], np.moveaxis(np.array(rows), -1, 0), 0.0)
    k = packed.shape[2] - 1 - n - (len(rows) if gram else 0)
    out = (packed[:, :, 0], packed[:, :, 1 : 1 + n], packed[:, :, 1 + n : 1 + n + k], valid)
    return (*out, packed[:, :, 1 + n + k :]) if gram else out


def _invalid(m, n, k, gram):
    """:func:`_pack`'s zeros for a batch of one that is not valid."""
    packed = np.zeros((1, m, 1 + n + k + (m if gram else 0)))
    out = (packed[:, :, 0], packed[:, :, 1 : 1 + n], packed[:, :, 1 + n : 1 + n + k], np.zeros(1, dtype=bool))
    return (*out, packed[:, :, 1 + n + k :]) if gram else out


def point_linearization(x, theta, r_hat, f_hat, model, gram=False):
    """h, H, G and validity of the point task's image error (paper sec. 4.1) for the estimator.

    Args:
        x: (N, 4) states (X, Z [m], rho, phi); theta: (N,) camera angles [rad]; r_hat, f_hat:
            the believed camera radius [m] and focal length [px] (r = r_hat e^rho, f = f_hat
            e^phi); model: "perspective" or "weak".
        gram: also return G G^T.

    Returns:
        (h (N, 1), H (N, 1, 4) = dh/dx, G (N, 1, 1) = dh/dv, valid (N,) bool[, G G^T (N, 1, 1)]).
    """
    scalar, (X, Z), c, s, r, f, _ = _inputs(x, theta, r_hat, f_hat, 2)
    a = X * c + Z * s
    d = -X * s + Z * c + r
    valid = (r > MIN_DEPTH) & (d > MIN_DEPTH)
    if scalar and not valid:
        return _invalid(1, 4, 1, gram)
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
        row = [u, du_dX, du_dZ, -u_bar * r, u, one]
        return _pack(scalar, valid, [row + [one] if gram else row], 4, gram)


def rod_linearization(
    x, theta, r_hat, f_hat, model, alpha_d, beta_d, rod_length, pipe_length, goal_offset=0.0, gram=False
):
    """h, H, G and validity of the rod task's image error (paper eq. 8) for the estimator.

    Args:
        x: (N, 7) states (X, Y, Z [m], alpha - alpha_d, beta - beta_d, rho, phi); theta: (N,)
            camera angles [rad]; r_hat, f_hat: the believed camera radius [m] and focal length
            [px] (r = r_hat e^rho, f = f_hat e^phi); model: "perspective" or "weak".
        alpha_d, beta_d: the pipe's direction (alpha_d, 1, beta_d); rod_length, pipe_length [m];
        goal_offset: g [px], the goal g above the pipe's top along its image line (the robot
            cell's alignment stage).
        gram: also return G G^T = [[1, 0, k], [0, 1, -s_rod k], [k, -s_rod k, 2 k^2 (1 + s_rod^2)]],
            k = 1 / (w_L - w_U).

    Returns:
        (h (N, 3), H (N, 3, 7) = dh/dx, G (N, 3, 4) = dh/dv, valid (N,) bool[, G G^T (N, 3, 3)]),
        v the pixel noise on (ix, iy) of the rod's lower and upper ends.
    """
    scalar, (X, Y, Z, d_alpha, d_beta), c, s, r, f, sqrt = _inputs(x, theta, r_hat, f_hat, 5)
    # The pipe's bottom B = -L_pipe n_d (a constant point of T) and the rod's ends L and U.
    nu_d = math.sqrt(alpha_d * alpha_d + 1.0 + beta_d * beta_d)
    Bx, By, Bz = -pipe_length * alpha_d / nu_d, -pipe_length / nu_d, -pipe_length * beta_d / nu_d
    a_B, d_B = Bx * c + Bz * s, -Bx * s + Bz * c + r
    alpha, beta = alpha_d + d_alpha, beta_d + d_beta
    nu = sqrt(alpha * alpha + 1.0 + beta * beta)
    nx, ny, nz = alpha / nu, 1.0 / nu, beta / nu
    tx, tz = rod_length * nx, rod_length * nz
    a_L, d_L = X * c + Z * s, -X * s + Z * c + r
    a_U, b_U, d_U = a_L + tx * c + tz * s, Y + rod_length * ny, d_L - tx * s + tz * c
    valid = (r > MIN_DEPTH) & (d_B > MIN_DEPTH) & (d_L > MIN_DEPTH) & (d_U > MIN_DEPTH)
    if scalar and not valid:
        return _invalid(3, 7, 4, gram)
    perspective = model == "perspective"
    with _quiet(scalar):
        D_B, D_L, D_U = (d_B, d_L, d_U) if perspective else (r, r, r)
        q_L, q_U = f / D_L, f / D_U
        u_L, w_L, u_U, w_U = q_L * a_L, q_L * Y, q_U * a_U, q_U * b_U
        dw = w_L - w_U
        valid = valid & (abs(f * By / D_B) > MIN_SLOPE_DENOMINATOR) & (abs(dw) > MIN_SLOPE_DENOMINATOR)
        if scalar and not valid:
            return _invalid(3, 7, 4, gram)
        slope_pipe = a_B / By
        slope_rod = (u_L - u_U) / dw
        k = 1.0 / dw
        ub_L, wb_L, ub_U, wb_U = u_L / D_L, w_L / D_L, u_U / D_U, w_U / D_U
        # dU/d(alpha, beta) = L_rod (e_x - n_x n, e_z - n_z n) / nu in T, then in (a, b, d).
        scale = rod_length / nu
        ta_x, ta_y, ta_z = scale * (1.0 - nx * nx), -scale * nx * ny, -scale * nx * nz
        tb_x, tb_y, tb_z = -scale * nz * nx, -scale * nz * ny, scale * (1.0 - nz * nz)
        da_dalpha, da_dbeta = ta_x * c + ta_z * s, tb_x * c + tb_z * s
        zero = 0.0 * c
        if perspective:  # (D_x, D_z) = (-s, c): du/dx = q c + u_bar s, dw/dx = w_bar s, ...
            du_L_dX, du_L_dZ, du_U_dX, du_U_dZ = (
                q_L * c + ub_L * s,
                q_L * s - ub_L * c,
                q_U * c + ub_U * s,
                q_U * s - ub_U * c,
            )
            dw_L_dX, dw_L_dZ, dw_U_dX, dw_U_dZ = wb_L * s, -wb_L * c, wb_U * s, -wb_U * c
            dD_dalpha, dD_dbeta = -ta_x * s + ta_z * c, -tb_x * s + tb_z * c
            du_U_dalpha, du_U_dbeta = q_U * da_dalpha - ub_U * dD_dalpha, q_U * da_dbeta - ub_U * dD_dbeta
            dw_U_dalpha, dw_U_dbeta = q_U * ta_y - wb_U * dD_dalpha, q_U * tb_y - wb_U * dD_dbeta
        else:  # D = r: no depth derivatives
            du_L_dX, du_L_dZ, du_U_dX, du_U_dZ = q_L * c, q_L * s, q_U * c, q_U * s
            dw_L_dX = dw_L_dZ = dw_U_dX = dw_U_dZ = zero
            du_U_dalpha, du_U_dbeta = q_U * da_dalpha, q_U * da_dbeta
            dw_U_dalpha, dw_U_dbeta = q_U * ta_y, q_U * tb_y
        one = zero + 1.0
        rows = [  # h_i, H_i = dh_i/d(X, Y, Z, d_alpha, d_beta, rho, phi), G_i = dh_i/dv
            [u_L - goal_offset * slope_pipe, du_L_dX, zero, du_L_dZ, zero, zero, -ub_L * r, u_L, one, zero, zero, zero],
            [w_L - goal_offset, dw_L_dX, q_L, dw_L_dZ, zero, zero, -wb_L * r, w_L, zero, one, zero, zero],
            [
                slope_rod - slope_pipe,
                ((du_L_dX - du_U_dX) - slope_rod * (dw_L_dX - dw_U_dX)) * k,  # (d du - s_rod d dw) / dw
                -slope_rod * (q_L - q_U) * k,
                ((du_L_dZ - du_U_dZ) - slope_rod * (dw_L_dZ - dw_U_dZ)) * k,
                (slope_rod * dw_U_dalpha - du_U_dalpha) * k,
                (slope_rod * dw_U_dbeta - du_U_dbeta) * k,
                (slope_rod * (wb_L - wb_U) - (ub_L - ub_U)) * r * k,
                zero,
                k,
                -slope_rod * k,
                -k,
                slope_rod * k,
            ],
        ]
        if gram:
            rows[0] += [one, zero, k]
            rows[1] += [zero, one, -slope_rod * k]
            rows[2] += [k, -slope_rod * k, 2.0 * k * k * (1.0 + slope_rod * slope_rod)]
        return _pack(scalar, valid, rows, 7, gram)
