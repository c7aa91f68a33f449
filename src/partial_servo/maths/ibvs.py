"""Image-based visual servoing (IBVS) of point features: the classic full-information instance of
the paper's general controller dP = -lam pinv(J) E (paper eq. 2), as in ViSP's
``tutorial-ibvs-4pts`` and Corke's toolboxes (Chaumette & Hutchinson, "Visual servo control,
Part I", IEEE RAM 2006).

Frame letters (Drake's monogram notation)::

    W  the world frame; in the IBVS diagram the object's frame O is the world frame (the object
       is fixed at the origin), so p_WP are the object points' coordinates.
    C  the camera frame: +x right, +y down, +z out of the lens. ViSP, Corke and Drake's
       RgbdSensor use this same convention: no conversion anywhere.
    D  the desired camera frame (ViSP's cd).

ViSP's ``cMo`` is X_CO, the pose of O in C (``p_C = R_CO p_O + p_CO``); its
``vpHomogeneousMatrix(tx, ty, tz, tux, tuy, tuz)`` is the *pose vector*
q = (p_CO [m], theta u of R_CO [rad]) (ViSP's vpPoseVector), the convention of
:func:`pose_from_vector`.

Velocities: the camera's spatial velocity expressed in its own frame C, in visual servoing's
order ``V = (v_x, v_y, v_z, w_x, w_y, w_z)`` = [linear; angular] [m/s, rad/s]. Drake's
``SpatialVelocity`` is [angular; linear]: :func:`drake_spatial_velocity` converts (the only
place the two orders meet).

Features: s = (x_1, y_1, ..., x_n, y_n), the normalised image coordinates x = X/Z, y = Y/Z of
the points (X, Y, Z) = p_CP (dimensionless); the error is E = s - s* (ViSP's
``vpFeaturePoint::error``).

Interaction matrix of one point (Chaumette & Hutchinson 2006, eq. 11), ds/dt = L V. Derivation:
a point fixed in W seen from a camera moving with V = (v, w) in C moves in C as
dp/dt = -v - w x p. With x = X/Z, dx/dt = (dX/dt - x dZ/dt)/Z; expanding
dX/dt = -v_x - w_y Z + w_z Y and dZ/dt = -v_z - w_x Y + w_y X gives::

    L = [[-1/Z,  0,   x/Z,  x y,     -(1 + x^2),  y],
         [ 0,   -1/Z, y/Z,  1 + y^2, -x y,       -x]]        (2 x 6 per point)

(tests check it against finite differences of the projection under a small camera twist).

Control (ViSP's vpServo, EYEINHAND_CAMERA, constant gain): V = -lam pinv(L_e) E with L_e the
interaction matrix at the current features and depths (``current``), at the desired ones
(``desired``, computed once), or the mean of the two matrices (``mean``) (ViSP's CURRENT,
DESIRED, MEAN). The camera integrates V over one sampling period dt with the exponential map,
X_WC <- X_WC exp(V dt) (ViSP's vpSimulatorCamera with vpExponentialMap::direct).

The paper's form: one period moves the camera by the twist V dt = -(lam dt) pinv(L) E, the
paper's eq. 2 with J = L, P the camera's pose and the gain lam dt (0.02 for ViSP's lam = 0.5,
dt = 0.04 s): at a fixed point the error contracts by 1 - lam dt per step along the observed
directions and not at all along the null space of L (2 n < 6 or a degenerate set of points).

All functions take one pose (no batch) and work on float and AutoDiffXd (object) arrays; the
small-angle branches decide on values, with ViSP's thresholds.
"""

from dataclasses import dataclass

import numpy as np

from partial_servo.maths.frames import points_in_camera_frame, pose_to_vector, vector_to_pose
from partial_servo.maths.jacobians import DEFAULT_RANK_TOLERANCE, controller_step, numerical_rank
from partial_servo.maths.scalar import values_of
from partial_servo.maths.tasks import Task

# ViSP's choices of the interaction matrix (vpServo::CURRENT, DESIRED, MEAN).
INTERACTIONS = ("current", "desired", "mean")

# The pose vector's entries (ViSP's vpPoseVector of cMo).
POSE_LABELS = ("tx", "ty", "tz", "tux", "tuy", "tuz")
# The camera velocity's entries, visual servoing's order [linear; angular].
VELOCITY_LABELS = ("vx", "vy", "vz", "wx", "wy", "wz")
TWIST_SIZE = 6

