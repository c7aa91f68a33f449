"""Multi-view estimation of the full pose error, with online calibration, and the choice of the
next view: the "reconstruction based method" and "optimal camera motion" that the paper's
conclusion names as the next steps. Pure, batched numpy (a leading batch axis N everywhere).

The estimated state is x = (P (p), rho, phi): the pose error P (paper notation) and the
calibration, r = r_hat exp(rho), f = f_hat exp(phi), where r_hat, f_hat are the controller's
beliefs; log-parameters keep both positive. The measurement model is the task's own projection
(:mod:`partial_servo.maths.projection`) with the estimated r and f, perspective by default:

    E_j = h(x_j; theta_j) + v_j,    v_j ~ N(0, R_j)
    x_{j+1} = x_j + (dP_j, 0, 0) + w_j,   w_j ~ N(0, Q_j),   Q_j = diag((a |dP_j| + b)^2, 0, 0)

R_j = sigma^2 G G^T, G = dh/dv the derivative of the image error with respect to iid pixel noise
v of the believed sigma on the moving object's image points (so the correlation between ix and
the slope of eq. 7, which share the rod's lower endpoint, is in it). Each image is fused by an
iterated extended Kalman filter (Gauss-Newton on the prior and the image: the first images are
far from the prior's mean, where one linearisation is poor), whose steps are halved back when
they leave the region where the image is defined. H = dh/dx and G are, on floats, the closed
forms of :mod:`partial_servo.maths.measurement_derivatives` where the task has them (the rod and
point tasks, the robot cell's alignment model), else automatic derivatives (AutoDiffXd) of the
same projection code; on AutoDiffXd (Drake's linearisation of the diagram) always the latter
(:func:`linearize_measurement`). On floats Gauss-Newton stops early once no iterate moves by
more than GAUSS_NEWTON_TOLERANCE (the remaining iterations would move it by round-off).

Consistency: the innovation nu = E - h(x^-) is tested against chi^2_m at the configured
probability with S = H Sigma^- H^T + R, on every image. An image that disagrees (a move that did
not happen as commanded, a bump) inflates the prior covariance by d^2 / gate (at most 100, and
P's covariance never beyond 10 times the prior's) before the update, so the image is believed
over the stale prior instead of corrupting it; the step is flagged ``consistent = False`` and the
estimating controller falls back to the paper's law.

Next view (:func:`choose_camera_step`): a full camera step either way, the one whose predicted
posterior covariance of P, in units of the stop tolerances, has the smallest largest eigenvalue
(the least-known direction after the next view is known best); ties go on in the last direction.
The camera always turns by camera.step, so two consecutive views always span the pose space
(Theorem 1 with blocks of two) whatever the estimator does. The choice depends on the estimate
and its covariance, so noise can still reverse it; it does not depend on the sign of a noisy
image difference, which is what makes ``paper`` and ``time_sharing`` chatter.
"""

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.math import inv

from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.maths.scalar import is_autodiff, values_of

# chi^2 quantiles for m = 1, 2, 3 degrees of freedom at the probabilities we offer.
CHI2 = {0.99: (6.635, 9.210, 11.345), 0.999: (10.828, 13.816, 16.266), 0.9999: (15.137, 18.421, 21.108)}
# The estimator believes the calibration to within a factor e^CALIBRATION_LIMIT (2) of its
# belief: rho and phi are kept in [-log 2, log 2] (a diverging estimate cannot overflow exp).
CALIBRATION_LIMIT = float(np.log(2.0))
# An inconsistent image inflates the prior by d^2 / gate, at most by this factor; and the
# covariance of P never grows beyond this many times the prior's (inflations do not compound).
MAX_INFLATION = 100.0
MAX_PRIOR_MULTIPLE = 10.0
# A floor on each image error's variance (a derivative of exactly zero must not make S singular).
MIN_VARIANCE = 1e-12
# Gauss-Newton halves a step that leaves the measurable region at most this many times.
BACKTRACKS = 8
# On floats, a sample's Gauss-Newton iterations stop once its iterate moved by at most this much
# in every entry (m, slopes, log r, log f): the iterations left would move it by round-off.
GAUSS_NEWTON_TOLERANCE = 1e-12
# The closed-form measurement derivatives on floats (:func:`linearize_measurement`); False runs
# the AutoDiffXd route on floats as well (tests and bench/bench_estimator.py compare the two).
CLOSED_FORM = True

