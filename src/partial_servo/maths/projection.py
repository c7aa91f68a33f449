"""Weak- and full-perspective projection of points and rods; the image errors E of the tasks.

Sign conventions: image coordinates are the paper's (ix to the paper's cx, iy up), in pixels,
relative to the principal point; E = M - M_d (measurement minus the goal's measurement).

- Weak perspective (paper sec. 4.1.2, eq. 8): every point is projected with the depth of the
  reference point, the goal P_d (the origin of T), which is r for the paper's camera:
  ``(ix, iy) = f (cX, cY) / cZ(P_d)``.
- Full perspective (paper Appendix A): ``(ix, iy) = f (cX, cY) / cZ``.
- Rod: lower endpoint P = (X, Y, Z) in T, direction (alpha, 1, beta) (components divided by the
  y_T component, paper Fig. 6), upper endpoint P_0 = P + L (alpha, 1, beta) / |(alpha, 1, beta)|.
- Image slope (paper eq. 7): ``i_alpha = (ix - ix0) / (iy - iy0)`` of the lower and upper
  endpoints' images. Under weak perspective it is ``alpha cos th + beta sin th`` exactly.

All functions take float or AutoDiffXd (object) arrays; validity flags are computed on values.
"""

import numpy as np

from partial_servo.maths.frames import drake_camera_to_paper, points_in_camera_frame, task_to_world
from partial_servo.maths.scalar import values_of

MEASUREMENT_MODELS = ("weak", "perspective")

# A point closer to the camera plane than this (metres) is behind the camera for our purposes.
MIN_DEPTH = 1e-6
# |iy - iy0| below this (pixels) makes the image slope of eq. 7 undefined (rod horizontal).
MIN_SLOPE_DENOMINATOR = 1e-9


def check_measurement_model(model):
    """Raise ValueError unless ``model`` is one of MEASUREMENT_MODELS."""
    if model not in MEASUREMENT_MODELS:
        raise ValueError(f"unknown measurement model {model!r}; expected one of {', '.join(MEASUREMENT_MODELS)}")


def project_paper_points(c_P, f, model, reference_depth):
    """Project points given in the paper's camera coordinates.

    Args:
        c_P: (..., 3) points (cX, cY, cZ) [m].
        f: focal length [px].
        model: "weak" or "perspective".
        reference_depth: depth cZ of the reference point used by weak perspective [m].

    Returns:
        (..., 2) image points (ix, iy) [px].
    """
    c_P = np.asarray(c_P)
    depth = c_P[..., 2] if model == "perspective" else reference_depth
    return np.stack([f * c_P[..., 0] / depth, f * c_P[..., 1] / depth], axis=-1)


def paper_coordinates(p_T, X_WC_vector, p_WT=(0.0, 0.0, 0.0)):
    """Paper camera coordinates (..., 3) of points p_T (..., 3) given in T."""
    return drake_camera_to_paper(points_in_camera_frame(task_to_world(p_T, p_WT), X_WC_vector))


def rod_direction(alpha, beta):
    """Unit direction of a rod whose direction is (alpha, 1, beta) in T (paper Fig. 6)."""
    one = 0.0 * alpha + 1.0
    d = np.stack([alpha, one, beta], axis=-1)
    return d / np.asarray(np.sqrt(alpha * alpha + 1.0 + beta * beta))[..., None]


def rod_endpoints(q, rod_length):
    """Lower and upper endpoints in T of the moving rod.

    Args:
        q: (..., 5) absolute rod pose (X, Y, Z, alpha, beta): lower endpoint [m] and direction.
        rod_length: L [m].

    Returns:
        (..., 2, 3): [lower P, upper P_0].
    """
    q = np.asarray(q)
    lower = q[..., 0:3]
    upper = lower + rod_length * rod_direction(q[..., 3], q[..., 4])
    return np.stack([lower, upper], axis=-2)


def pipe_points(alpha_d, beta_d, pipe_length):
    """Upper endpoint (the goal, T's origin) and lower endpoint of the stationary pipe, (2, 3)."""
    top = np.zeros(3)
    return np.stack([top, top - pipe_length * rod_direction(np.asarray(alpha_d), np.asarray(beta_d))])


def image_slope(lower_image, upper_image):
    """The paper's eq. 7: slope (ix - ix0) / (iy - iy0) of a segment from its endpoints' images (..., 2)."""
    return (lower_image[..., 0] - upper_image[..., 0]) / (lower_image[..., 1] - upper_image[..., 1])


