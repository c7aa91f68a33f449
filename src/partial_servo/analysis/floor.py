"""The information floor: the fewest looks that any estimator of the pose could need.

A lower bound to hold the fewest-looks results against (docs/MATHEMATICS.md, "The information
floor"). Frames: T, the task frame, and the camera on its circle about the goal
(:mod:`partial_servo.maths.frames`). The state is that of :mod:`partial_servo.maths.estimating`,
x = (P, rho, phi) with r = r_hat e^rho, f = f_hat e^phi, so the true calibration is
rho = log(r / r_hat) = -log(1 + calibration.r_error), phi = -log(1 + calibration.f_error).

Look j = 0, 1, ..., k - 1 is taken at theta_j = theta0 + j d s (s = camera.step, d =
policy.first_direction): look 0 at the start P0 = task.p0, every later look at the goal P = 0
(the robot jumps to the goal after the first look, and its moves are known exactly, so each look
informs the same P and the information adds in P's coordinates):

    I_j = H_j^T R_j^-1 H_j,          H_j = dh/dx (x_j; theta_j), R_j = sigma^2 G_j G_j^T
    J_k = J_cal + sum_{j < k} I_j,   J_cal = diag(0, ..., 0, 1 / s_c^2, 1 / s_c^2)
    S_k = J_PP - J_Pc J_cc^-1 J_cP   (the information on P, the calibration marginalised)
    C_k = S_k^-1                     (Cramer-Rao: no unbiased estimate of P has less covariance)

with H, G from :func:`partial_servo.maths.estimating.linearize_measurement` at the true state
(the true projection ``camera.measurement``, the true r and f), sigma the true image noise
``camera.pixel_noise`` (the estimator's ``pixel_noise`` where the camera's is 0: the output says
which), s_c = ``estimator.calibration_std``. The pose prior (``prior_position_std``,
``prior_slope_std``) does not enter: it is the estimator's choice, not information in the
images, so the first looks may leave S_k singular, and the probability is then 0.

The floor is the smallest k at which a Gaussian error e ~ N(0, C_k) passes the task's stop rule
(``task.converged(goal + e, stop)``: |(X, Y, Z)| < eps and the rod-pipe angle below the
tolerance; |P| < eps for the point) with probability at least 1/2; None when no k up to
``stop.max_steps`` (at most :data:`MAX_LOOKS`) does. The probability is the fraction of
:data:`DRAWS` fixed, seeded normal draws z that pass, e = C_k^(1/2) z: deterministic, and the
same draws for every k and every scenario.

At the goal the image is the same for any r and f and depends on theta only, so the goal's
looks are read from a table of trigonometric interpolation over :data:`TABLE_ANGLES` angles
(computed once per task geometry, r, f and projection, at unit noise: I scales as 1 / sigma^2),
which the information converges to at machine precision; where its highest harmonics are not
negligible, or a goal look is not measurable, each look is linearised instead. At the true state
dh/drho = r dh/dr and dh/dphi = f dh/df whatever r_hat and f_hat, so the floor does not depend on
the calibration errors. Assumed and not modelled: the noise is known, the moves are perfect,
the turntable's axis passes through the goal (``camera.axis_offset`` is left out), the camera
turns by the same step each look.
"""

import dataclasses
import functools
import math

import numpy as np

from partial_servo.maths import estimating

# The Monte Carlo draws of the stop rule's probability and their seed.
DRAWS = 20_000
DRAWS_SEED = 20
# The probability the floor asks of the stop rule.
PASS_PROBABILITY = 0.5
# The most looks searched (besides stop.max_steps): bounds the cost of an unreachable floor.
MAX_LOOKS = 10_000
# The goal's looks: the angles of the interpolation table, and how small its upper half of
# harmonics must be (relative to the largest) for the table to stand for the looks.
TABLE_ANGLES = 64
HARMONIC_TOLERANCE = 1e-9
# S_k (in units of the stop tolerances) is singular when its smallest eigenvalue is below this
# fraction of its largest.
RANK_TOLERANCE = 1e-10
# A look cannot pass when its position error e_P (m entries) has, for some j <= m, its j-th
# largest variance lam_j above SCREEN eps^2 / (chi^2_j's median): then |e_P|^2 >= lam_j chi^2_j
# and the position alone passes with probability at most 0.42 (j = 1), 0.37 (2), 0.34 (3), far
# below 1/2 for draws this many. Such a look is not drawn (it bounds the search's cost).
CHI2_MEDIANS = (0.454936423119573, 1.386294361119891, 2.365973884375338)
SCREEN = 1.5
# The looks of the probability curve at most (analyse's; the floor itself is searched further).
CURVE_LOOKS = 200
# The goal's looks of the first chunk (each later chunk is twice the last).
CHUNK = 16