# Every function below works on float arrays (batched: a leading axis N) and on AutoDiffXd
# object arrays (a batch of one, for Drake's linearisation of the diagram); the discrete
# decisions (validity, the innovation gate, confidence, the next view) are made on values.


def _solve(A, B):
    """A^-1 B for batches (N, k, k) and (N, k, l): numpy on floats (one image row, k = 1: a
    division), pydrake.math.inv on AutoDiffXd."""
    if is_autodiff(A) or is_autodiff(B):
        return np.stack([inv(np.asarray(A[i], dtype=object)) @ B[i] for i in range(len(A))])
    if A.shape[-1] == 1:  # a division; 0 where A is singular (the pseudo-inverse's answer)
        return np.divide(B, A, out=np.zeros(np.broadcast_shapes(A.shape, B.shape)), where=A != 0.0)
    try:
        return np.linalg.solve(A, B)
    except np.linalg.LinAlgError:  # a singular entry: its least-squares solution
        return np.linalg.pinv(A) @ B


def _finite(a):
    """(N,) whether every entry of each batch element is finite."""
    values = values_of(a)
    return np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1)


def _bound_calibration(model, x):
    """x with rho and phi kept within +-CALIBRATION_LIMIT (on values; works on AutoDiffXd)."""
    p = model.pose_size
    x = x.copy()
    if x.dtype != object:  # the same bound, without the AutoDiffXd-safe where
        x[:, p:] = np.minimum(np.maximum(x[:, p:], -CALIBRATION_LIMIT), CALIBRATION_LIMIT)
        return x
    values = values_of(x[:, p:])
    x[:, p:] = np.where(np.abs(values) > CALIBRATION_LIMIT, np.sign(values) * CALIBRATION_LIMIT, x[:, p:])
    return x


def _matvec(M, v):
    """(N, i, j) @ (N, j) -> (N, i)."""
    return (M @ v[:, :, None])[:, :, 0]


@dataclass(frozen=True)
class EstimatorModel:
    """What the estimator believes.

    Args:
        measure: the measurement function ``(P (N, p), X_WC (N, 12), camera, noise) -> (E (N, m),
            valid (N,))`` of the pose error P (``camera``: ``f`` [px], ``measurement``);
            :class:`PoseErrorMeasurement` of a task's ``image_error``.
        pose_size, error_size, noise_size: p, m and the pixel-noise entries of one image;
        position_size: the leading entries of P that are a position [m] (the rest slopes).
        model: the projection of the estimator's measurement model, "perspective" or "weak".
        r_hat, f_hat: the believed camera radius [m] and focal length [px] (the prior means).
        pixel_noise: believed image noise sigma [px] (> 0).
        prior_std: (p,) prior standard deviation of each component of P.
        calibration_std: prior sigma of rho and phi (relative errors of r and f).
        move_noise: (a, b): a move dP is executed to within a |dP| + b per component.
        gate: the chi^2 probability of the consistency test (0.99, 0.999 or 0.9999).
        iterations: Gauss-Newton iterations of each update.
    """

    measure: object
    pose_size: int
    error_size: int
    noise_size: int
    position_size: int
    model: str
    r_hat: float
    f_hat: float
    pixel_noise: float
    prior_std: tuple
    calibration_std: float
    move_noise: tuple
    gate: float = 0.999
    iterations: int = 5

    @property
    def size(self):
        return self.pose_size + 2


@dataclass(frozen=True)
class PoseErrorMeasurement:
    """The measurement function of :class:`EstimatorModel` from a task's ``image_error`` of the
    absolute pose: ``image_error(goal + P, X_WC, camera, noise)``. ``task``: anything with
    ``goal_pose()`` and ``image_error(q, X_WC, camera, noise)``."""

    task: object

    def __call__(self, P, X_WC, camera, noise=None):
        return self.task.image_error(self.task.goal_pose() + P, X_WC, camera, noise)


def initial_belief(model, count):
    """(x (N, n), Sigma (N, n, n)): P = 0 (the goal), the believed calibration, the prior."""
    x = np.zeros((count, model.size))
    variances = np.concatenate([np.square(model.prior_std), [model.calibration_std**2] * 2])
    return x, np.broadcast_to(np.diag(variances), (count, model.size, model.size)).copy()


