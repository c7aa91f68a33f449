"""Benchmark: the numpy twin's two paths, per trial-step, at 10,000 and 1,000,000 initial poses.

    .venv/bin/python bench/bench_batch.py [--out out/bench] [--steps 100] [--general-steps-1m 10]
                                          [--repeats 3] [--pixel-noise 0.0] [--skip-general-1m]

The scenario is diagrams/rod_3d.yaml (the paper's rod task, weak perspective, time-sharing
camera); the initial pose errors are ``task.p0 * uniform(-1, 1)`` entry by entry, as in
bench/bench_kinematic.py. It times ``run_batch(..., kernel="general")`` (the loop on the shared
pure functions: stacked points, batched pseudo-inverse) and ``kernel="fast"``
(:mod:`partial_servo.analysis.batch_kernels`) at both batch sizes and prints the time per trial-step
(wall time of ``run_batch`` / (N * steps), best of the repeats; CPU time beside it, the
steadier of the two on a shared machine), the general / fast ratios and the fast path's
1M / 10k ratio. All timings run in this one process, interleaved repeat by repeat, so that the
ratios compare runs under the same load; the fast path's 10k timing is of 100 runs back to
back, as much work as one of its 1M runs. The general path at 1M runs ``--general-steps-1m``
steps (default 10: about 3 us per trial-step, ~30 s a run) and only in the first repeat.

Memory: each path's 1M run is repeated for a few steps (``--memory-steps``, default 3: the peak
is reached in the first step) in a fresh subprocess, which reports its peak resident memory
(VmHWM) before and after the run and the run's peak of traced allocations (``tracemalloc``,
numpy's arrays included).

Writes everything to OUT/bench_batch.json. Progress goes to the log (stderr).
"""

import argparse
import json
import logging
import os
import resource
import subprocess
import sys
import time
import tracemalloc

import numpy as np
from benchkit import write_result

from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.scenario import load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(HERE, "..", "diagrams", "rod_3d.yaml")
SMALL, LARGE = 10_000, 1_000_000
MIB = 2.0**20

_logger = logging.getLogger("bench_batch")


def initial_errors(scenario, batch, seed=0):
    """(batch, p) pose errors task.p0 * uniform(-1, 1), as bench_kinematic.batch_steps_per_second."""
    rng = np.random.default_rng(seed)
    return np.asarray(scenario.task.p0) * rng.uniform(-1.0, 1.0, (batch, scenario.task.maths.pose_size))


def load(pixel_noise):
    return load_scenario(SCENARIO, [f"camera.pixel_noise={pixel_noise}"])


def time_run(scenario, p0, steps, kernel, count=1):
    """(wall, cpu) [us per trial-step] and the fraction converged of ``count`` run_batch calls
    timed back to back."""
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(count):
        result = run_batch(scenario, p0=p0, steps=steps, kernel=kernel)
    scale = 1e6 / (count * len(p0) * steps)
    return (
        (time.perf_counter() - wall) * scale,
        (time.process_time() - cpu) * scale,
        float(np.mean(result.steps >= 0)),
    )


def timings(scenario, runs, repeats):
    """Best per trial-step of each run: ``runs`` maps a name to (p0, steps, kernel, the repeats
    it takes part in, the run_batch calls timed together); every repeat goes through the runs
    in turn.

    Returns:
        {name: {"wall_us", "cpu_us", "converged", "steps", "batch", "calls", "repeats"}}.
    """
    best = {}
    for repeat in range(repeats):
        for name, (p0, steps, kernel, takes, count) in runs.items():
            if repeat >= takes:
                continue
            wall, cpu, converged = time_run(scenario, p0, steps, kernel, count)
            _logger.info("%-12s repeat %d: %.4f us per trial-step (wall), %.4f (cpu)", name, repeat + 1, wall, cpu)
            entry = best.setdefault(
                name,
                {"wall_us": np.inf, "cpu_us": np.inf, "steps": steps, "batch": len(p0), "calls": count, "repeats": 0},
            )
            entry.update(
                wall_us=min(entry["wall_us"], wall),
                cpu_us=min(entry["cpu_us"], cpu),
                converged=converged,
                repeats=entry["repeats"] + 1,
            )
    return best


def ratios(general, fast):
    """{"general_over_fast", "general_over_fast_cpu"}: the speed-up in wall and CPU time."""
    if general is None:
        return {"general_over_fast": None, "general_over_fast_cpu": None}
    return {
        "general_over_fast": general["wall_us"] / fast["wall_us"],
        "general_over_fast_cpu": general["cpu_us"] / fast["cpu_us"],
    }


def maxrss_mib():
    """Peak resident memory of this process so far [MiB]: VmHWM of /proc/self/status where there
    is one (ru_maxrss also counts the parent's memory at the fork), else ru_maxrss (KiB on Linux)."""
    try:
        with open("/proc/self/status", encoding="ascii") as stream:
            for line in stream:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def memory_worker(args):
    """One 1M run in this (fresh) process; prints its memory as JSON."""
    scenario = load(args.pixel_noise)
    p0 = initial_errors(scenario, LARGE)
    before = maxrss_mib()
    run_batch(scenario, p0=p0, steps=args.memory_steps, kernel=args.kernel)
    after = maxrss_mib()
    tracemalloc.start()
    run_batch(scenario, p0=p0, steps=args.memory_steps, kernel=args.kernel)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(
        json.dumps(
            {
                "kernel": args.kernel,
                "batch": LARGE,
                "steps": args.memory_steps,
                "maxrss_before_mib": before,
                "maxrss_mib": after,
                "maxrss_increase_mib": after - before,
                "tracemalloc_peak_mib": peak / MIB,
            }
        )
    )