@dataclasses.dataclass(frozen=True)
class FloorResult:
    """The information floor of a scenario (:func:`information_floor`).

    Args:
        looks: the floor, or None when no number of looks up to ``max_looks`` reaches it.
        max_looks: the looks searched (``stop.max_steps``, at most :data:`MAX_LOOKS`).
        noise_px: the image noise sigma [px] of the information.
        noise_source: ``camera.pixel_noise``, or ``estimator.pixel_noise`` where the camera's is 0.
        camera_step: the camera's turn per look, d s [rad].
        probability_curve: the probability of the stop rule after 1, 2, ... looks (to the floor,
            or :data:`CURVE_LOOKS` looks where it is not reached); empty unless asked for.
    """

    looks: object
    max_looks: int
    noise_px: float
    noise_source: str
    camera_step: float
    probability_curve: tuple = ()

    def as_dict(self):
        """The plain-JSON form (analysis.json's ``information_floor``)."""
        return {
            "applicable": True,
            "looks": self.looks,
            "reached": self.looks is not None,
            "max_looks": self.max_looks,
            "pass_probability": PASS_PROBABILITY,
            "noise_px": self.noise_px,
            "noise_source": self.noise_source,
            "camera_step": self.camera_step,
            "draws": DRAWS,
            "probability_curve": list(self.probability_curve),
        }


def applies(scenario):
    """Whether the floor is computed for the scenario's task: a kinematic task with the
    estimator's model of its images (the point and rod tasks; the robot cell's images are
    rendered and its stop rule is the insertion's)."""
    kind = scenario.kind
    return bool(kind.estimator and kind.twin)


def image_noise(scenario):
    """(sigma [px], its source): ``camera.pixel_noise``, or the estimator's where the camera's is 0."""
    if scenario.camera.pixel_noise > 0.0:
        return float(scenario.camera.pixel_noise), "camera.pixel_noise"
    return float(scenario.estimator.pixel_noise), "estimator.pixel_noise (camera.pixel_noise is 0)"


def true_model(scenario, sigma):
    """The estimator's model with the true projection and the image noise ``sigma`` [px]."""
    model = scenario.estimator_model()
    return dataclasses.replace(model, model=scenario.camera.measurement, pixel_noise=float(sigma))


def true_state(scenario, P):
    """(N, n) states x = (P, rho, phi) at the true calibration, for poses P (N, p)."""
    P = np.atleast_2d(np.asarray(P, dtype=float))
    calibration = scenario.calibration
    rho, phi = -math.log1p(calibration.r_error), -math.log1p(calibration.f_error)
    return np.column_stack([P, np.full(len(P), rho), np.full(len(P), phi)])


def view_information(model, x, theta):
    """(information (N, n, n), valid (N,)): the Fisher information H^T R^-1 H of the images at
    theta (N,) of the states x (N, n), zero where the image is not measurable (not ``valid``)."""
    _, H, R, valid = estimating.linearize_measurement(model, x, theta)
    valid = np.asarray(valid, dtype=bool)
    information = np.swapaxes(H, 1, 2) @ np.linalg.solve(R, H)
    return np.where(valid[:, None, None], information, 0.0), valid


# The goal's interpolation tables, by (task geometry, r, f, projection): each trial of a
# campaign computes its floor, and its draws rarely change the geometry.
_TABLES = {}


def _table_key(scenario):
    """What a look at the goal depends on: the task's kind and fields but its start, r, f, projection."""
    task = scenario.task
    fields = [item.name for item in dataclasses.fields(task) if item.name != "p0"]
    geometry = tuple((name, repr(getattr(task, name))) for name in fields)
    camera = scenario.camera
    return (type(task).__module__, type(task).__qualname__, geometry, camera.r, camera.f, camera.measurement)


