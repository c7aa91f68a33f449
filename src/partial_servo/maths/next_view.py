"""The estimate's confidence and the next view of the active camera policy (the
estimator's, :mod:`partial_servo.maths.estimating`, on its model's measurement,
:mod:`partial_servo.maths.estimator_model`; batched numpy, a leading axis N).

Next view (:func:`choose_camera_step`): a full camera step either way, the one whose predicted
posterior covariance of P, in units of the stop tolerances, has the smallest largest eigenvalue
(the least-known direction after the next view is known best); ties go on in the last direction.
The camera always turns by camera.step, so two consecutive views always span the pose space
(Theorem 1 with blocks of two) whatever the estimator does. Once the estimate's spread has been
beyond the confidence threshold for a few looks in a row (:func:`is_lost`; an untrusted image or
a single view does not count) the camera goes on in its direction:
the paper's law moves then, and it converges fast on views that go round (``fixed_rotation``),
slowly on views that alternate between two angles, which is where a greedy choice on a poor
estimate can leave it (at far starts, 2 runs in 100 had not converged in 500 looks). The choice depends on the estimate
and its covariance, so noise can still reverse it; it does not depend on the sign of a noisy
image difference, which is what makes ``paper`` and ``time_sharing`` chatter.
"""

import numpy as np

from partial_servo.maths.batched_algebra import solve
from partial_servo.maths.estimator_model import linearize_measurement, predict
from partial_servo.maths.scalar import values_of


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


def is_confident(model, sigma, views, trusted, confident_std, weights):
    """Whether the estimate can move the robot: at least two views, the last image trusted
    (``update``'s ``trusted``: consistent, or, with ``robust_dof``, not the end of a run of
    outliers), and every direction of P known to within ``confident_std`` tolerances (one sigma)."""
    return (
        (values_of(np.asarray(views)) >= 2)
        & np.asarray(trusted, dtype=bool)
        & (pose_spread(model, sigma, weights) < confident_std**2)
    )


def lost_looks(model):
    """The looks in a row with the estimate's spread beyond the confidence threshold after which
    it is lost (:func:`is_lost`):
    ceil(n / m) + 1, one more than the fewest images whose m rows can determine the n states
    (the rod: 7 states, 3 rows, 4 looks; the point: 4 states, 1 row, 5 looks). Earlier, the
    next view is still the estimate's to choose (the point's second view is best taken back
    where the first was; going round from the start it needs 10 looks, not 5)."""
    return -(-model.size // model.error_size) + 1


def is_lost(model, sigma, weights, confident_std, run):
    """((N,) bool lost, (N,) the run after this look): the looks in a row, this one included,
    whose posterior P spread (:func:`pose_spread`) is at least ``confident_std`` tolerances
    squared, and whether they are :func:`lost_looks` or more. ``run`` (N,): the run before."""
    run = np.where(pose_spread(model, sigma, weights) >= confident_std**2, np.asarray(run, dtype=float) + 1.0, 0.0)
    return run >= lost_looks(model), run


def candidate_steps(camera_step, direction):
    """The camera steps considered: a full step either way, the last direction first (it wins
    ties). The camera always turns by the full step, so any two consecutive views differ by
    camera.step and span the pose space: when the estimate is never trusted, the paper's law
    runs with views that satisfy Theorem 1 (blocks of two), as under ``fixed_rotation``.
    ``direction``: a sign, or (N,) of them; returns (2,), or (N, 2)."""
    d = np.where(np.asarray(direction) >= 0, 1.0, -1.0)
    return np.stack([d, -d], axis=-1) * camera_step


def choose_camera_step(model, x, sigma, move, theta, camera_step, direction, weights, go_on=None):
    """The camera step (N,) of the active policy: the candidate whose predicted posterior after
    the next image has the smallest largest eigenvalue of the weighted P covariance.

    Args:
        x (N, n), sigma (N, n, n): the posterior of this image; move (N, p): this step's
        command; theta (N,): this image's angle; camera_step: the largest step [rad];
        direction (N,): the sign of the last step (ties go on along it); weights: (p,).
        go_on (N,) bool: where the step goes on in ``direction`` whatever the choice (the
            estimate lost: :func:`is_lost`); None: the choice everywhere.

    Returns:
        (step (N,), score (N,) the chosen candidate's spread). A choice, made on values.
    """
    x, sigma, move = values_of(x), values_of(sigma), values_of(move)
    x_next, sigma_next = predict(model, x, sigma, move)
    count, p = x.shape[0], model.pose_size
    candidates = candidate_steps(camera_step, np.broadcast_to(np.asarray(direction, dtype=float), (count,)))  # (N, 2)
    theta = np.asarray(theta, dtype=float)
    # One linearisation per candidate, each batched over N (a batch of one runs on floats).
    linearizations = [linearize_measurement(model, x_next, theta + step) for step in candidates.T]
    H = np.stack([lin[1] for lin in linearizations], axis=1)  # (N, c, m, n)
    R = np.stack([lin[2] for lin in linearizations], axis=1)
    ok = np.stack([lin[3] for lin in linearizations], axis=1)  # (N, c)
    # The P block of the posterior Sigma^- - Sigma^- H^T S^-1 H Sigma^-, S = H Sigma^- H^T + R.
    HS = H @ sigma_next[:, None]
    S = HS @ np.swapaxes(H, -1, -2) + R
    B = HS[..., :p]
    m = S.shape[-1]
    reduction = np.swapaxes(B, -1, -2) @ solve(S.reshape(-1, m, m), B.reshape(-1, m, p)).reshape(B.shape)
    posterior = sigma_next[:, None, :p, :p] - reduction
    score = _largest_eigenvalue(posterior * np.multiply.outer(weights, weights))  # pose_spread, (N, c)
    score = np.where(ok, score, np.inf)
    # The first candidate within a part in a million of the best wins (the tie order).
    best = np.min(score, axis=1, keepdims=True)
    choice = np.argmax(score <= best * (1.0 + 1e-6) + 1e-300, axis=1)
    if go_on is not None:
        choice = np.where(go_on, 0, choice)
    rows = np.arange(count)
    return candidates[rows, choice], score[rows, choice]
