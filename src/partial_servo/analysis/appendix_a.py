"""The paper's Appendix A: the weak-perspective controller on a full-perspective camera.

With the camera of eq. 11 (no axis offset), lower endpoint P = (X, Y, Z), rod direction
d = (alpha, 1, beta) (absolute), c = cos th, s = sin th, cX = X c + Z s, and::

    w_H = -X s + Z c + r                      (the depth cZ of P)
    w_J = (alpha s - beta c) Y + w_H          (paper's definition)

perspective projection gives (ix, iy) = f (cX, Y) / w_H and, because the image slope of a
segment only depends on its direction, for any rod length::

    i_alpha = (A w_H - cX B) / w_J,   A = alpha c + beta s,  B = -alpha s + beta c.

Derivatives (J_pers = d(ix, iy, i_alpha) / d(X, Y, Z, alpha, beta), paper eq. 12)::

    row ix:      f (c w_H + s cX, 0, s w_H - c cX, 0, 0) / w_H^2
    row iy:      f (s Y, w_H, -c Y, 0, 0) / w_H^2
    row i_alpha: ((-A s - B c) w_J + N s,  -N (alpha s - beta c),  (A c - B s) w_J - N c,
                  (c w_H + s cX) w_J - N s Y,  (s w_H - c cX) w_J + N c Y) / w_J^2,
                 N = A w_H - cX B.

Multiplying by pinv(J_weak) (columns (c/k, 0, s/k, 0, 0), (0, 1/k, 0, 0, 0), (0, 0, 0, c, s),
k = f / r) gives a lower-triangular matrix (paper eq. 15) with::

    a11 = r / w_H,  a12 = 0,  a22 = r / w_H,  a33 = w_H / w_J,
    a31 = (r/f)(J31 c + J33 s),  a32 = (r/f) J32.

The paper prints a12 = -Z sin th - X cos th and a22 = (r/w_H)(1 - Y/w_H); both disagree with the
derivation and with automatic differentiation of the projection (tests): iy = f Y / w_H and w_H
does not depend on Y, so d iy / dY = f / w_H exactly, and ix does not depend on Y at all. Its
a32 (-J31 sin th + J32 + J33 cos th) is not (r/f) J32 either. The eigenvalues are the diagonal,
so the error decays (continuous time) iff w_H > 0 and w_J > 0: the paper's extra condition
w_H > Y is not needed. For the discrete loop with gain lam each eigenvalue mu must also satisfy
0 < lam mu < 2: w_H > lam r / 2 and w_H / w_J < 2 / lam.
"""

import numpy as np
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.maths.jacobians import pinv
from partial_servo.scenario import variant


class AppendixAError(ValueError):
    """A pose at which the perspective analysis is undefined."""


def depths(scenario, pose_error, theta):
    """(w_H, w_J) of paper Appendix A for the rod's pose error at camera angle theta."""
    q = scenario.task.goal_pose() + np.asarray(pose_error, dtype=float)
    X, Y, Z, alpha, beta = q
    c, s = np.cos(theta), np.sin(theta)
    w_H = -X * s + Z * c + scenario.camera.r
    w_J = (alpha * s - beta * c) * Y + w_H
    return float(w_H), float(w_J)


def measurement_jacobian(scenario, pose_error, theta, model):
    """d E / d P of the true camera (``model``: "weak" or "perspective") by automatic
    differentiation through the projection. Raises AppendixAError where E is undefined."""
    if model != scenario.camera.measurement:
        scenario = variant(scenario, {"camera.measurement": model}, check_gain=False)
    task, camera = scenario.task, scenario.camera
    X_WC = camera_pose_in_world(theta, camera.r, camera.axis_offset)
    q = InitializeAutoDiff(task.goal_pose() + np.asarray(pose_error, dtype=float))[:, 0]
    E, valid = task.image_error(q, X_WC, camera)
    if not valid:
        raise AppendixAError(
            "the pose is not measurable by a perspective camera at this angle: it is behind the "
            "camera (w_H <= 0) or the rod is horizontal in the image (w_J = 0)"
        )
    return ExtractGradient(E)


def perspective_jacobian_closed_form(scenario, pose_error, theta):
    """J_pers (3, 5) of the rod task from the closed form in this module's docstring."""
    q = scenario.task.goal_pose() + np.asarray(pose_error, dtype=float)
    X, Y, Z, alpha, beta = q
    f, r = scenario.camera.f, scenario.camera.r
    c, s = np.cos(theta), np.sin(theta)
    cX = X * c + Z * s
    w_H = -X * s + Z * c + r
    w_J = (alpha * s - beta * c) * Y + w_H
    A, B = alpha * c + beta * s, -alpha * s + beta * c
    N = A * w_H - cX * B
    row_x = f * np.array([c * w_H + s * cX, 0.0, s * w_H - c * cX, 0.0, 0.0]) / w_H**2
    row_y = f * np.array([s * Y, w_H, -c * Y, 0.0, 0.0]) / w_H**2
    row_a = (
        np.array(
            [
                (-A * s - B * c) * w_J + N * s,
                -N * (alpha * s - beta * c),
                (A * c - B * s) * w_J - N * c,
                (c * w_H + s * cX) * w_J - N * s * Y,
                (s * w_H - c * cX) * w_J + N * c * Y,
            ]
        )
        / w_J**2
    )
    return np.stack([row_x, row_y, row_a])


def controller_jacobian(scenario, theta):
    """The controller's J_weak (with its beliefs of r and f)."""
    controller = scenario.controller_parameters()
    return controller.task.weak_jacobian(theta, controller.k)


def pers_times_pinv_weak(scenario, pose_error, theta):
    """J_pers pinv(J_weak) (m, m) by automatic differentiation, and its eigenvalues."""
    J_pers = measurement_jacobian(scenario, pose_error, theta, "perspective")
    M = J_pers @ pinv(controller_jacobian(scenario, theta), scenario.controller.rank_tolerance)
    return M, np.linalg.eigvals(M)


def predicted_eigenvalues(scenario, pose_error, theta):
    """The diagonal (r/w_H, r/w_H, w_H/w_J) of the closed form (true r and f)."""
    w_H, w_J = depths(scenario, pose_error, theta)
    r = scenario.camera.r
    return np.array([r / w_H, r / w_H, w_H / w_J])


def decay_region(scenario, theta, X, Z, Y, tilt):
    """Smallest eigenvalue of J_pers pinv(J_weak) on a grid, by automatic differentiation.

    Args:
        X, Z: 1-D grids [m]; Y: height of the rod's lower endpoint [m];
        tilt: the rod's direction error (dalpha, dbeta) added to the pipe's.

    Returns:
        (min eigenvalue (len(Z), len(X)) with NaN where unmeasurable, w_H grid, w_J grid).
    """
    smallest = np.full((len(Z), len(X)), np.nan)
    w_H = np.zeros_like(smallest)
    w_J = np.zeros_like(smallest)
    for i, z in enumerate(Z):
        for j, x in enumerate(X):
            P = np.array([x, Y, z, tilt[0], tilt[1]])
            w_H[i, j], w_J[i, j] = depths(scenario, P, theta)
            try:
                smallest[i, j] = np.min(np.real(pers_times_pinv_weak(scenario, P, theta)[1]))
            except AppendixAError:
                pass
    return smallest, w_H, w_J