def goal_table(scenario):
    """The Fourier coefficients (harmonics, n, n) of the unit-noise information of a look at the
    goal as a function of theta, or None where the table cannot stand for the looks (a goal look
    not measurable, or harmonics above TABLE_ANGLES / 4 not negligible)."""
    key = _table_key(scenario)
    if key not in _TABLES:
        # The beliefs at the truth: the information at the true state does not depend on them.
        model = dataclasses.replace(true_model(scenario, 1.0), r_hat=scenario.camera.r, f_hat=scenario.camera.f)
        angles = 2.0 * np.pi * np.arange(TABLE_ANGLES) / TABLE_ANGLES
        samples, valid = view_information(model, np.zeros((TABLE_ANGLES, model.size)), angles)
        table = None
        if np.all(valid):
            harmonics = np.fft.rfft(samples, axis=0) / TABLE_ANGLES
            size = np.max(np.abs(harmonics))
            if np.all(np.isfinite(harmonics)) and np.max(np.abs(harmonics[TABLE_ANGLES // 4 :])) <= (
                HARMONIC_TOLERANCE * size
            ):
                table = harmonics[: TABLE_ANGLES // 2]
        if len(_TABLES) >= 16:
            _TABLES.clear()
        _TABLES[key] = table
    return _TABLES[key]


def goal_information(scenario, sigma, theta):
    """(N, n, n) the information of looks at the goal at the angles theta (N,), image noise sigma."""
    theta = np.asarray(theta, dtype=float)
    table = goal_table(scenario)
    if table is None:
        model = true_model(scenario, sigma)
        return view_information(model, true_state(scenario, np.zeros((len(theta), model.pose_size))), theta)[0]
    weights = np.full(len(table), 2.0)
    weights[0] = 1.0
    phases = np.exp(1j * np.outer(theta, np.arange(len(table)))) * weights
    n = table.shape[1]
    unit = np.real(phases @ table.reshape(len(table), n * n)).reshape(len(theta), n, n)
    return unit / sigma**2


def calibration_prior(scenario, size):
    """(n, n) the prior information on the calibration alone: diag(0, ..., 1 / s_c^2, 1 / s_c^2)."""
    prior = np.zeros((size, size))
    prior[-2:, -2:] = np.eye(2) / scenario.estimator.calibration_std**2
    return prior


def _information_chunks(scenario, sigma, max_looks):
    """J_k for k = 1, ..., max_looks in chunks (k0, (K, n, n)): the first look once, then the
    goal's looks CHUNK, 2 CHUNK, 4 CHUNK, ... at a time (most floors are found in the first)."""
    model = true_model(scenario, sigma)
    step = scenario.policy.first_direction * scenario.camera.step
    first = view_information(model, true_state(scenario, scenario.task.p0), [scenario.camera.theta0])[0][0]
    total = calibration_prior(scenario, model.size) + first
    done, count = 1, CHUNK
    yield 0, total[None]
    while done < max_looks:
        count = min(count, max_looks - done)
        later = goal_information(scenario, sigma, scenario.camera.theta0 + step * np.arange(done, done + count))
        chunk = total + np.cumsum(later, axis=0)
        yield done, chunk
        total, done, count = chunk[-1], done + count, 2 * count


def accumulated_information(scenario, looks, sigma=None):
    """(looks, n, n) J_k for k = 1, ..., looks: the calibration prior and the information of
    the first k looks (the first at the start pose, the others at the goal)."""
    sigma = image_noise(scenario)[0] if sigma is None else sigma
    return np.concatenate([chunk for _, chunk in _information_chunks(scenario, sigma, looks)])


def pose_information(information, pose_size):
    """(N, p, p) S_k: the information on P with the calibration marginalised (Schur complement;
    with the pseudo-inverse of J_cc, relative tolerance RANK_TOLERANCE, where a nearly flat
    calibration prior leaves it singular to round-off: the complement of a flat prior)."""
    p = pose_size
    J_PP, J_Pc, J_cc = information[:, :p, :p], information[:, :p, p:], information[:, p:, p:]
    values, vectors = np.linalg.eigh(J_cc)
    kept = values > RANK_TOLERANCE * values[:, -1:]
    inverse = (vectors * np.where(kept, 1.0 / np.where(kept, values, 1.0), 0.0)[:, None, :]) @ np.swapaxes(
        vectors, 1, 2
    )
    return J_PP - J_Pc @ inverse @ np.swapaxes(J_Pc, 1, 2)


def _factors(scenario, pose_info):
    """(factor (p, p) or None per look, possible (N,) bool): factor C^(1/2), the symmetric square
    root of C = S^-1 where S is full rank (in units of the stop tolerances; None where it is
    singular), so that the same draw z gives e = C^(1/2) z close from one look to the next;
    ``possible`` where the position's variances do not rule the stop rule out (SCREEN)."""
    weights = estimating.tolerance_weights(scenario.estimator_model(), scenario.stop)
    scaled = pose_info / (weights[:, None] * weights[None, :])  # the information on P / tolerance
    scaled = 0.5 * (scaled + np.swapaxes(scaled, 1, 2))
    values, vectors = np.linalg.eigh(scaled)
    full = (values[:, -1] > 0.0) & (values[:, 0] > RANK_TOLERANCE * values[:, -1])
    safe = np.where(full[:, None], values, 1.0)
    roots = (vectors / np.sqrt(safe)[:, None, :]) @ np.swapaxes(vectors, 1, 2)  # V diag(lam^-1/2) V^T
    factors = roots / weights[None, :, None]
    m = scenario.task.maths.position_size
    variances = np.linalg.eigvalsh(factors[:, :m] @ np.swapaxes(factors[:, :m], 1, 2))[:, ::-1]
    medians = np.array(CHI2_MEDIANS[:m] + (np.inf,) * (m - len(CHI2_MEDIANS)))
    possible = full & np.all(variances <= SCREEN * scenario.stop.eps**2 / medians, axis=1)
    return [factors[i] if full[i] else None for i in range(len(full))], possible


@functools.lru_cache(maxsize=4)
def _draws(size):
    """(size, DRAWS) the fixed standard normal draws, one per column (read-only)."""
    draws = np.ascontiguousarray(np.random.default_rng(DRAWS_SEED).standard_normal((DRAWS, size)).T)
    draws.setflags(write=False)
    return draws


def _passing(scenario, factor, at_least=0):
    """The number of the draws goal + factor z that pass the stop rule, or a number below
    ``at_least`` as soon as it cannot reach it. Only the draws within stop.eps in position (with
    a margin for rounding) go to ``task.converged``: the point and rod tasks' rule includes
    |P[:position_size]| < eps, so the others cannot pass."""
    task, stop = scenario.task, scenario.stop
    draws = _draws(factor.shape[0])
    m = task.maths.position_size
    position = factor[:m] @ draws
    near = np.einsum("ij,ij->j", position, position) < stop.eps**2 * (1.0 + 1e-9)
    count = int(np.count_nonzero(near))
    if count == 0 or count < at_least:
        return count
    q = task.goal_pose() + (factor @ draws[:, near]).T
    return int(np.count_nonzero(task.converged(q, stop)))


def stop_probability(scenario, covariance):
    """The probability that the goal plus an error e ~ N(0, covariance (p, p)) passes the task's
    stop rule: the fraction of the :data:`DRAWS` fixed draws that pass (e = C^(1/2) z)."""
    covariance = 0.5 * (np.asarray(covariance, dtype=float) + np.asarray(covariance, dtype=float).T)
    values, vectors = np.linalg.eigh(covariance)
    factor = (vectors * np.sqrt(np.clip(values, 0.0, None))[None, :]) @ vectors.T
    return _passing(scenario, factor) / DRAWS


def information_floor(scenario, curve=False):
    """The fewest looks any estimator could need (the module's docstring), as a
    :class:`FloorResult`; with ``curve`` its probability curve too.

    Raises:
        ValueError: for a task without the estimator's model (:func:`applies`).
    """
    if not applies(scenario):
        raise ValueError(
            f"the information floor needs a kinematic task with the estimator's model, not the {scenario.task.label}"
        )
    sigma, source = image_noise(scenario)
    max_looks = int(min(scenario.stop.max_steps, MAX_LOOKS))
    needed = math.ceil(PASS_PROBABILITY * DRAWS)
    looks, factors = None, []
    for done, information in _information_chunks(scenario, sigma, max_looks):
        chunk, possible = _factors(scenario, pose_information(information, scenario.task.maths.pose_size))
        factors.extend(chunk)
        for index, factor in enumerate(chunk):
            if possible[index] and _passing(scenario, factor, needed) >= needed:
                looks = done + index + 1
                break
        if looks is not None:
            break
    probabilities = ()
    if curve:
        shown = looks if looks is not None else min(max_looks, CURVE_LOOKS)
        probabilities = tuple(
            0.0 if factor is None else _passing(scenario, factor) / DRAWS for factor in factors[:shown]
        )
    return FloorResult(
        looks=looks,
        max_looks=max_looks,
        noise_px=sigma,
        noise_source=source,
        camera_step=float(scenario.policy.first_direction * scenario.camera.step),
        probability_curve=probabilities,
    )


def floor_summary(scenario):
    """analysis.json's ``information_floor``: :meth:`FloorResult.as_dict` with the curve, or
    ``{"applicable": False, "reason": ...}`` for a task without the estimator's model."""
    if not applies(scenario):
        return {
            "applicable": False,
            "reason": f"the floor needs a kinematic task with the estimator's model of its images, not the "
            f"{scenario.task.label}",
        }
    return information_floor(scenario, curve=True).as_dict()


def describe(summary):
    """One line of :func:`floor_summary`'s dictionary (``partial-servo analyse`` logs it)."""
    if not summary["applicable"]:
        return f"not applicable ({summary['reason']})"
    looks = f"{summary['looks']} looks" if summary["reached"] else f"not reached within {summary['max_looks']} looks"
    return (
        f"{looks}: the stop rule passes with probability >= {summary['pass_probability']:g} under the "
        f"Cramer-Rao bound (image noise {summary['noise_px']:g} px, from {summary['noise_source']})"
    )