def memory_of(kernel, args):
    command = [
        sys.executable,
        os.path.abspath(__file__),
        "--memory-worker",
        "--kernel",
        kernel,
        "--memory-steps",
        str(args.memory_steps),
        "--pixel-noise",
        str(args.pixel_noise),
    ]
    _logger.info("memory of the %s path at N=%d (%d steps) in a subprocess", kernel, LARGE, args.memory_steps)
    output = subprocess.run(command, check=True, capture_output=True, text=True)
    return json.loads(output.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench", help="folder for bench_batch.json (default out/bench)")
    parser.add_argument(
        "--steps", type=int, default=100, help="look-and-move steps per run (default 100, as bench_kinematic.py)"
    )
    parser.add_argument(
        "--general-steps-1m", type=int, default=10, help="steps of the general path's 1M run (default 10)"
    )
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats; the best is kept (default 3)")
    parser.add_argument("--memory-steps", type=int, default=3, help="steps of the 1M memory runs (default 3)")
    parser.add_argument(
        "--pixel-noise",
        type=float,
        default=0.0,
        help="camera.pixel_noise [px] of every run (default 0, the scenario's)",
    )
    parser.add_argument("--skip-general-1m", action="store_true", help="leave out the general path's 1M runs")
    parser.add_argument("--memory-worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--kernel", default="fast", help=argparse.SUPPRESS)
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", stream=sys.stderr)
    if args.memory_worker:
        memory_worker(args)
        return

    memory = {"fast": memory_of("fast", args)}
    if not args.skip_general_1m:
        memory["general"] = memory_of("general", args)
    scenario = load(args.pixel_noise)
    small, large = initial_errors(scenario, SMALL), initial_errors(scenario, LARGE)
    # The fast path's 10k runs go LARGE // SMALL at a time: as much work as one 1M run, so that
    # the 1M / 10k ratio compares runs of the same length under the same load.
    runs = {
        "general 10k": (small, args.steps, "general", args.repeats, 1),
        "fast 10k": (small, args.steps, "fast", args.repeats, LARGE // SMALL),
        "fast 1M": (large, args.steps, "fast", args.repeats, 1),
    }
    if not args.skip_general_1m:
        runs["general 1M"] = (large, args.general_steps_1m, "general", 1, 1)
    best = timings(scenario, runs, args.repeats)

    general_small, fast_small, fast_large = best["general 10k"], best["fast 10k"], best["fast 1M"]
    general_large = best.get("general 1M")
    result = {
        "scenario": "diagrams/rod_3d.yaml" + (f", pixel_noise {args.pixel_noise}" if args.pixel_noise else ""),
        "time_per_trial_step": "time of one run_batch / (N * steps) [us], best of the repeats; one process",
        "batch_10k": dict(general=general_small, fast=fast_small, **ratios(general_small, fast_small)),
        "batch_1m": dict(general=general_large, fast=fast_large, **ratios(general_large, fast_large)),
        "fast_1m_over_10k": fast_large["wall_us"] / fast_small["wall_us"],
        "fast_1m_over_10k_cpu": fast_large["cpu_us"] / fast_small["cpu_us"],
        "memory_1m": memory,
    }
    print(f"numpy batch twin, diagrams/rod_3d.yaml, {result['machine']}")
    print("us per trial-step, best of the repeats, wall (cpu):")
    print(
        f"  N = {SMALL:>9,d}: general {general_small['wall_us']:.4f} ({general_small['cpu_us']:.4f}), "
        f"fast {fast_small['wall_us']:.4f} ({fast_small['cpu_us']:.4f}), {args.steps} steps; general / fast "
        f"{result['batch_10k']['general_over_fast']:.1f} ({result['batch_10k']['general_over_fast_cpu']:.1f})"
    )
    general_text = (
        f"general {general_large['wall_us']:.4f} ({general_large['cpu_us']:.4f}) in {args.general_steps_1m} steps, "
        if general_large
        else ""
    )
    ratio_text = (
        f"; general / fast {result['batch_1m']['general_over_fast']:.1f} "
        f"({result['batch_1m']['general_over_fast_cpu']:.1f})"
        if general_large
        else ""
    )
    print(
        f"  N = {LARGE:>9,d}: {general_text}fast {fast_large['wall_us']:.4f} ({fast_large['cpu_us']:.4f}) in "
        f"{args.steps} steps{ratio_text}"
    )
    print(f"  fast path, 1M / 10k: {result['fast_1m_over_10k']:.3f} ({result['fast_1m_over_10k_cpu']:.3f})")
    for kernel, entry in memory.items():
        print(
            f"  memory of the {kernel} path at 1M: peak RSS {entry['maxrss_mib']:.0f} MiB "
            f"({entry['maxrss_before_mib']:.0f} before the run: imports and p0), "
            f"tracemalloc peak {entry['tracemalloc_peak_mib']:.0f} MiB"
        )
    write_result(args.out, "bench_batch.json", result)


if __name__ == "__main__":
    main()
