"""The multi-view estimator's model: what it believes (:class:`EstimatorModel`), its measurement
model h(x; theta) with its derivatives, and its motion model (:func:`predict`). Pure, batched
numpy (a leading batch axis N); the filter itself is :mod:`partial_servo.maths.estimating`.

The state is x = (P (p), rho, phi): the pose error and the calibration, r = r_hat exp(rho),
f = f_hat exp(phi). The measurement is the task's own projection with the estimated r and f:

    E_j = h(x_j; theta_j) + v_j,    v_j ~ N(0, R_j),   R_j = sigma^2 G G^T,   G = dh/dv

and the motion x_{j+1} = x_j + (dP_j, 0, 0) + w_j, w_j ~ N(0, Q_j), Q_j = diag((a |dP_j| + b)^2,
0, 0). H = dh/dx and G are, on floats, the closed forms of
:mod:`partial_servo.maths.measurement_derivatives` where the task has them and the model's
``derivatives`` is ``closed_form``, else automatic derivatives (AutoDiffXd) of the same code.
"""

import functools
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.maths.noise_belief import MIN_VARIANCE, NOISE_FIELDS
from partial_servo.maths.scalar import values_of

# The estimator believes the calibration to within a factor e^CALIBRATION_LIMIT (2) of its
# belief: rho and phi are kept in [-log 2, log 2] (a diverging estimate cannot overflow exp).
CALIBRATION_LIMIT = float(np.log(2.0))
# The covariance of P never grows beyond this many times the prior's (inflations do not compound).
MAX_PRIOR_MULTIPLE = 10.0
# How H and G are taken on floats (EstimatorModel.derivatives).
DERIVATIVES = ("closed_form", "autodiff")
# A float sample's Gauss-Newton stops once its iterate moves by at most this (EstimatorModel).
GAUSS_NEWTON_TOLERANCE = 1e-12
# The linearisations a model keeps for a batch of one (RecentLinearizations).
RECENT_LINEARIZATIONS = 4


class RecentLinearizations:
    """The last few linearisations of a batch of one on floats, {(x bytes, theta bytes): (h, H, R,
    valid)}, oldest first. The active policy linearises the next image's prior at both candidate
    angles; the next update starts from the chosen one, the same floats: it is reused (one
    linearisation of about eight a look). The arrays kept are read-only: callers share them."""

    def __init__(self, size=RECENT_LINEARIZATIONS):
        self.size = size
        self._kept = {}

    def get(self, key):
        return self._kept.get(key)

    def keep(self, key, result):
        for array in result:
            array.flags.writeable = False  # shared with the next caller of these floats
        if len(self._kept) >= self.size:
            del self._kept[next(iter(self._kept))]
        self._kept[key] = result