def predict_measurement(model, x, theta, noise=None):
    """(E (N, m), valid (N,)): the image error the state x (N, n) would give at theta (N,), with
    pixel noise (N, noise_size) on the moving object's image points if given."""
    x = np.atleast_2d(x)
    p = model.pose_size
    r = model.r_hat * np.exp(x[:, p])
    f = model.f_hat * np.exp(x[:, p + 1])
    X_WC = camera_pose_in_world(np.asarray(theta), r)
    camera = SimpleNamespace(f=f[:, None], measurement=model.model)
    return model.measure(x[:, :p], X_WC, camera, noise)


def closed_form_measurement(model):
    """The closed form of the model's measurement and its derivatives, ``(x, theta, r_hat,
    f_hat, model, gram=False) -> (h, H, G, valid[, G G^T])``
    (:mod:`partial_servo.maths.measurement_derivatives`), from its task's
    ``linearized_image_error()``; None for a measurement without one (a user's)."""
    measure = model.measure
    if not CLOSED_FORM or type(measure) is not PoseErrorMeasurement:
        return None
    form = getattr(measure.task, "linearized_image_error", None)
    return None if form is None else form()


_VARIANCE_FLOORS = {}


def _image_covariance(model, G, gram=None):
    """R = sigma^2 G G^T + MIN_VARIANCE I (N, m, m) of G (N, m, k), or of ``gram`` = G G^T."""
    m = G.shape[1]
    floor = _VARIANCE_FLOORS.get(m)
    if floor is None:
        floor = _VARIANCE_FLOORS[m] = MIN_VARIANCE * np.eye(m)
    return (G @ G.transpose(0, 2, 1) if gram is None else gram) * model.pixel_noise**2 + floor


def linearize_measurement(model, x, theta):
    """(h (N, m), H (N, m, n), R (N, m, m), valid (N,)) of the image at theta for the state x.

    H = dh/dx and G = dh/dv, v the pixel noise on the moving object's image points (the rod's two
    endpoints, the point); R = sigma^2 G G^T is then the image error's covariance for iid noise
    of the believed sigma on every image coordinate, correlations included (the lower endpoint's
    noise moves both ix and the slope of eq. 7). On floats, with a task that has them
    (:func:`closed_form_measurement`), h, H and G are the closed forms of
    :mod:`partial_servo.maths.measurement_derivatives`; otherwise H and G are the automatic
    derivatives (pydrake's AutoDiffXd) of the same projection code, taken together, equal to the
    closed forms to round-off (``tests/test_estimating_fast.py``).

    When x itself is AutoDiffXd (Drake's linearisation of a diagram that holds the estimator), h
    carries x's derivatives and H, R are evaluated at the values and held constant: at the
    linearisation's operating point the innovation is zero, so their derivatives do not enter
    the mean's linearisation (only the covariance's, which the mean does not depend on there).
    """
    if not (isinstance(x, np.ndarray) and x.ndim == 2):
        x = np.atleast_2d(x)
    count, n = x.shape
    if x.dtype != object:
        closed_form = closed_form_measurement(model)
        if closed_form is not None:
            theta = np.asarray(theta, dtype=float)
            if theta.shape != (count,):
                theta = np.broadcast_to(theta, (count,))
            h, H, G, valid, gram = closed_form(x, theta, model.r_hat, model.f_hat, model.model, gram=True)
            return h, H, _image_covariance(model, G, gram), valid
    m, k = model.error_size, model.noise_size
    theta = np.broadcast_to(np.asarray(theta), (count,))
    values, angles = values_of(x), values_of(theta)
    H, G = np.zeros((count, m, n)), np.zeros((count, m, k))
    for i in range(count):
        seeded = InitializeAutoDiff(np.concatenate([values[i], np.zeros(k)]))[:, 0]
        E, valid = predict_measurement(model, seeded[None, :n], angles[i : i + 1], seeded[None, n:])
        if valid[0]:
            gradient = ExtractGradient(E[0])
            H[i], G[i] = gradient[:, :n], gradient[:, n:]
    h, valid = predict_measurement(model, x, theta)
    return h, H, _image_covariance(model, G), np.asarray(valid)