# ViSP's small-angle thresholds (vpMath::sinc, mcosc, msinc) and the theta = pi branch of
# vpThetaUVector: below them the series' first terms replace the ratios.
ANGLE_MIN_SINC = 1.0e-8
ANGLE_MIN_MCOSC = 2.5e-4
NEAR_PI = 1.0e-4
# A point closer to the camera plane than this [m] is behind the camera (features undefined).
MIN_DEPTH = 1.0e-6


# ---------------------------------------------------------------------------------------------
# Rotations and poses.


def skew(w):
    """(3,) -> (3, 3) cross-product matrix: ``skew(a) @ b == a x b``."""
    zero = 0.0 * w[0]
    return np.array([[zero, -w[2], w[1]], [w[2], zero, -w[0]], [-w[1], w[0], zero]])


def _rotation_ratios(theta_squared):
    """(cos theta, sin(theta)/theta, (1 - cos theta)/theta^2, (1 - sin(theta)/theta)/theta^2)
    of theta = sqrt(theta_squared), with ViSP's small-angle values (no sqrt of 0 on AutoDiff)."""
    theta_value = float(np.sqrt(values_of(theta_squared)))
    if theta_value < ANGLE_MIN_SINC:
        return (
            1.0 - theta_squared / 2.0,
            1.0 + 0.0 * theta_squared,
            0.5 + 0.0 * theta_squared,
            1.0 / 6.0 + 0.0 * theta_squared,
        )
    theta = np.sqrt(theta_squared)
    sine, cosine = np.sin(theta), np.cos(theta)
    sinc = sine / theta
    if theta_value < ANGLE_MIN_MCOSC:
        return cosine, sinc, 0.5 + 0.0 * theta_squared, 1.0 / 6.0 + 0.0 * theta_squared
    return cosine, sinc, (1.0 - cosine) / theta_squared, (1.0 - sinc) / theta_squared


def rotation_from_theta_u(theta_u):
    """Rodrigues' formula: R = cos(theta) I + sinc(theta) [theta u]x + mcosc(theta) (theta u)(theta u)^T.

    Args:
        theta_u: (3,) rotation vector [rad] (axis u times angle theta).

    Returns:
        (3, 3) rotation matrix (ViSP's vpRotationMatrix(vpThetaUVector)).
    """
    theta_u = np.asarray(theta_u)
    cosine, sinc, mcosc, _ = _rotation_ratios(theta_u @ theta_u)
    return cosine * np.eye(3) + sinc * skew(theta_u) + mcosc * np.outer(theta_u, theta_u)


def theta_u_from_rotation(R):
    """The rotation vector theta u (3,) of a rotation matrix R (3, 3), theta in [0, pi].

    The general case reads the axis from the antisymmetric part, R - R^T = 2 sin(theta) [u]x;
    near theta = pi (1 + cos theta <= NEAR_PI) from the symmetric part,
    (R + R^T)/2 - cos(theta) I = (1 - cos theta) u u^T, signed by the antisymmetric part.
    """
    R = np.asarray(R)
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    cosine = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    sine_squared = 0.25 * (vee @ vee)
    if float(np.sqrt(values_of(sine_squared))) < ANGLE_MIN_SINC and float(values_of(cosine)) > 0.0:
        return 0.5 * vee  # theta ~ 0: sinc = 1
    sine = np.sqrt(sine_squared)
    theta = np.arctan2(sine, cosine)
    if float(values_of(1.0 + cosine)) > NEAR_PI:
        return vee * (theta / (2.0 * sine))
    outer = (0.5 * (R + R.T) - cosine * np.eye(3)) / (1.0 - cosine)
    column = int(np.argmax(np.diag(values_of(outer))))
    axis = outer[:, column] / np.sqrt(outer[column, column])
    if float(values_of(axis @ vee)) < 0.0:
        axis = -axis
    return theta * axis


def pose_from_vector(q):
    """ViSP's pose vector q = (t [m], theta u [rad]) (6,) -> (R (3, 3), p (3,))."""
    q = np.asarray(q)
    return rotation_from_theta_u(q[3:6]), q[0:3]


def vector_from_pose(R, p):
    """(R, p) -> the pose vector (t, theta u) (6,)."""
    return np.concatenate([np.asarray(p), theta_u_from_rotation(R)])


def inverse_pose(R, p):
    """X^-1 of X = (R, p): (R^T, -R^T p)."""
    return R.T, -(R.T @ p)