def bound_calibration(model, x):
    """x with rho and phi kept within +-CALIBRATION_LIMIT (on values; works on AutoDiffXd)."""
    p = model.pose_size
    x = x.copy()
    if x.dtype != object:  # the same bound, without the AutoDiffXd-safe where
        x[:, p:] = np.minimum(np.maximum(x[:, p:], -CALIBRATION_LIMIT), CALIBRATION_LIMIT)
        return x
    values = values_of(x[:, p:])
    x[:, p:] = np.where(np.abs(values) > CALIBRATION_LIMIT, np.sign(values) * CALIBRATION_LIMIT, x[:, p:])
    return x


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
        learn_noise: learn the image noise's variance s online (variational Bayes, an
            inverse-gamma IG(alpha, beta) on s); ``pixel_noise`` is then its initial guess.
        noise_prior_weight: the guess's weight, in image coordinates (alpha_0 = weight / 2).
        robust_dof: nu of the Student-t image noise (each image's covariance s R~ / lambda_j,
            lambda_j ~ Gamma(nu / 2, nu / 2): a gross error is down-weighted, not fused); 0 for
            Gaussian image noise.
        derivatives: how H and G are taken on floats: ``closed_form`` (the task's closed forms,
            :func:`closed_form_measurement`, where it has them) or ``autodiff`` (AutoDiffXd of the
            projection code, the reference route; AutoDiffXd states always take it).
        gauss_newton_tolerance: a float sample's Gauss-Newton stops once no entry of its
            iterate moves by more than this (:mod:`partial_servo.maths.gauss_newton`); below 0:
            every one of ``iterations``.
        linearizations: the last few linearisations of a batch of one on floats
            (:class:`RecentLinearizations`; this model's own, not an argument, not compared).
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
    learn_noise: bool = False
    noise_prior_weight: float = 2.0
    robust_dof: float = 0.0
    derivatives: str = "closed_form"
    gauss_newton_tolerance: float = GAUSS_NEWTON_TOLERANCE
    # Each model its own (init=False: dataclasses.replace makes a new one, so a model replaced
    # with another pixel_noise or camera model never reads this one's linearisations).
    linearizations: RecentLinearizations = field(
        default_factory=RecentLinearizations, init=False, compare=False, repr=False
    )

    def __post_init__(self):
        if self.derivatives not in DERIVATIVES:
            raise ValueError(f"derivatives must be one of {', '.join(DERIVATIVES)}; got {self.derivatives!r}")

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
    if model.derivatives != "closed_form" or type(measure) is not PoseErrorMeasurement:
        return None
    form = getattr(measure.task, "linearized_image_error", None)
    return None if form is None else form()


@functools.lru_cache(maxsize=16)
def _variance_floor(m):
    """MIN_VARIANCE I (m, m), read-only (shared)."""
    floor = MIN_VARIANCE * np.eye(m)
    floor.flags.writeable = False
    return floor


def image_covariance(model, G, gram=None):
    """R = sigma^2 G G^T + MIN_VARIANCE I (N, m, m) of G (N, m, k), or of ``gram`` = G G^T."""
    return (G @ G.transpose(0, 2, 1) if gram is None else gram) * model.pixel_noise**2 + _variance_floor(G.shape[1])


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
            if count == 1:  # the diagram's batch of one: the last few linearisations are kept
                key = (x.tobytes(), theta.tobytes())
                hit = model.linearizations.get(key)
                if hit is not None:
                    return hit
            h, H, G, valid, gram = closed_form(x, theta, model.r_hat, model.f_hat, model.model, gram=True)
            result = h, H, image_covariance(model, G, gram), valid
            if count == 1:
                model.linearizations.keep(key, result)
            return result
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
    return h, H, image_covariance(model, G), np.asarray(valid)


@functools.lru_cache(maxsize=64)
def _prior_trace_limit(prior_std):
    """MAX_PRIOR_MULTIPLE times the trace of the prior of P (``prior_std``: a tuple)."""
    return MAX_PRIOR_MULTIPLE * float(np.sum(np.square(prior_std)))


def bound_covariance(model, sigma):
    """sigma, scaled down where the trace of its P block exceeds MAX_PRIOR_MULTIPLE times the
    prior's (a uniform scale keeps it positive definite)."""
    p = model.pose_size
    limit = _prior_trace_limit(tuple(model.prior_std))
    trace = np.trace(values_of(sigma)[:, :p, :p], axis1=1, axis2=2)
    if not (trace > limit).any():  # the common case, without the scale's arithmetic
        return sigma * 1.0
    scale = np.where(trace > limit, limit / np.maximum(trace, 1e-300), 1.0)
    return sigma * scale[:, None, None]


def predict(model, x, sigma, move, noise=None):
    """The prior of the next image after the commanded move dP (N, p) (process noise Q =
    diag((a |dP| + b)^2) where a move is made; none for a zero command: the robot holds still,
    and what the last image fixed stays fixed); with ``noise`` (:func:`initial_noise`) also that
    belief, Q's diagonal added to its moves since the last image that agreed: (x, sigma, noise)."""
    move = np.atleast_2d(np.asarray(move))
    p = model.pose_size
    x_next = x.copy()
    x_next[:, :p] = x[:, :p] + move
    a, b = model.move_noise
    # |dP| on values: the process noise is a model of the execution, not differentiated.
    magnitude = np.abs(values_of(move))
    q = np.zeros(x.shape)
    q[:, :p] = np.where(np.any(magnitude > 0.0, axis=1)[:, None], np.square(a * magnitude + b), 0.0)
    sigma_next = bound_covariance(model, sigma + q[:, :, None] * np.eye(model.size))
    if noise is None:
        return x_next, sigma_next
    noise = np.array(noise, dtype=float)
    noise[:, NOISE_FIELDS:] += q[:, :p]
    return x_next, sigma_next, noise
