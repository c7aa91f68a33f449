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

The model (what the estimator believes, its measurement and motion models) is
:mod:`partial_servo.maths.estimator_model`, the Gauss-Newton iterations
:mod:`partial_servo.maths.gauss_newton`, the confidence and the next view
:mod:`partial_servo.maths.next_view`; their public names are re-exported here. None of them
imports this module, and none keeps state of its own: the derivative route and the
Gauss-Newton tolerance are fields of the model (``derivatives``, ``gauss_newton_tolerance``), and
so are the linearisations it keeps for the next look (``linearizations``).
"""

import numpy as np

from partial_servo.maths import gauss_newton
from partial_servo.maths.batched_algebra import all_finite, solve
from partial_servo.maths.estimator_model import (  # noqa: F401  (the model's names, here where the estimator's users find them)
    CALIBRATION_LIMIT,
    MAX_PRIOR_MULTIPLE,
    EstimatorModel,
    PoseErrorMeasurement,
    bound_calibration,
    bound_covariance,
    closed_form_measurement,
    linearize_measurement,
    predict,
    predict_measurement,
)
from partial_servo.maths.next_view import (  # noqa: F401  (the confidence and the next view, in their own module)
    candidate_steps,
    choose_camera_step,
    is_confident,
    is_lost,
    lost_looks,
    pose_spread,
    tolerance_weights,
)
from partial_servo.maths.noise_belief import (  # noqa: F401  (initial_noise, noise_variance: used through this module)
    MIN_VARIANCE,
    NOISE_FIELDS,
    SETTLED_VIEWS,
    initial_noise,
    noise_variance,
    student_weight,
    unit_covariance,
)
from partial_servo.maths.scalar import values_of

# chi^2 quantiles for m = 1, 2, 3 degrees of freedom at the probabilities we offer.
CHI2 = {0.99: (6.635, 9.210, 11.345), 0.999: (10.828, 13.816, 16.266), 0.9999: (15.137, 18.421, 21.108)}
# An inconsistent image inflates the prior by d^2 / gate, at most by this factor; and the
# covariance of P never grows beyond this many times the prior's (inflations do not compound).
MAX_INFLATION = 100.0
# Two images in a row that disagree rescale the noise by the mean of their d^2 / gate only up to
# this (the noise's standard deviation at most 3 times the belief per rescale); further off, the
# prior is stale (:func:`update`).
MAX_RESCALE = 9.0

# Every function below works on float arrays (batched: a leading axis N) and on AutoDiffXd
# object arrays (a batch of one, for Drake's linearisation of the diagram); the discrete
# decisions (validity, the innovation gate, confidence, the next view) are made on values.


def initial_belief(model, count):
    """(x (N, n), Sigma (N, n, n)): P = 0 (the goal), the believed calibration, the prior."""
    x = np.zeros((count, model.size))
    variances = np.concatenate([np.square(model.prior_std), [model.calibration_std**2] * 2])
    return x, np.broadcast_to(np.diag(variances), (count, model.size, model.size)).copy()


def _mahalanobis(S, nu):
    """(N,) nu^T S^-1 nu on values."""
    S, nu = values_of(S), values_of(nu)
    return np.sum(nu * solve(S, nu[:, :, None])[:, :, 0], axis=1)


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
    K = np.swapaxes(solve(H @ sigma @ np.swapaxes(H, 1, 2) + R, H @ sigma), 1, 2)
    I_KH = np.eye(n) - K @ H
    posterior = I_KH @ sigma @ np.swapaxes(I_KH, 1, 2) + K @ R @ np.swapaxes(K, 1, 2)  # Joseph form
    use = fused & ok & all_finite(x) & all_finite(posterior)
    noise_after = noise.copy()
    # The noise belief takes every image that agreed, by its innovation's score in s: with S = A
    # + s R~ and B = S^-1 s R~, q_2 = nu^T B S^-1 nu has E[q_2] = m w + (s* / s - 1) m w_2 for the
    # true variance s* (w = tr(B) / m, w_2 = tr(B^2) / m), so the image says s* = s (1 + (q_2 -
    # m w) / (m w_2)), worth its Fisher information on s, m w_2 / 2 (almost none for the first
    # views, which the state absorbs whole): the efficient estimate of one image.
    shares = values_of(solve(S0, s[:, None, None] * unit))  # S^-1 s R~, (N, m, m)
    share = np.trace(shares, axis1=1, axis2=2) / m
    share2 = np.einsum("nij,nji->n", shares, shares) / m
    nu_values = values_of(nu)
    weighted = values_of(solve(S0, nu[:, :, None]))[:, :, 0]  # S^-1 nu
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
