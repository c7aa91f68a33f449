"""What every benchmark script shares (their folder is on sys.path when they run): the record of
the machine and of the source the numbers were measured on, the result file, the best of
repeated timings, and the random starts the estimator's benchmarks draw.

- :func:`machine_record`: Python, drake and numpy versions, the platform, the CPUs this process
  may use, the load average when the record is made.
- :func:`source_fingerprint`: the source's git HEAD and a hash of its ``src/`` as it is on disk
  (``src/`` may be edited while a benchmark runs).
- :func:`write_result`: the result dictionary as JSON in ``--out``, with the machine and the
  source added (``machine``, ``source``), written whole (a temporary file renamed into place).
- :func:`best_of`: the fastest of ``repeats`` timings of a callable, all of them, its value.
- :func:`uniform_starts`: the ``--set`` overrides of random starts of the rod task (the pose
  error, the camera angle, the calibration errors), one distribution for every script.
"""

import hashlib
import importlib.metadata
import json
import os
import platform
import subprocess
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _version(name):
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine_record():
    """{"python", "drake", "numpy", "platform", "cpus", "load_average"} of this process."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count()
    return {
        "python": platform.python_version(),
        "drake": _version("drake"),
        "numpy": _version("numpy"),
        "platform": f"{platform.system()} {platform.machine()} ({platform.node()})",
        "cpus": cpus,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def source_fingerprint(root=ROOT):
    """{"git_head", "src_sha256"} of the checkout at ``root`` (git HEAD, or None outside git)."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        head = None
    digest = hashlib.sha256()
    for folder, _, files in sorted(os.walk(os.path.join(root, "src"))):
        for name in sorted(files):
            if name.endswith((".py", ".yaml")):
                path = os.path.join(folder, name)
                digest.update(os.path.relpath(path, root).encode())
                with open(path, "rb") as stream:
                    digest.update(stream.read())
    return {"git_head": head, "src_sha256": digest.hexdigest()}


def write_result(out, filename, result, quiet=False):
    """Write ``result`` (a JSON-able dict) as ``out/filename`` with ``machine`` and ``source``
    added (where the result has no such key), whole or not at all; print and return its path."""
    os.makedirs(out, exist_ok=True)
    record = {"machine": machine_record(), "source": source_fingerprint(), **result}
    path = os.path.join(out, filename)
    handle, temporary = tempfile.mkstemp(prefix=f".{filename}.", dir=out)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            json.dump(record, stream, indent=2)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.remove(temporary)
        raise
    if not quiet:
        print(f"wrote {path}")
    return path


def add_set_option(parser, example="controller.gain=adaptive"):
    """The scenario overrides of a bench script: ``--set KEY=VALUE``, repeatable (into ``args.set``)."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"a scenario key set in every run (VALUE is YAML), e.g. {example}; repeatable",
    )


def best_of(repeats, call, clock=time.perf_counter):
    """(the least seconds, every one, the last value returned) of ``repeats`` calls of ``call()``
    timed by ``clock`` (wall time; ``time.process_time`` for CPU time)."""
    times, value = [], None
    for _ in range(max(1, repeats)):
        start = clock()
        value = call()
        times.append(clock() - start)
    return min(times), times, value


# The rod task's random starts of the estimator's benchmarks (bench_floor, bench_estimator,
# bench_looks): the pose error P = (X, Y, Z) [m] and (dalpha, dbeta) [1], the camera's angle
# [rad] and the relative calibration errors of r and f, each uniform in +-its half-width.
STARTS = {"position": 0.08, "slope": 0.4, "theta": 1.0, "calibration": 0.15}


def uniform_starts(rng, count, position=None, slope=None, theta=None, calibration=None):
    """``count`` dicts of ``--set`` overrides (task.p0, camera.theta0, calibration.r_error,
    calibration.f_error) drawn from numpy Generator ``rng``, the half-widths :data:`STARTS`'s
    unless given; the draws in this order for each start."""
    widths = {
        "position": STARTS["position"] if position is None else position,
        "slope": STARTS["slope"] if slope is None else slope,
        "theta": STARTS["theta"] if theta is None else theta,
        "calibration": STARTS["calibration"] if calibration is None else calibration,
    }
    starts = []
    for _ in range(count):
        position_part = rng.uniform(-widths["position"], widths["position"], 3)
        slope_part = rng.uniform(-widths["slope"], widths["slope"], 2)
        starts.append(
            {
                "task.p0": [float(v) for v in [*position_part, *slope_part]],
                "camera.theta0": float(rng.uniform(-widths["theta"], widths["theta"])),
                "calibration.r_error": float(rng.uniform(-widths["calibration"], widths["calibration"])),
                "calibration.f_error": float(rng.uniform(-widths["calibration"], widths["calibration"])),
            }
        )
    return starts