def compose_poses(R_AB, p_AB, R_BC, p_BC):
    """X_AC = X_AB X_BC: (R_AB R_BC, R_AB p_BC + p_AB)."""
    return R_AB @ R_BC, R_AB @ p_BC + p_AB


def pose_angle(R):
    """The angle [rad] of a rotation matrix, in [0, pi]."""
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return np.arctan2(0.5 * np.linalg.norm(vee), 0.5 * (np.trace(R) - 1.0))


# ---------------------------------------------------------------------------------------------
# The free-flying camera.


def twist_exponential(twist):
    """exp of the twist xi = (v, w) [linear; angular] (6,) as a pose (R, p) (SE(3) exponential).

    R = exp([w]x) (Rodrigues) and p = V(w) v with
    V = sinc(theta) I + msinc(theta) w w^T + mcosc(theta) [w]x, theta = |w|, msinc = (1 - sinc) / theta^2
    (ViSP's vpExponentialMap::direct, the closed form of the series sum_k [xi]^k / k!).
    """
    twist = np.asarray(twist)
    v, w = twist[0:3], twist[3:6]
    cosine, sinc, mcosc, msinc = _rotation_ratios(w @ w)
    R = cosine * np.eye(3) + sinc * skew(w) + mcosc * np.outer(w, w)
    V = sinc * np.eye(3) + msinc * np.outer(w, w) + mcosc * skew(w)
    return R, V @ v


def integrate_camera(X_WC, velocity, dt):
    """One sampling period of the free-flying camera: X_WC <- X_WC exp(V dt).

    Args:
        X_WC: (12,) camera pose, row-major [R_WC | p_WC] (:mod:`partial_servo.maths.frames`).
        velocity: (6,) V = (v, w) of the camera in C, [linear; angular] [m/s, rad/s].
        dt: sampling period [s].

    Returns:
        (12,) the pose after the period.
    """
    R_WC, p_WC = vector_to_pose(X_WC)
    R_step, p_step = twist_exponential(np.asarray(velocity) * dt)
    return pose_to_vector(*compose_poses(R_WC, p_WC, R_step, p_step))


def camera_pose_vector(X_CO_vector):
    """(6,) ViSP pose vector (cMo) -> (12,) X_WC with W = O (X_WC = X_CO^-1)."""
    return pose_to_vector(*inverse_pose(*pose_from_vector(X_CO_vector)))


def object_pose_vector(X_WC):
    """(12,) X_WC with W = O -> (6,) ViSP pose vector of cMo = X_CO = X_WC^-1."""
    return vector_from_pose(*inverse_pose(*vector_to_pose(X_WC)))


def drake_spatial_velocity(velocity):
    """Visual servoing's (v, w) [linear; angular] (6,) -> Drake's SpatialVelocity order [w; v]."""
    velocity = np.asarray(velocity)
    return np.concatenate([velocity[3:6], velocity[0:3]])


# ---------------------------------------------------------------------------------------------
# Point features.


def project_points(X_WC, p_WP):
    """Features and depths of points seen from the camera.

    Args:
        X_WC: (12,) camera pose; p_WP: (n, 3) points in W [m].

    Returns:
        (s (2n,) = (x_1, y_1, ..., x_n, y_n), Z (n,) [m], valid: every Z > MIN_DEPTH). Where not
        valid, s and Z are zero (no division by a zero depth).
    """
    p_CP = points_in_camera_frame(np.asarray(p_WP), X_WC)
    Z = p_CP[:, 2]
    valid = bool(np.all(values_of(Z) > MIN_DEPTH))
    if not valid:
        return 0.0 * p_CP[:, 0:2].reshape(-1), 0.0 * Z, False
    s = (p_CP[:, 0:2] / Z[:, None]).reshape(-1)
    return s, Z, True


def point_interaction_matrix(s, Z):
    """The interaction matrix L (2n, 6) of point features s (2n,) at depths Z (n,) [m]:
    ds/dt = L V, V = (v, w) of the camera in C (module docstring; Chaumette & Hutchinson eq. 11)."""
    s, Z = np.asarray(s), np.asarray(Z)
    rows = []
    for i in range(Z.shape[0]):
        x, y, inverse_depth = s[2 * i], s[2 * i + 1], 1.0 / Z[i]
        zero = 0.0 * x
        rows.append([-inverse_depth, zero, x * inverse_depth, x * y, -(1.0 + x * x), y])
        rows.append([zero, -inverse_depth, y * inverse_depth, 1.0 + y * y, -x * y, -x])
    return np.array(rows)


