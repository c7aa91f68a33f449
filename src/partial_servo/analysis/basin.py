"""Convergence-basin maps: the looks to converge from a dense grid of starts over two pose
coordinates (``partial-servo analyse FILE --basin X,Z``), the batch twin's caller.

Every grid point is a start P0 (the scenario's ``task.p0`` with the two coordinates replaced)
run by the paper's loop on the batch twin's fast path
(:func:`partial_servo.analysis.numpy_loop.run_batch`, :mod:`partial_servo.analysis.batch_kernels`)
for at most ``stop.max_steps`` looks, each chunk until all its starts have converged. Two checks
come with the map:

- **round-off**: the grid is run again from P0 + delta (delta = 1e-12 of each span, both
  coordinates); a start whose looks change is *round-off sensitive*. The paper's rule chooses
  the camera's direction by the sign of an estimate that has converged to round-off once the
  error it reads is ~1e-14 m (docs/MATHEMATICS.md, "Round-off decides the paper rule's slow
  tail"): there the count of looks is not a property of the start, and the map says so;
- **the diagram**: a seeded sample of grid points is simulated with the Drake diagram
  (:func:`partial_servo.pipeline.run`); its looks are compared with the twin's (-1: not
  converged). A start the diagram refuses (not measurable from ``camera.theta0``: the scenario's
  check; the twin runs it, its camera turning until it sees the object) is recorded with the
  reason under ``refused`` and not compared.
"""

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from partial_servo.analysis import batch_kernels
from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.scenario import ScenarioError, variant

_logger = logging.getLogger(__name__)

DEFAULT_GRID = 1000  # points per axis: 1,000,000 starts
MAX_GRID = 4000
ROUNDOFF = 1e-12  # the perturbation of the round-off check, relative to each span
DEFAULT_CHECKS = 12  # grid points simulated with the diagram
# Larger chunks than the twin's default: a chunk drops its converged starts as it goes, and the
# slow tail's few starts per chunk cost a step's fixed overhead each (docs/PERFORMANCE.md).
CHUNK_SIZE = 20000


@dataclass
class Basin:
    """A basin map. ``looks`` (nb, na): looks to converge from the start (a_i, b_j), -1 where
    not converged within ``steps``; ``sensitive`` (nb, na): the looks change under the
    round-off perturbation; ``checks``: [{a, b, twin, diagram}] of the diagram's sample."""

    coordinates: tuple
    a: np.ndarray
    b: np.ndarray
    looks: np.ndarray
    sensitive: np.ndarray
    steps: int
    policy: str
    theta0: float
    checks: list = field(default_factory=list)
    timing: dict = field(default_factory=dict)

    def summary(self):
        """The map in numbers (basin.json)."""
        converged = self.looks >= 0
        looks = self.looks[converged]
        ran = [check for check in self.checks if "refused" not in check]
        agree = sum(check["twin"] == check["diagram"] for check in ran)
        return {
            "coordinates": list(self.coordinates),
            "span": [[float(self.a[0]), float(self.a[-1])], [float(self.b[0]), float(self.b[-1])]],
            "grid": [int(self.a.size), int(self.b.size)],
            "starts": int(self.looks.size),
            "policy": self.policy,
            "theta0": self.theta0,
            "max_looks": self.steps,
            "converged_fraction": float(converged.mean()),
            "looks_median": float(np.median(looks)) if looks.size else None,
            "looks_p95": float(np.percentile(looks, 95)) if looks.size else None,
            "looks_max": int(looks.max()) if looks.size else None,
            "roundoff_perturbation": ROUNDOFF,
            "roundoff_sensitive_fraction": float(self.sensitive.mean()),
            "diagram_check": {
                "points": len(self.checks),
                "ran": len(ran),
                "agree": int(agree),
                "refused": len(self.checks) - len(ran),
                "samples": self.checks,
            },
            "timing": self.timing,
        }


def parse_coordinates(text, task):
    """ "X,Z" -> the two pose indices of ``task`` (a scenario's task block), by label."""
    labels = list(task.maths.pose_labels)
    names = [part.strip() for part in (text or "").split(",")]
    if len(names) != 2 or names[0] == names[1] or not all(name in labels for name in names):
        raise ScenarioError(
            f"--basin {text!r}: expected two different pose coordinates of the {task.label} ({', '.join(labels)}), "
            "e.g. --basin " + ",".join(labels[:2])
        )
    return tuple(labels.index(name) for name in names)


def parse_grid(text):
    """ "1000" or "800x600" -> (points along a, points along b)."""
    try:
        parts = [int(part) for part in str(text).lower().split("x")]
    except ValueError:
        raise ScenarioError(f"--grid {text!r}: expected N or NxM points (whole numbers)") from None
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or not all(2 <= part <= MAX_GRID for part in parts):
        raise ScenarioError(f"--grid {text!r}: expected N or NxM with 2 <= N, M <= {MAX_GRID}")
    return tuple(parts)