def _gauss_newton(model, x_prior, sigma, E, theta, fused, linearization):
    """The iterations of :func:`update`: (x (N, n), (h, H, R, ok) the linearisation at x).

    Gauss-Newton on the prior (x_prior, sigma) and the image E, from x = x_prior whose
    ``linearization`` is given; for ``model.iterations`` iterations (:func:`_gauss_newton_step`)::

        x <- x_prior + Sigma H^T S^-1 (E - h(x) - H (x_prior - x)),   S = H Sigma H^T + R

    at (h, H, R) linearised at the last x. A step into the region where the image is undefined
    (a point behind the camera, a rod horizontal in the image) is halved back towards the last
    iterate, at most BACKTRACKS times; a sample that is not fused, not measurable at x, or
    whose step stays undefined keeps its x. The linearisation that checks a step is the next
    iteration's, and after the last one it is the posterior's (so each iterate is linearised
    once). On floats a sample stops once its iterate moved by at most GAUSS_NEWTON_TOLERANCE in
    every entry, or did not move (it would not move again); on AutoDiffXd every iteration runs.
    A batch of one on floats keeps this bookkeeping in Python bools (:func:`_gauss_newton_one`).
    """
    floats = x_prior.dtype != object and sigma.dtype != object and E.dtype != object
    if floats and x_prior.shape[0] == 1:
        return _gauss_newton_one(model, x_prior, sigma, E, theta, bool(fused[0]), linearization)
    h, H, R, ok = linearization
    x = x_prior
    settled = ~(fused & ok)
    for _ in range(model.iterations):
        if floats and settled.all():
            break
        step = _gauss_newton_step(model, x_prior, sigma, E, x, h, H, R)
        at_step = linearize_measurement(model, step, theta)
        good = at_step[3] & _finite(step)
        for _ in range(BACKTRACKS):
            if (good | settled).all():
                break
            step = np.where(good[:, None], step, 0.5 * (step + x))
            at_step = linearize_measurement(model, step, theta)
            good = at_step[3] & _finite(step)
        moved = good & ~settled
        if moved.all():
            x_next, (h, H, R, ok) = step, at_step
        else:
            x_next = np.where(moved[:, None], step, x)
            h = np.where(moved[:, None], at_step[0], h)
            H = np.where(moved[:, None, None], at_step[1], H)
            R = np.where(moved[:, None, None], at_step[2], R)
            ok = np.where(moved, at_step[3], ok)
        if floats:
            settled = ~moved | (np.abs(x_next - x).max(axis=1) <= GAUSS_NEWTON_TOLERANCE)
        x = x_next
    return x, (h, H, R, ok)


def _gauss_newton_one(model, x_prior, sigma, E, theta, fused, linearization):
    """:func:`_gauss_newton` of a batch of one on floats, its bookkeeping in Python bools."""
    h, H, R, ok = linearization
    x = x_prior
    if not (fused and ok[0]):
        return x, linearization
    for _ in range(model.iterations):
        step = _gauss_newton_step(model, x_prior, sigma, E, x, h, H, R)
        at_step = linearize_measurement(model, step, theta)
        good = at_step[3][0] and np.isfinite(step).all()
        for _ in range(BACKTRACKS):
            if good:
                break
            step = 0.5 * (step + x)
            at_step = linearize_measurement(model, step, theta)
            good = at_step[3][0] and np.isfinite(step).all()
        if not good:
            break  # the step stays undefined: x stands, and would again
        moved = float(np.abs(step - x).max())
        x, (h, H, R, ok) = step, at_step
        if moved <= GAUSS_NEWTON_TOLERANCE:
            break
    return x, (h, H, R, ok)


def _gauss_newton_step(model, x_prior, sigma, E, x, h, H, R):
    """(N, n) x_prior + K (E - h - H (x_prior - x)), K = Sigma H^T S^-1, S = H Sigma H^T + R,
    as (H Sigma)^T (S^-1 residual) (one right-hand side), rho and phi bounded."""
    HS = H @ sigma
    residual = (E - h - _matvec(H, x_prior - x))[:, :, None]
    weights = _solve(HS @ H.transpose(0, 2, 1) + R, residual)
    return _bound_calibration(model, x_prior + (HS.transpose(0, 2, 1) @ weights)[:, :, 0])