def interaction_matrix(choice, s, Z, s_star, Z_star):
    """L_e of ViSP's choice: ``current`` L(s, Z), ``desired`` L(s*, Z*), ``mean`` their mean."""
    if choice == "current":
        return point_interaction_matrix(s, Z)
    if choice == "desired":
        return point_interaction_matrix(s_star, Z_star)
    if choice == "mean":
        return 0.5 * (point_interaction_matrix(s, Z) + point_interaction_matrix(s_star, Z_star))
    raise ValueError(f"unknown interaction {choice!r}; expected one of {', '.join(INTERACTIONS)}")


def camera_velocity(L, E, lam, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """V = -lam pinv(L) E [m/s, rad/s] (paper eq. 2 with J = L; ViSP's vpServo::computeControlLaw)."""
    return controller_step(L, E, lam, rank_tolerance)


def pixel_coordinates(s, f, principal_point):
    """(n, 2) pixel coordinates (u, v) = (u0 + f x, v0 + f y) of features s (2n,) [px]."""
    s = np.asarray(s, dtype=float).reshape(-1, 2)
    return np.asarray(principal_point, dtype=float) + f * s


def null_space(L, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """Orthonormal basis (6, 6 - rank) of L's null space: the camera twists that leave every
    feature still (to first order), with the singular-value cut-off rank_tolerance sigma_max."""
    L = np.asarray(L, dtype=float)
    rank = numerical_rank(L, rank_tolerance)
    _, _, Vt = np.linalg.svd(L)
    return Vt[rank:].T


def line_of_sight_twists(p_CP):
    """The twists under which each point slides along its own line of sight (so its image stays
    still): -v - w x p_i = a_i p_i for some a_i. Their (v, w) parts span L's null space whatever
    the depths; for two points, a 2-D space holding the rotation about the line through them,
    (v, w) = (-w x p_1, w) with w along p_2 - p_1 (both points fixed in C).

    Args:
        p_CP: (n, 3) points in C.

    Returns:
        (6, k) orthonormal basis of the (v, w) of the solutions (k = 6 - rank).
    """
    p_CP = np.asarray(p_CP, dtype=float)
    n = p_CP.shape[0]
    # Unknowns (v, w, a_1..a_n): -v - w x p_i - a_i p_i = 0, i.e. -v + [p_i]x w - a_i p_i = 0.
    A = np.zeros((3 * n, 6 + n))
    for i, p in enumerate(p_CP):
        A[3 * i : 3 * i + 3, 0:3] = -np.eye(3)
        A[3 * i : 3 * i + 3, 3:6] = skew(p)
        A[3 * i : 3 * i + 3, 6 + i] = -p
    _, sigma, Vt = np.linalg.svd(A)
    rank = int(np.sum(sigma > DEFAULT_RANK_TOLERANCE * sigma[0]))
    twists = Vt[rank:, 0:6].T
    # Orthonormalise the (v, w) parts.
    U, singular, _ = np.linalg.svd(twists, full_matrices=False)
    return U[:, singular > DEFAULT_RANK_TOLERANCE * max(singular.max(initial=0.0), 1e-300)]


def camera_pose_error(X_CO_vector, X_DO_vector):
    """Error of the camera's pose from the desired one: (|p_DC| [m], angle of R_DC [rad]) of
    X_DC = X_DO X_CO^-1, the current camera in the desired camera's frame.

    Args:
        X_CO_vector, X_DO_vector: (6,) pose vectors of cMo and cdMo.
    """
    R_DC, p_DC = compose_poses(*pose_from_vector(X_DO_vector), *inverse_pose(*pose_from_vector(X_CO_vector)))
    return float(np.linalg.norm(p_DC)), float(pose_angle(R_DC))


def camera_centre(X_CO_vector):
    """(3,) the camera's centre in O, p_OC = -R_CO^T p_CO [m]."""
    R_CO, p_CO = pose_from_vector(X_CO_vector)
    return inverse_pose(R_CO, p_CO)[1]


# ---------------------------------------------------------------------------------------------
# The task's sizes, and the numpy twin of the loop.


def _interaction_is_an_input(theta, k):
    raise TypeError(
        "the point-feature task's interaction matrix depends on the features and depths, "
        "not on a camera angle: it is the measurement's output (PointFeatureMeasurement.jacobian)"
    )


@dataclass(frozen=True)
class PointFeatureTask(Task):
    """The sizes of n point features: pose q = ViSP's pose vector of cMo (6), E = s - s* (2n).
    ``rank`` is the generic rank of L, min(2n, 6); the weak-perspective Jacobian of the paper's
    tasks does not exist here (the interaction matrix is an input of the controller)."""

    @property
    def rank(self):
        return min(self.error_size, TWIST_SIZE)

    @property
    def point_count(self):
        return self.error_size // 2


def point_feature_task(point_count):
    """The :class:`PointFeatureTask` of ``point_count`` points."""
    labels = tuple(f"{axis}{i + 1}" for i in range(point_count) for axis in ("x", "y"))
    return PointFeatureTask(
        name=f"ibvs_{point_count}_points",
        pose_size=TWIST_SIZE,
        error_size=2 * point_count,
        noise_size=2 * point_count,
        subtasks=(),
        pose_labels=POSE_LABELS,
        error_labels=labels,
        position_size=3,
        jacobian=_interaction_is_an_input,
    )


def servo_loop(p_WP, X_CO0, X_DO, lam, dt, interaction, eps, max_steps, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """The IBVS loop in plain numpy (the diagram's twin, the same maths functions):

        s_j, Z_j = project(X_WC_j);  E_j = s_j - s*;  L_j = L_e(s_j, Z_j, s*, Z*)
        V_j = -lam pinv(L_j) E_j;    X_WC_{j+1} = X_WC_j exp(V_j dt)

    until |E_j| < eps (that step's V_j is still computed, not applied) or max_steps moves.

    Args:
        p_WP: (n, 3) object points (W = O) [m]; X_CO0, X_DO: (6,) pose vectors of cMo at the
            start and at the goal; lam: gain [1/s]; dt: sampling period [s]; interaction: one
            of INTERACTIONS; eps: the tolerance on |E|; max_steps: the most moves.

    Returns:
        dict of per-step arrays (rows 0..steps): ``X_WC`` (., 12), ``features`` (., 2n),
        ``depth`` (., n), ``image_error`` (., 2n), ``velocity`` (., 6), ``jacobian`` (., 2n, 6);
        and ``steps`` (the index of the first row under eps, or max_steps) and ``converged``.
    """
    p_WP = np.asarray(p_WP, dtype=float)
    s_star, Z_star, _ = project_points(camera_pose_vector(X_DO), p_WP)
    X_WC = camera_pose_vector(X_CO0)
    rows = {key: [] for key in ("X_WC", "features", "depth", "image_error", "velocity", "jacobian")}
    converged = False
    for j in range(max_steps + 1):
        s, Z, valid = project_points(X_WC, p_WP)
        if not valid:
            raise ValueError(f"a point is behind the camera at step {j}")
        E = s - s_star
        L = interaction_matrix(interaction, s, Z, s_star, Z_star)
        V = camera_velocity(L, E, lam, rank_tolerance)
        for key, value in (
            ("X_WC", X_WC),
            ("features", s),
            ("depth", Z),
            ("image_error", E),
            ("velocity", V),
            ("jacobian", L),
        ):
            rows[key].append(value)
        if np.linalg.norm(E) < eps:
            converged = True
            break
        if j < max_steps:
            X_WC = integrate_camera(X_WC, V, dt)
    result = {key: np.array(value) for key, value in rows.items()}
    result["steps"] = j
    result["converged"] = converged
    return result


__all__ = [
    "INTERACTIONS",
    "POSE_LABELS",
    "TWIST_SIZE",
    "VELOCITY_LABELS",
    "PointFeatureTask",
    "camera_centre",
    "camera_pose_error",
    "camera_pose_vector",
    "camera_velocity",
    "compose_poses",
    "drake_spatial_velocity",
    "integrate_camera",
    "interaction_matrix",
    "inverse_pose",
    "line_of_sight_twists",
    "null_space",
    "object_pose_vector",
    "pixel_coordinates",
    "point_feature_task",
    "point_interaction_matrix",
    "pose_angle",
    "pose_from_vector",
    "project_points",
    "rotation_from_theta_u",
    "servo_loop",
    "skew",
    "theta_u_from_rotation",
    "twist_exponential",
    "vector_from_pose",
]
