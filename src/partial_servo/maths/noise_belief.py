"""The multi-view estimator's belief of its image noise (:func:`partial_servo.maths.estimating.update`
learns it): an inverse gamma IG(alpha, beta) on the noise variance s [px^2], the Student-t weight
of an image that disagrees, and the gate's memory (the run of disagreeing images, the last d^2,
the moves' process noise since the last image that agreed). Batched numpy: a leading axis N.
"""

import numpy as np

from partial_servo.maths.scalar import values_of

# A floor on each image error's variance (a derivative of exactly zero must not make S singular).
MIN_VARIANCE = 1e-12
# The noise belief's leading fields (alpha, beta, the run of images that disagreed, the last
# image's d^2, the images that agreed); the rest are the moves' process noise since the last image
# that agreed (:func:`initial_noise`).
NOISE_FIELDS = 5
# Before this many images have agreed with their prior it is only the estimator's guess: an
# image that disagrees with it is believed (the prior inflated), never called an outlier. (Two
# views can make an estimate confident that the third shows wrong: at 1 px, 42 mm off.)
SETTLED_VIEWS = 3
# A learnt noise is never taken below this [px], or the guess if smaller (noise-free images
# must not make R singular).
MIN_LEARNT_NOISE = 0.05


def initial_noise(model, count):
    """(N, 5 + p) the image noise's belief and the gate's memory, per batch element: alpha and
    beta of the inverse-gamma IG(alpha, beta) on the noise variance s [px^2] (alpha_0 =
    noise_prior_weight / 2, beta_0 = alpha_0 pixel_noise^2: the guess, worth that many image
    coordinates), the run of images that disagreed with their prior, the last image's d^2, the
    images so far that agreed with their prior, and the process noise variances (p) of the moves since the last image
    that agreed (what a stale prior may be off by)."""
    alpha = 0.5 * model.noise_prior_weight
    noise = np.zeros((count, NOISE_FIELDS + model.pose_size))
    noise[:, 0], noise[:, 1] = alpha, alpha * model.pixel_noise**2
    return noise


def noise_variance(model, noise):
    """(N,) the image noise variance s [px^2] the next update uses when the model learns it:
    beta (alpha + 1) / alpha^2, never below min(MIN_LEARNT_NOISE, pixel_noise)^2; else
    pixel_noise^2.

    beta / alpha (1 / E[1/s], the variational-Bayes point estimate) is the belief's centre; an
    image's error under IG(alpha, beta) is Student-t, of variance beta / (alpha - 1) (alpha > 1).
    beta (alpha + 1) / alpha^2 is that variance to first order in 1 / alpha, finite for every
    alpha > 0: early, when the belief is worth a few image coordinates, the update does not
    trust the guess as if it were known (a 0.5 px guess at 1 px made the first estimates
    overconfident), and it tends to beta / alpha as images accumulate."""
    noise = np.asarray(noise, dtype=float)
    if not model.learn_noise:
        return np.full(noise.shape[0], model.pixel_noise**2)
    alpha = noise[:, 0]
    return np.maximum(noise[:, 1] * (alpha + 1.0) / alpha**2, min(MIN_LEARNT_NOISE, model.pixel_noise) ** 2)


def unit_covariance(model, R):
    """R~ = G G^T (+ the variance floor): the image error's covariance for unit pixel noise, from
    :func:`partial_servo.maths.estimating.linearize_measurement`'s R (on values)."""
    m = R.shape[-1]
    return (values_of(R) - MIN_VARIANCE * np.eye(m)) / model.pixel_noise**2 + MIN_VARIANCE * np.eye(m)


def student_weight(model, m, q, s):
    """(N,) the Student-t weight lambda = (nu + m) / (nu + q / s) of an image (q / s: its
    squared residual in units of the noise)."""
    return (model.robust_dof + m) / (model.robust_dof + q / s)