def update(model, x_prior, sigma_prior, E, theta, valid):
    """Fuse one image: the iterated EKF update with the consistency test.

    Args:
        x_prior (N, n), sigma_prior (N, n, n): the prior of this image; E (N, m) the image
        error; theta (N,) its camera angle; valid (N,) whether it was measured.

    Returns:
        dict: ``x`` (N, n) and ``sigma`` (N, n, n) the posterior (the prior where the image was
        not measured or its prediction undefined), ``d2`` (N,) the innovation's squared
        Mahalanobis distance (0 where the image was not measured), ``consistent`` (N,) bool, ``fused`` (N,) bool.
    """
    E = np.atleast_2d(np.asarray(E))
    count, m = E.shape
    n = model.size
    theta = np.broadcast_to(np.asarray(theta), (count,))
    h0, H0, R0, predictable = linearize_measurement(model, x_prior, theta)
    fused = np.asarray(valid, dtype=bool) & predictable
    S0 = H0 @ sigma_prior @ np.swapaxes(H0, 1, 2) + R0
    nu = E - h0
    d2 = values_of(np.sum(nu * _solve(S0, nu[:, :, None])[:, :, 0], axis=1))
    gate = CHI2[model.gate][m - 1]
    inconsistent = fused & (d2 > gate)
    inflation = np.where(inconsistent, np.minimum(d2 / gate, MAX_INFLATION), 1.0)
    sigma = bound_covariance(model, sigma_prior * inflation[:, None, None])
    # The first iterate is the prior, linearised above; the last one comes with its linearisation.
    x, (h, H, R, ok) = _gauss_newton(model, x_prior, sigma, E, theta, fused, (h0, H0, R0, predictable))
    K = np.swapaxes(_solve(H @ sigma @ np.swapaxes(H, 1, 2) + R, H @ sigma), 1, 2)
    I_KH = np.eye(n) - K @ H
    posterior = I_KH @ sigma @ np.swapaxes(I_KH, 1, 2) + K @ R @ np.swapaxes(K, 1, 2)  # Joseph form
    use = fused & ok & _finite(x) & _finite(posterior)
    # Where the image cannot be used the prior stands, inflated if the image disagreed with it.
    return {
        "x": np.where(use[:, None], x, x_prior),
        "sigma": np.where(use[:, None, None], 0.5 * (posterior + np.swapaxes(posterior, 1, 2)), sigma),
        "d2": np.where(fused, d2, 0.0),
        "consistent": ~inconsistent,
        "fused": use,
    }


def bound_covariance(model, sigma):
    """sigma, scaled down where the trace of its P block exceeds MAX_PRIOR_MULTIPLE times the
    prior's (a uniform scale keeps it positive definite)."""
    p = model.pose_size
    prior = tuple(model.prior_std)
    limit = _PRIOR_TRACES.get(prior)
    if limit is None:
        limit = _PRIOR_TRACES[prior] = MAX_PRIOR_MULTIPLE * float(np.sum(np.square(prior)))
    trace = np.trace(values_of(sigma)[:, :p, :p], axis1=1, axis2=2)
    if not (trace > limit).any():  # the common case, without the scale's arithmetic
        return sigma * 1.0
    scale = np.where(trace > limit, limit / np.maximum(trace, 1e-300), 1.0)
    return sigma * scale[:, None, None]


# MAX_PRIOR_MULTIPLE times the prior's trace of P, by prior_std.
_PRIOR_TRACES = {}


def predict(model, x, sigma, move):
    """The prior of the next image after the commanded move dP (N, p) (process noise Q)."""
    move = np.atleast_2d(np.asarray(move))
    p = model.pose_size
    x_next = x.copy()
    x_next[:, :p] = x[:, :p] + move
    a, b = model.move_noise
    # |dP| on values: the process noise is a model of the execution, not differentiated.
    q = np.zeros(x.shape)
    q[:, :p] = np.square(a * np.abs(values_of(move)) + b)
    return x_next, bound_covariance(model, sigma + q[:, :, None] * np.eye(model.size))


def tolerance_weights(model, stop):
    """(p,) weights that put P in units of the stop tolerances (eps [m]; the angle tolerance as a
    slope for the direction entries)."""
    slope = np.tan(np.radians(stop.angle_tolerance_deg))
    return np.array([1.0 / stop.eps if i < model.position_size else 1.0 / slope for i in range(model.pose_size)])


