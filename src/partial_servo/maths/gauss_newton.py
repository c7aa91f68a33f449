"""The iterated extended Kalman filter's update of one image: Gauss-Newton on the prior and
the image (the estimator's :func:`partial_servo.maths.estimating.update`; batched numpy, a
leading axis N, floats or AutoDiffXd).

The first images are far from the prior's mean, where one linearisation of the measurement is
poor: the update iterates x <- x_prior + K (E - h(x) - H (x_prior - x)) with (h, H, R)
linearised at the last x (Bell and Cathey 1993: the iterated EKF is Gauss-Newton on the prior
and the image). The measurement and its linearisation are the estimator's model's
(:mod:`partial_servo.maths.estimator_model`), the batched linear algebra
:mod:`partial_servo.maths.batched_algebra`'s; on floats the iterations stop at the model's
``gauss_newton_tolerance``.
"""

import numpy as np

from partial_servo.maths import estimator_model
from partial_servo.maths.batched_algebra import all_finite, matvec, solve

# A step that leaves the measurable region is halved back at most this many times.
BACKTRACKS = 8


def iterate(model, x_prior, sigma, E, theta, fused, linearization, scale=None):
    """The iterations of :func:`partial_servo.maths.estimating.update`: (x (N, n), (h, H, R,
    ok) the linearisation at x).
    ``scale`` (N,): the image covariance used is scale R (the learnt noise and the robust
    weight over the model's pixel_noise^2); R itself is returned as linearised.

    Gauss-Newton on the prior (x_prior, sigma) and the image E, from x = x_prior whose
    ``linearization`` is given; for ``model.iterations`` iterations (:func:`step_from`)::

        x <- x_prior + Sigma H^T S^-1 (E - h(x) - H (x_prior - x)),   S = H Sigma H^T + R

    at (h, H, R) linearised at the last x. A step into the region where the image is undefined
    (a point behind the camera, a rod horizontal in the image) is halved back towards the last
    iterate, at most BACKTRACKS times; a sample that is not fused, not measurable at x, or
    whose step stays undefined keeps its x. The linearisation that checks a step is the next
    iteration's, and after the last one it is the posterior's (so each iterate is linearised
    once). On floats a sample stops once its iterate moved by at most the model's
    ``gauss_newton_tolerance`` in every entry (m, slopes, log r, log f), or did not move (it
    would not move again); on AutoDiffXd every iteration runs.
    A batch of one on floats keeps this bookkeeping in Python bools (:func:`_iterate_one`).
    """
    floats = x_prior.dtype != object and sigma.dtype != object and E.dtype != object
    if floats and x_prior.shape[0] == 1:
        return _iterate_one(model, x_prior, sigma, E, theta, bool(fused[0]), linearization, scale)
    h, H, R, ok = linearization
    x = x_prior
    settled = ~(fused & ok)
    for _ in range(model.iterations):
        if floats and settled.all():
            break
        step = step_from(model, x_prior, sigma, E, x, h, H, R if scale is None else scale[:, None, None] * R)
        at_step = estimator_model.linearize_measurement(model, step, theta)
        good = at_step[3] & all_finite(step)
        for _ in range(BACKTRACKS):
            if (good | settled).all():
                break
            step = np.where(good[:, None], step, 0.5 * (step + x))
            at_step = estimator_model.linearize_measurement(model, step, theta)
            good = at_step[3] & all_finite(step)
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
            settled = ~moved | (np.abs(x_next - x).max(axis=1) <= model.gauss_newton_tolerance)
        x = x_next
    return x, (h, H, R, ok)


def _iterate_one(model, x_prior, sigma, E, theta, fused, linearization, scale=None):
    """:func:`iterate` of a batch of one on floats, its bookkeeping in Python bools."""
    h, H, R, ok = linearization
    x = x_prior
    if not (fused and ok[0]):
        return x, linearization
    for _ in range(model.iterations):
        step = step_from(model, x_prior, sigma, E, x, h, H, R if scale is None else scale[:, None, None] * R)
        at_step = estimator_model.linearize_measurement(model, step, theta)
        good = at_step[3][0] and np.isfinite(step).all()
        for _ in range(BACKTRACKS):
            if good:
                break
            step = 0.5 * (step + x)
            at_step = estimator_model.linearize_measurement(model, step, theta)
            good = at_step[3][0] and np.isfinite(step).all()
        if not good:
            break  # the step stays undefined: x stands, and would again
        moved = float(np.abs(step - x).max())
        x, (h, H, R, ok) = step, at_step
        if moved <= model.gauss_newton_tolerance:
            break
    return x, (h, H, R, ok)


def step_from(model, x_prior, sigma, E, x, h, H, R):
    """(N, n) x_prior + K (E - h - H (x_prior - x)), K = Sigma H^T S^-1, S = H Sigma H^T + R,
    as (H Sigma)^T (S^-1 residual) (one right-hand side), rho and phi bounded."""
    HS = H @ sigma
    residual = (E - h - matvec(H, x_prior - x))[:, :, None]
    weights = solve(HS @ H.transpose(0, 2, 1) + R, residual)
    return estimator_model.bound_calibration(model, x_prior + (HS.transpose(0, 2, 1) @ weights)[:, :, 0])
