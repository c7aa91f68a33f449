"""Frames of the task and the camera on a circle (paper eq. 11).

Frame letters (Drake's monogram notation)::

    W  Drake's world frame, +z up (gravity along -z).
    T  the paper's task ("world") frame: origin at the goal P_d (the pipe's upper endpoint),
       +y up along the turntable's axis, x horizontal, z = x cross y horizontal. Right-handed.
       R_WT maps x_T -> x_W, y_T -> z_W, z_T -> -y_W.
    C  Drake's camera frame: +x right, +y down, +z out of the lens (RgbdSensor convention).

The paper's camera coordinates (cX, cY, cZ) of a point are *not* Drake's camera frame C:
with theta the camera angle of paper sec. 4.1.1, the paper's axes in T are::

    cx = (cos th, 0, sin th),  cy = (0, 1, 0) (image y up),  cz = (-sin th, 0, cos th),

so (cX, cY, cZ) = (-x_C, -y_C, z_C): the image is Drake's image turned by 180 degrees. The
one conversion lives in :func:`drake_camera_to_paper`.

The camera moves on a circle of radius r about the vertical axis through ``axis_offset`` (a
point of the horizontal plane y_T = 0, (0, 0, 0) in the paper's ideal set-up) and looks at that
axis point. For ``axis_offset = 0``, paper eq. 11 holds::

    cP = (X cos th + Z sin th,  Y,  -X sin th + Z cos th + r).

Camera poses travel between systems as 12-vectors: the row-major flattening of Drake's 3x4
matrix ``[R | p]`` (``RigidTransform.GetAsMatrix34()``). All functions accept float or
AutoDiffXd (object) arrays.
"""

import numpy as np

# Columns: the T axes expressed in W.
R_WT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

POSE_VECTOR_SIZE = 12


def paper_camera_axes_T(theta):
    """The paper's camera axes (cx, cy, cz) in T for camera angle theta.

    Args:
        theta: scalar or (...,) array [rad].

    Returns:
        (..., 3, 3) array whose rows are cx, cy, cz (``axes @ v_T`` gives paper camera coords).
    """
    c, s = np.cos(theta), np.sin(theta)
    zero, one = 0.0 * c, 0.0 * c + 1.0
    rows = [np.stack(row, axis=-1) for row in ((c, zero, s), (zero, one, zero), (-s, zero, c))]
    return np.stack(rows, axis=-2)


def camera_pose_in_task_frame(theta, r, axis_offset=(0.0, 0.0)):
    """Pose X_TC of Drake's camera frame C on the circle, as (R_TC, p_TC).

    Args:
        theta: camera angle [rad] (paper sec. 4.1.1: angle of the camera position from -z_T,
            measured so that eq. 11 holds).
        r: radius of the camera's circle [m], r > 0.
        axis_offset: (x, z) of the turntable axis in T [m]; the camera looks at it.

    Returns:
        R_TC (..., 3, 3) and p_TC (..., 3) for theta of shape (...).
    """
    axes = paper_camera_axes_T(theta)
    # Drake's camera axes in T: x_C = -cx, y_C = -cy, z_C = cz.
    R_TC = np.stack([-axes[..., 0, :], -axes[..., 1, :], axes[..., 2, :]], axis=-1)
    ox, oz = axis_offset
    c, s = np.cos(theta), np.sin(theta)
    p_TC = np.stack([ox + r * s, 0.0 * c, oz - r * c], axis=-1)
    return R_TC, p_TC


def camera_pose_in_world(theta, r, axis_offset=(0.0, 0.0), p_WT=(0.0, 0.0, 0.0)):
    """Pose X_WC of the camera as a (..., 12) vector (row-major ``[R_WC | p_WC]``)."""
    R_TC, p_TC = camera_pose_in_task_frame(theta, r, axis_offset)
    R_WC = R_WT @ R_TC
    p_WC = p_TC @ R_WT.T + np.asarray(p_WT)
    return pose_to_vector(R_WC, p_WC)


def pose_to_vector(R, p):
    """(R (..., 3, 3), p (..., 3)) -> (..., 12), row-major flattening of ``[R | p]``."""
    M = np.concatenate([R, np.asarray(p)[..., None]], axis=-1)
    return M.reshape(M.shape[:-2] + (12,))


def vector_to_pose(X_vector):
    """(..., 12) -> (R (..., 3, 3), p (..., 3)). Inverse of :func:`pose_to_vector`."""
    X_vector = np.asarray(X_vector)
    M = X_vector.reshape(X_vector.shape[:-1] + (3, 4))
    return M[..., :3], M[..., 3]


def points_in_camera_frame(p_W, X_WC_vector):
    """Drake-camera-frame coordinates of world points.

    Args:
        p_W: (..., n, 3) points in W.
        X_WC_vector: (..., 12) camera pose.

    Returns:
        (..., n, 3) points p_C = R_WC^T (p_W - p_WC).
    """
    R_WC, p_WC = vector_to_pose(X_WC_vector)
    return (np.asarray(p_W) - p_WC[..., None, :]) @ R_WC


def drake_camera_to_paper(p_C):
    """Drake camera coordinates (x right, y down, z forward) -> paper (cX, cY, cZ) = (-x, -y, z).

    Args:
        p_C: (..., 3).
    """
    p_C = np.asarray(p_C)
    return np.stack([-p_C[..., 0], -p_C[..., 1], p_C[..., 2]], axis=-1)


def task_to_world(p_T, p_WT=(0.0, 0.0, 0.0)):
    """Points (..., 3) in T -> W."""
    return np.asarray(p_T) @ R_WT.T + np.asarray(p_WT)