def pose_spread(model, sigma, weights):
    """(N,) the largest eigenvalue of the weighted covariance of P: the least-known direction's
    variance, in squared tolerances."""
    p = model.pose_size
    return _largest_eigenvalue(values_of(sigma)[..., :p, :p] * np.multiply.outer(weights, weights))


def _largest_eigenvalue(blocks):
    """(...) the largest eigenvalue of each symmetric block (..., p, p); inf where not finite."""
    if np.isfinite(blocks.sum()):  # every entry finite (a sum that overflowed takes the way below)
        return np.linalg.eigvalsh(blocks)[..., -1]
    finite = np.isfinite(blocks).all(axis=(-2, -1))
    spread = np.full(blocks.shape[:-2], np.inf)
    if np.any(finite):
        spread[finite] = np.linalg.eigvalsh(blocks[finite])[:, -1]
    return spread


def is_confident(model, sigma, views, consistent, confident_std, weights):
    """Whether the estimate can move the robot: at least two views, the last image consistent,
    and every direction of P known to within ``confident_std`` tolerances (one sigma)."""
    return (
        (values_of(np.asarray(views)) >= 2)
        & np.asarray(consistent, dtype=bool)
        & (pose_spread(model, sigma, weights) < confident_std**2)
    )


def candidate_steps(camera_step, direction):
    """The camera steps considered: a full step either way, the last direction first (it wins
    ties). The camera always turns by the full step, so any two consecutive views differ by
    camera.step and span the pose space: when the estimate is never trusted, the paper's law
    runs with views that satisfy Theorem 1 (blocks of two), as under ``fixed_rotation``.
    ``direction``: a sign, or (N,) of them; returns (2,), or (N, 2)."""
    return np.multiply.outer(np.where(np.asarray(direction) >= 0, camera_step, -camera_step), (1.0, -1.0))


def choose_camera_step(model, x, sigma, move, theta, camera_step, direction, weights):
    """The camera step (N,) of the active policy: the candidate whose predicted posterior after
    the next image has the smallest largest eigenvalue of the weighted P covariance.

    Args:
        x (N, n), sigma (N, n, n): the posterior of this image; move (N, p): this step's
        command; theta (N,): this image's angle; camera_step: the largest step [rad];
        direction (N,): the sign of the last step (ties go on along it); weights: (p,).

    Returns:
        (step (N,), score (N,) the chosen candidate's spread). A choice, made on values.
    """
    x, sigma, move = values_of(x), values_of(sigma), values_of(move)
    x_next, sigma_next = predict(model, x, sigma, move)
    count, p = x.shape[0], model.pose_size
    direction = np.asarray(direction, dtype=float)
    candidates = candidate_steps(camera_step, direction if direction.ndim else np.full(count, direction))  # (N, 2)
    theta = np.asarray(theta, dtype=float)
    # One linearisation per candidate, each batched over N (a batch of one runs on floats).
    linearizations = [linearize_measurement(model, x_next, theta + step) for step in candidates.T]
    H = np.stack([lin[1] for lin in linearizations], axis=1)  # (N, 2, m, n)
    R = np.stack([lin[2] for lin in linearizations], axis=1)
    # The P block of the posterior Sigma^- - Sigma^- H^T S^-1 H Sigma^-, S = H Sigma^- H^T + R.
    HS = H @ sigma_next[:, None]
    S = HS @ np.swapaxes(H, -1, -2) + R
    B = HS[..., :p]
    m = S.shape[-1]
    reduction = np.swapaxes(B, -1, -2) @ _solve(S.reshape(-1, m, m), B.reshape(-1, m, p)).reshape(B.shape)
    posterior = sigma_next[:, None, :p, :p] - reduction
    score = _largest_eigenvalue(posterior * np.multiply.outer(weights, weights))  # pose_spread, (N, 2)
    first = np.where(linearizations[0][3], score[:, 0], np.inf)
    second = np.where(linearizations[1][3], score[:, 1], np.inf)
    # The first candidate within a part in a million of the best wins (the tie order).
    threshold = np.minimum(first, second) * (1.0 + 1e-6) + 1e-300
    take_first = (first <= threshold) | ~(second <= threshold)
    return np.where(take_first, candidates[:, 0], candidates[:, 1]), np.where(take_first, first, second)
