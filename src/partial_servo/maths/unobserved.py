"""Estimate of the unobserved error component from two consecutive images (paper eqs. 5-6).

Setting (one 2-D "point" subprocess, paper sec. 4.1.3): a 2-vector error P in some plane is seen
through one observed component cX(theta) = u(theta) . P, u = (cos theta, sin theta); the
unobserved one is cZ(theta) = n(theta) . P, n = (-sin theta, cos theta). Between image j-1 (angle
theta_prev) and image j (angle theta_now) the robot moved by the known ``move`` (world
components of the same plane), so P_now = P_prev + move. With D = theta_now - theta_prev:

    cX_now = cos D cX_prev + sin D cZ_prev + u_now . move      ->  solve for cZ_prev,
    cZ_now = -sin D cX_prev + cos D cZ_prev + n_now . move.

This is paper eq. 5 for any two angles and any move. With the paper's move
dP = -d u_prev (d = Delta c'X_{j-1}) it reduces to paper eq. 6::

    cZ_j = (d - cX_{j-1}) / sin D + cos D / sin D * cX_j,

which the paper prints as (1/sin D)(r/f)(Delta c'X_{j-1} - ix_{j-1}) + ...: there Delta c'X must be
read in image units (pixels), or the two terms of the bracket have different units.

The estimate is used only to choose the camera direction (paper sec. 4.1.3), never to move the
robot. It is undefined when the camera did not turn (sin D = 0).
"""

import numpy as np

# Below this |sin(theta_now - theta_prev)| the unobserved component is not estimated.
MIN_SIN_CAMERA_TURN = 1e-6


def estimate_unobserved(observed_prev, observed_now, theta_prev, theta_now, move, min_sin=MIN_SIN_CAMERA_TURN):
    """Estimate cZ at the current image from two images and the known move between them.

    Args:
        observed_prev, observed_now: (...) observed components cX of the error at the two images
            (same units as the error, e.g. metres: (r/f) ix).
        theta_prev, theta_now: (...) camera angles of the two images [rad].
        move: (..., 2) the robot's move between the two images, in the plane's world components.
        min_sin: smallest |sin(theta_now - theta_prev)| for which an estimate is returned.

    Returns:
        (cz_now (...), valid (...) bool); cz_now is 0 where not valid.
    """
    move = np.asarray(move, dtype=float)
    turn = np.asarray(theta_now, dtype=float) - np.asarray(theta_prev, dtype=float)
    sin_turn, cos_turn = np.sin(turn), np.cos(turn)
    valid = np.abs(sin_turn) > min_sin
    safe_sin = np.where(valid, sin_turn, 1.0)
    c_now, s_now = np.cos(theta_now), np.sin(theta_now)
    u_move = c_now * move[..., 0] + s_now * move[..., 1]
    n_move = -s_now * move[..., 0] + c_now * move[..., 1]
    cz_prev = (observed_now - u_move - cos_turn * observed_prev) / safe_sin
    cz_now = -sin_turn * observed_prev + cos_turn * cz_prev + n_move
    return np.where(valid, cz_now, 0.0), valid


def error_from_components(observed, unobserved, theta):
    """World components (..., 2) of the error whose camera components are (cX, cZ) at theta."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * observed - s * unobserved, s * observed + c * unobserved], axis=-1)