def _depths_valid(c_P):
    return np.all(values_of(c_P[..., 2]) > MIN_DEPTH, axis=-1)


def point_image_error(q, X_WC_vector, f, model, p_WT=(0.0, 0.0, 0.0), noise=None):
    """Image error of the reduced 2-D task (paper sec. 4.1): E = ix(P) - ix(P_d).

    Args:
        q: (..., 2) position (X, Z) of the point in the plane y_T = 0 [m].
        X_WC_vector: (..., 12) camera pose.
        f: focal length [px].
        model: "weak" or "perspective".
        noise: optional (..., 1) pixel noise added to the point's ix.

    Returns:
        (E (..., 1), valid (...) bool): not valid (and E = 0) when the point is behind the camera.
    """
    q = np.asarray(q)
    zero = 0.0 * q[..., 0]
    point = np.stack([q[..., 0], zero, q[..., 1]], axis=-1)
    points = np.stack([np.zeros_like(point), point], axis=-2)
    c_P = paper_coordinates(points, X_WC_vector, p_WT)
    image = project_paper_points(c_P, f, model, c_P[..., 0:1, 2])
    E = image[..., 1:2, 0] - image[..., 0:1, 0]
    if noise is not None:
        E = E + noise
    valid = _depths_valid(c_P)
    return np.where(valid[..., None], E, 0.0 * E), valid


def rod_image_error(
    q,
    X_WC_vector,
    f,
    model,
    alpha_d,
    beta_d,
    rod_length,
    pipe_length,
    p_WT=(0.0, 0.0, 0.0),
    noise=None,
    goal_offset=0.0,
):
    """Image error of the 3-D rod task (paper eq. 8): E = (ix, iy, i_alpha - i_alpha_d).

    ix, iy are the lower endpoint's image minus the goal's (the pipe's upper endpoint) image.
    With ``goal_offset`` g [px] the goal is g above the pipe's upper end along the pipe's image
    line, as the robot cell's alignment stage measures it: E -= (g i_alpha_pipe, g, 0).

    Args:
        q: (..., 5) absolute rod pose (X, Y, Z, alpha, beta) in T.
        X_WC_vector: (..., 12) camera pose.
        f: focal length [px]; model: "weak" or "perspective".
        alpha_d, beta_d: the pipe's direction (alpha_d, 1, beta_d).
        rod_length, pipe_length: [m], used for the slopes.
        noise: optional (..., 4) pixel noise on (ix, iy) of the rod's lower and upper endpoints.

    Returns:
        (E (..., 3), valid (...) bool): not valid (and E = 0) when a point is behind the camera
        or a slope is undefined (a rod horizontal in the image).
    """
    rod = rod_endpoints(q, rod_length)
    pipe = np.broadcast_to(pipe_points(alpha_d, beta_d, pipe_length), rod.shape)
    points = np.concatenate([pipe, rod], axis=-2)
    c_P = paper_coordinates(points, X_WC_vector, p_WT)
    image = project_paper_points(c_P, f, model, c_P[..., 0:1, 2])
    if noise is not None:
        noise = np.asarray(noise)
        image = image + np.concatenate(
            [np.zeros(noise.shape[:-1] + (2, 2)), noise.reshape(noise.shape[:-1] + (2, 2))], axis=-2
        )
    values = values_of(image)
    valid = (
        _depths_valid(c_P)
        & (np.abs(values[..., 0, 1] - values[..., 1, 1]) > MIN_SLOPE_DENOMINATOR)
        & (np.abs(values[..., 2, 1] - values[..., 3, 1]) > MIN_SLOPE_DENOMINATOR)
    )
    # Replace undefined slopes' denominators by 1 so that no inf/NaN is ever formed.
    safe = np.where(valid[..., None, None], image, 0.0 * image + np.array([[0.0, 1.0], [0.0, 0.0]] * 2))
    slope_pipe = image_slope(safe[..., 0, :], safe[..., 1, :])
    slope_rod = image_slope(safe[..., 2, :], safe[..., 3, :])
    E = np.stack(
        [
            image[..., 2, 0] - image[..., 0, 0] - goal_offset * slope_pipe,
            image[..., 2, 1] - image[..., 0, 1] - goal_offset,
            slope_rod - slope_pipe,
        ],
        axis=-1,
    )
    return np.where(valid[..., None], E, 0.0 * E), valid
