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
more than a tolerance (:mod:`partial_servo.maths.gauss_newton`: the remaining iterations would
move it by round-off).

Consistency (:func:`update`): the innovation nu = E - h(x^-) is tested against chi^2_m with S =
H Sigma^- H^T + R, on every image; an image that disagrees is a move error, an outlier, a larger
noise than believed or a stale prior (docs/MATHEMATICS.md), and the image noise is learnt from
the innovations (:mod:`partial_servo.maths.noise_belief`).

The confidence and the next view are :mod:`partial_servo.maths.next_view` (re-exported here).
"""

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.math import inv

from partial_servo.maths import gauss_newton
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.maths.noise_belief import (  # noqa: F401  (initial_noise, noise_variance: used through this module)
    MIN_VARIANCE,
    NOISE_FIELDS,
    SETTLED_VIEWS,
    initial_noise,
    noise_variance,
    student_weight,
    unit_covariance,
)
from partial_servo.maths.scalar import is_autodiff, values_of

# chi^2 quantiles for m = 1, 2, 3 degrees of freedom at the probabilities we offer.
CHI2 = {0.99: (6.635, 9.210, 11.345), 0.999: (10.828, 13.816, 16.266), 0.9999: (15.137, 18.421, 21.108)}
# The estimator believes the calibration to within a factor e^CALIBRATION_LIMIT (2) of its
# belief: rho and phi are kept in [-log 2, log 2] (a diverging estimate cannot overflow exp).
CALIBRATION_LIMIT = float(np.log(2.0))
# An inconsistent image inflates the prior by d^2 / gate, at most by this factor; and the
# covariance of P never grows beyond this many times the prior's (inflations do not compound).
MAX_INFLATION = 100.0
# Two images in a row that disagree rescale the noise by the mean of their d^2 / gate only up to
# this (the noise's standard deviation at most 3 times the belief per rescale); further off, the
# prior is stale (:func:`update`).
MAX_RESCALE = 9.0
MAX_PRIOR_MULTIPLE = 10.0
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
        learn_noise: learn the image noise's variance s online (variational Bayes, an
            inverse-gamma IG(alpha, beta) on s); ``pixel_noise`` is then its initial guess.
        noise_prior_weight: the guess's weight, in image coordinates (alpha_0 = weight / 2).
        robust_dof: nu of the Student-t image noise (each image's covariance s R~ / lambda_j,
            lambda_j ~ Gamma(nu / 2, nu / 2): a gross error is down-weighted, not fused); 0 for
            Gaussian image noise.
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
# The last linearisations of a batch of one on floats ({(id(model), x, theta): (model,
# result)}, oldest first). The active policy linearises the next image's prior at both
# candidate angles; the next update starts from the chosen one, the same floats: it is reused
# (one linearisation of about eight a look). The arrays returned are read-only: callers share them.
RECENT_LINEARIZATIONS = 4
_RECENT_LINEARIZATIONS = {}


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
            if count == 1:  # the diagram's batch of one: the last few linearisations are kept
                key = (id(model), x.tobytes(), theta.tobytes())
                hit = _RECENT_LINEARIZATIONS.get(key)
                if hit is not None and hit[0] is model:
                    return hit[1]
            h, H, G, valid, gram = closed_form(x, theta, model.r_hat, model.f_hat, model.model, gram=True)
            result = h, H, _image_covariance(model, G, gram), valid
            if count == 1:
                for array in result:
                    array.flags.writeable = False  # shared with the next caller of these floats
                if len(_RECENT_LINEARIZATIONS) >= RECENT_LINEARIZATIONS:
                    del _RECENT_LINEARIZATIONS[next(iter(_RECENT_LINEARIZATIONS))]
                _RECENT_LINEARIZATIONS[key] = (model, result)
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
    return h, H, _image_covariance(model, G), np.asarray(valid)


def _mahalanobis(S, nu):
    """(N,) nu^T S^-1 nu on values."""
    S, nu = values_of(S), values_of(nu)
    return np.sum(nu * _solve(S, nu[:, :, None])[:, :, 0], axis=1)


def update(model, x_prior, sigma_prior, E, theta, valid, noise=None):
    """Fuse one image: the iterated EKF update with the consistency test and, where the model
    says so, the image noise learnt and gross errors down-weighted.

    The image's covariance is R = (s / lambda) R~: R~ = G G^T the unit-noise covariance of
    :func:`linearize_measurement`, s the noise variance (:func:`noise_variance`), lambda the
    image's robust weight (1 unless it is an outlier). The innovation nu = E - h(x^-) is tested
    against chi^2_m with S = H Sigma^- H^T + s R~. With ``robust_dof`` (nu_t) an image that fails
    the test is, in this order:

    - explained by the moves since the last image that agreed (the test passes with their
      process noise Q inflated MAX_INFLATION times): Q is inflated by d^2 / gate (at most
      MAX_INFLATION), the prior was stale by a move error;
    - else, before SETTLED_VIEWS images have agreed with their prior: a prior that is only the
      guess and a view or two; the image is believed, as for a stale prior (below);
    - else, the first of a run: an outlier, fused with the Student-t weight lambda = (nu_t + m)
      / (nu_t + d^2), taken at the prior (the variational-Bayes weight of Student-t image noise,
      Piche, Sarkka and Hartikainen 2012), so it barely moves the estimate;
    - the second in a row (``learn_noise``), the two off by at most MAX_RESCALE times the gate
      on average: the noise is larger than believed; s and the prior are scaled by the mean of
      the two images' d^2 / gate, s now worth those two images, and the image is fused (two
      images further off are a stale prior, below: at a far start an estimate that the first
      views made confident can be off by ten standard deviations, and calling that noise made
      the learnt noise run to 30 px and more);
    - else: the prior is stale for a reason no model has (a bump): the whole prior is inflated
      by d^2 / gate and the image believed over it; the estimate is not ``trusted`` (the
      controller's fallback moves). Without ``robust_dof`` every failing image takes this route
      (the earlier gate).

    With ``learn_noise`` the inverse gamma on s takes every image that agreed, by its innovation
    (an innovation-based variance estimate, Mehra 1972, accumulated as a variational-Bayes
    inverse gamma, Sarkka and Nummenmaa 2009), by its score in s: with B = S^-1 s R~, w =
    tr(B) / m the noise's share of S and w_2 = tr(B^2) / m, q_2 = nu^T B S^-1 nu says s* = s (1 +
    (q_2 - m w) / (m w_2)), worth the Fisher information m w_2 / 2: alpha += m w_2 / 2, beta +=
    s max(q_2 - m (w - w_2), 0) / 2. The first views, which the state absorbs whole (w near 0),
    say almost nothing of the noise (weighted by w, one such image far from its linearisation
    doubled the learnt noise); a residual after the update would (the posterior of a far prior
    is not linear enough for it). Where s grows the posterior covariance grows
    with it (s_new / s_used: the images fused under the smaller s were over-counted).

    Args:
        x_prior (N, n), sigma_prior (N, n, n): the prior of this image; E (N, m) the image
        error; theta (N,) its camera angle; valid (N,) whether it was measured; noise (N, 5 + p)
        the noise belief and the gate's memory (:func:`initial_noise`; that by default; N, 5 + p).

    Returns:
        dict: ``x`` (N, n) and ``sigma`` (N, n, n) the posterior (the prior where the image was
        not measured or its prediction undefined), ``d2`` (N,) the innovation's squared
        Mahalanobis distance (0 where the image was not measured), ``consistent`` (N,) bool
        (passed the test), ``outlier`` (N,) bool (down-weighted), ``trusted`` (N,) bool (not a
        stale prior: the estimate may move the robot), ``fused`` (N,) bool, ``weight`` (N,)
        lambda, ``noise`` (N, 5 + p) the belief after this image, ``noise_px`` (N,) its sqrt(s).
    """
    E = np.atleast_2d(np.asarray(E))
    count, m = E.shape
    n, p = model.size, model.pose_size
    theta = np.broadcast_to(np.asarray(theta), (count,))
    noise = initial_noise(model, count) if noise is None else np.array(values_of(noise), dtype=float).reshape(count, -1)
    s = noise_variance(model, noise)
    h0, H0, R0, predictable = linearize_measurement(model, x_prior, theta)
    unit = unit_covariance(model, R0)
    fused = np.asarray(valid, dtype=bool) & predictable
    S0 = H0 @ sigma_prior @ np.swapaxes(H0, 1, 2) + s[:, None, None] * unit
    nu = E - h0
    d2 = _mahalanobis(S0, nu)
    gate = CHI2[model.gate][m - 1]
    inconsistent = fused & (d2 > gate)
    robust = model.robust_dof > 0.0
    weight = np.ones(count)
    strikes = noise[:, 2]
    if robust:
        Q = np.zeros((count, n, n))
        Q[:, np.arange(p), np.arange(p)] = noise[:, NOISE_FIELDS:]
        HQH = values_of(H0) @ Q @ np.swapaxes(values_of(H0), 1, 2)
        moved = inconsistent & (_mahalanobis(values_of(S0) + (MAX_INFLATION - 1.0) * HQH, values_of(nu)) <= gate)
        # An image that disagrees with the first views' prior (the guess alone) is believed.
        unexplained = inconsistent & ~moved & (noise[:, 4] >= SETTLED_VIEWS)
        outlier = unexplained & (strikes == 0)
        rescale = 0.5 * (noise[:, 3] + d2) / gate  # the variance that makes both consistent on average
        rescaled = unexplained & (strikes == 1) & model.learn_noise & (rescale <= MAX_RESCALE)
        stale = (unexplained & ~outlier & ~rescaled) | (inconsistent & ~moved & ~unexplained)
        inflation = np.where(moved, np.minimum(d2 / gate, MAX_INFLATION), 1.0)
        sigma = sigma_prior + (inflation - 1.0)[:, None, None] * Q
        # Two images in a row that disagree: the noise is larger than believed (the variance that
        # makes both consistent on average); a third: the prior is stale, the image believed.
        ratio = np.where(rescaled, np.maximum(rescale, 1.0), 1.0)
        ratio = ratio * np.where(stale, np.minimum(d2 / gate, MAX_INFLATION), 1.0)
        sigma = bound_covariance(model, sigma * ratio[:, None, None])
        s = np.where(rescaled, s * ratio, s)
        weight = np.where(outlier, student_weight(model, m, d2, 1.0), 1.0)
    else:
        moved = outlier = rescaled = np.zeros(count, dtype=bool)
        stale = inconsistent
        inflation = np.where(inconsistent, np.minimum(d2 / gate, MAX_INFLATION), 1.0)
        sigma = bound_covariance(model, sigma_prior * inflation[:, None, None])

    def image_covariance():
        return (s / weight)[:, None, None] * unit

    # The first iterate is the prior, linearised above; the last one comes with its linearisation.
    x, (h, H, R, ok) = gauss_newton.iterate(
        model, x_prior, sigma, E, theta, fused, (h0, H0, R0, predictable), s / weight / model.pixel_noise**2
    )
    unit = unit_covariance(model, R)
    R = image_covariance()
    K = np.swapaxes(_solve(H @ sigma @ np.swapaxes(H, 1, 2) + R, H @ sigma), 1, 2)
    I_KH = np.eye(n) - K @ H
    posterior = I_KH @ sigma @ np.swapaxes(I_KH, 1, 2) + K @ R @ np.swapaxes(K, 1, 2)  # Joseph form
    use = fused & ok & _finite(x) & _finite(posterior)
    noise_after = noise.copy()
    # The noise belief takes every image that agreed, by its innovation's score in s: with S = A
    # + s R~ and B = S^-1 s R~, q_2 = nu^T B S^-1 nu has E[q_2] = m w + (s* / s - 1) m w_2 for the
    # true variance s* (w = tr(B) / m, w_2 = tr(B^2) / m), so the image says s* = s (1 + (q_2 -
    # m w) / (m w_2)), worth its Fisher information on s, m w_2 / 2 (almost none for the first
    # views, which the state absorbs whole): the efficient estimate of one image.
    shares = values_of(_solve(S0, s[:, None, None] * unit))  # S^-1 s R~, (N, m, m)
    share = np.trace(shares, axis1=1, axis2=2) / m
    share2 = np.einsum("nij,nji->n", shares, shares) / m
    nu_values = values_of(nu)
    weighted = values_of(_solve(S0, nu[:, :, None]))[:, :, 0]  # S^-1 nu
    q2 = np.einsum("ni,nij,nj->n", nu_values, shares, weighted)  # nu^T S^-1 s R~ S^-1 nu
    learns = use & ~inconsistent
    alpha = 0.5 * model.noise_prior_weight + m  # a rescaled noise: worth the two images that set it
    noise_after[:, 0] = np.where(rescaled, alpha, noise[:, 0])
    # ... with beta such that noise_variance gives s itself (beta (alpha + 1) / alpha^2 = s).
    noise_after[:, 1] = np.where(rescaled, alpha**2 * s / (alpha + 1.0), noise[:, 1])
    noise_after[:, 0] += np.where(learns, 0.5 * m * share2, 0.0)
    noise_after[:, 1] += np.where(learns, 0.5 * s * np.maximum(q2 - m * (share - share2), 0.0), 0.0)
    # The run of disagreeing images: an outlier, then a rescaled noise; a believed image ends it.
    noise_after[:, 2] = np.where(use, np.where(outlier | rescaled, strikes + 1.0, 0.0), strikes)
    noise_after[:, 3] = np.where(use, d2, noise[:, 3])
    noise_after[:, 4] = noise[:, 4] + (use & (~inconsistent | moved))
    # Once an image agrees with its prior (or absorbed the moves), the moves before it are known.
    noise_after[:, NOISE_FIELDS:] = np.where((use & ~outlier)[:, None], 0.0, noise[:, NOISE_FIELDS:])
    if model.learn_noise:
        growth = np.maximum(noise_variance(model, noise_after) / s, 1.0)
        posterior = bound_covariance(model, posterior * growth[:, None, None])
    sigma_post = np.where(use[:, None, None], 0.5 * (posterior + np.swapaxes(posterior, 1, 2)), sigma)
    trusted = ~stale
    # Where the image cannot be used the prior stands, inflated if the image disagreed with it.
    return {
        "x": np.where(use[:, None], x, x_prior),
        "sigma": sigma_post,
        "d2": np.where(fused, d2, 0.0),
        "consistent": ~inconsistent,
        "outlier": outlier,
        "trusted": trusted,
        "fused": use,
        "weight": weight,
        "noise": noise_after,
        "noise_px": np.sqrt(noise_variance(model, noise_after)),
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


# The confidence and the next view, in their own module; here too, where the estimator's users
# have always found them.
from partial_servo.maths.next_view import (  # noqa: E402, F401
    candidate_steps,
    choose_camera_step,
    is_confident,
    is_lost,
    lost_looks,
    pose_spread,
    tolerance_weights,
)