def parse_span(text):
    """ "LOW:HIGH,LOW:HIGH" -> ((low, high), (low, high))."""
    try:
        spans = [tuple(float(value) for value in part.split(":")) for part in text.split(",")]
    except ValueError:
        raise ScenarioError(f"--span {text!r}: expected LOW:HIGH,LOW:HIGH (numbers)") from None
    if len(spans) != 2 or not all(len(s) == 2 and np.all(np.isfinite(s)) and s[0] < s[1] for s in spans):
        raise ScenarioError(f"--span {text!r}: expected LOW:HIGH,LOW:HIGH with LOW < HIGH, finite")
    return tuple(spans)


def default_span(scenario, index):
    """(-2 |p0_i|, 2 |p0_i|), at least +-0.05 for a position and +-0.2 for a slope."""
    task = scenario.task
    least = 0.05 if index < task.maths.position_size else 0.2
    half = max(2.0 * abs(float(task.p0[index])), least)
    return (-half, half)


def _starts(scenario, indices, a, b, shift=0.0):
    A, B = np.meshgrid(a + shift * (a[-1] - a[0]), b + shift * (b[-1] - b[0]))
    p0 = np.tile(np.asarray(scenario.task.p0, dtype=float), (A.size, 1))
    p0[:, indices[0]], p0[:, indices[1]] = A.ravel(), B.ravel()
    return p0


def basin_map(scenario, indices, grid=(DEFAULT_GRID, DEFAULT_GRID), spans=None, checks=DEFAULT_CHECKS, seed=0):
    """The basin map of ``scenario`` over the pose coordinates ``indices`` (two ints).

    Args:
        grid: (points along the first coordinate, along the second).
        spans: ((low, high), (low, high)) of the two coordinates (default :func:`default_span`).
        checks: grid points to simulate with the diagram (seeded by ``seed``).

    Raises:
        ScenarioError: where the fast path does not apply (the estimating loop, fixed cameras,
            the robot cell: ``batch_kernels.unsupported_reason``).
    """
    reason = batch_kernels.unsupported_reason(scenario)
    if reason is not None:
        raise ScenarioError(f"--basin runs the paper's loop on the batch twin, which does not apply: {reason}")
    spans = spans or tuple(default_span(scenario, index) for index in indices)
    a, b = (np.linspace(low, high, count) for (low, high), count in zip(spans, grid))
    steps = scenario.stop.max_steps
    timing = {}
    start = time.perf_counter()
    result = run_batch(
        scenario, p0=_starts(scenario, indices, a, b), steps=steps, until_converged=True, chunk_size=CHUNK_SIZE
    )
    timing["map_s"] = time.perf_counter() - start
    _logger.info("basin: %d starts in %.1f s", a.size * b.size, timing["map_s"])
    start = time.perf_counter()
    shifted = run_batch(
        scenario,
        p0=_starts(scenario, indices, a, b, ROUNDOFF),
        steps=steps,
        until_converged=True,
        chunk_size=CHUNK_SIZE,
    )
    timing["roundoff_check_s"] = time.perf_counter() - start
    looks = result.steps.reshape(b.size, a.size)
    sensitive = shifted.steps.reshape(b.size, a.size) != looks
    samples = []
    if checks:
        from partial_servo.pipeline import run

        start = time.perf_counter()
        rng = np.random.default_rng(seed)
        for flat in rng.choice(looks.size, size=min(checks, looks.size), replace=False):
            row, column = divmod(int(flat), a.size)
            p0 = list(scenario.task.p0)
            p0[indices[0]], p0[indices[1]] = float(a[column]), float(b[row])
            sample = {"a": float(a[column]), "b": float(b[row]), "twin": int(looks[row, column])}
            try:
                record = run(variant(scenario, {"task.p0": p0}, warn=False))
            except ScenarioError as error:  # a start the camera cannot see: the diagram refuses it
                sample.update(diagram=-1, refused=" ".join(str(error).split()))
            else:
                sample["diagram"] = int(record.steps) if record.converged else -1
            sample["roundoff_sensitive"] = bool(sensitive[row, column])
            samples.append(sample)
        timing["diagram_check_s"] = time.perf_counter() - start
    labels = scenario.task.maths.pose_labels
    return Basin(
        coordinates=(labels[indices[0]], labels[indices[1]]),
        a=a,
        b=b,
        looks=looks,
        sensitive=sensitive,
        steps=steps,
        policy=scenario.policy.name,
        theta0=float(scenario.camera.theta0),
        checks=samples,
        timing=timing,
    )
