"""Benchmark: one estimating step (the multi-view estimator's update, the estimating controller,
the active policy; a batch of one, float) on diagrams/rod_3d_fewest_looks.yaml.

    .venv/bin/python bench/bench_estimator.py [--out out/bench] [--steps 200] [--starts 20] [--repeats 3]
                                              [--seed 2026] [--before-src /tmp/before/src]

Routes, each timed in its own interpreter, interleaved round-robin over the repeats so that a
change in the machine's load touches them alike:

- ``closed``: this source (closed-form derivatives on floats, Gauss-Newton stopping early);
- ``autodiff``: this source with ``estimator.derivatives: autodiff`` (the AutoDiffXd route on
  floats, every Gauss-Newton iteration: the estimator's numbers before);
- ``before`` (with ``--before-src DIR``): another copy of the package's ``src`` with
  ``PYTHONPATH=DIR`` (e.g. ``git archive 218c0c6 src | tar -x -C /tmp/before``).

Two regimes: ``converged``, the file as it is for ``--steps`` looks without stopping (noise-free,
exact calibration: the estimate is confident after 2 looks, then each image confirms it), and
``looks``, ``--starts`` runs from the random starts of bench/bench_looks.py's default set (r, f
errors in +-15 %, 0.5 px noise, the start and theta0 drawn) until convergence. For each:

- ``diagram``: the wall time of each look-and-move step of the diagram, driven as
  :func:`partial_servo.pipeline.run` drives it (``AdvanceTo`` the next look, then the loggers'
  forced publish), per step; and ``run``: ``RunRecord.timing["simulation_s"]`` / rows of whole
  ``pipeline.run`` calls;
- ``maths``: the estimating functions the three systems call, replayed on the arguments a
  diagram run gave them: ``update`` and ``is_confident`` (MultiViewEstimator), ``predict`` (its
  update), ``choose_camera_step`` (ActiveCameraPolicy); per estimating step, wall and process
  (CPU) time.

The diagram evaluates the estimator once a look (the pixel noise is one draw per image:
:class:`partial_servo.systems.PixelNoise`), so ``diagram`` is one estimating step a look with
the framework's share; ``maths`` is the estimating step alone.
Last, ``batched``: the numpy twin's (:func:`partial_servo.analysis.numpy_loop.run_batch`) time per
run and look, the same estimator batched over N = 1, 16, 256 and 1,024 runs.
Prints median and p95 [ms] per step and writes OUT/estimator.json.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from benchkit import uniform_starts, write_result

HERE = os.path.dirname(os.path.abspath(__file__))
ROD = os.path.join(HERE, "..", "diagrams", "rod_3d_fewest_looks.yaml")
ROUTES = ("closed", "autodiff")
TARGET_MS = 0.5


def looks_starts(count, seed):
    """bench_looks.py's default set: ``count`` {dotted path: value} random starts."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    return [
        {**uniform_starts(rng, 1)[0], "camera.pixel_noise": 0.5, "camera.seed": int(rng.integers(0, 2**31 - 1))}
        for _ in range(count)
    ]


def diagram_steps(scenario, stop_at_convergence):
    """Wall time [s] of each look of the diagram, driven as pipeline.run drives it."""
    from pydrake.systems.analysis import Simulator

    from partial_servo.pipeline import build

    built = build(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    loggers = [(logger, logger.GetMyContextFromRoot(context)) for logger in built.loggers.values()]
    period, offset = scenario.camera.period, built.sample_offset
    simulator.Initialize()
    times = []
    for j in range(1, scenario.stop.max_steps + 1):
        began = time.perf_counter()
        simulator.AdvanceTo(j * period + offset)
        for logger, logger_context in loggers:
            logger.ForcedPublish(logger_context)
        times.append(time.perf_counter() - began)
        if stop_at_convergence:
            sample = {
                name: logger.GetLog(c).data()[:, -1] for (name, logger), (_, c) in zip(built.loggers.items(), loggers)
            }
            if built.done(sample):
                break
    return times


def recorded_calls(scenario):
    """The arguments of each (update, is_confident, choose_camera_step) call of a diagram run:
    one estimating step each, one a look."""
    from partial_servo.maths import estimating
    from partial_servo.pipeline import run

    names = ("update", "is_confident", "choose_camera_step")
    calls = {name: [] for name in names}
    originals = {name: getattr(estimating, name) for name in names}

    def recorder(name):
        def call(*args):
            calls[name].append(args)
            return originals[name](*args)

        return call

    for name in names:
        setattr(estimating, name, recorder(name))
    try:
        run(scenario, stop_at_convergence=False)
    finally:
        for name, function in originals.items():
            setattr(estimating, name, function)
    return list(zip(*(calls[name] for name in names)))


def maths_steps(calls):
    """(wall [s], process [s]) of each estimating step: update and is_confident (the estimator's
    output), predict (its update; on the policy's arguments: the posterior and the move) and
    choose_camera_step (the policy)."""
    from partial_servo.maths import estimating

    wall, cpu = [], []
    for update, confident, choose in calls:
        began, began_cpu = time.perf_counter(), time.process_time()
        estimating.update(*update)
        estimating.is_confident(*confident)
        estimating.predict(*choose[:4])
        estimating.choose_camera_step(*choose)
        wall.append(time.perf_counter() - began)
        cpu.append(time.process_time() - began_cpu)
    return wall, cpu


def worker(route, steps, starts, seed):
    """One route's measurements (this interpreter's package: PYTHONPATH decides)."""
    from partial_servo.pipeline import run
    from partial_servo.scenario import load_scenario, variant

    rod = load_scenario(ROD)
    if route == "autodiff":  # the AutoDiffXd route on floats, every Gauss-Newton iteration
        rod = variant(rod, {"estimator.derivatives": "autodiff"})
    regimes = {
        "converged": [(variant(rod, {"stop.max_steps": steps}), False)],
        "looks": [(variant(rod, {**start, "stop.max_steps": 60}), True) for start in looks_starts(starts, seed)],
    }
    out = {}
    for regime, scenarios in regimes.items():
        result = {"diagram_s": [], "run_s_per_row": [], "maths_wall_s": [], "maths_cpu_s": [], "looks": []}
        for scenario, stop in scenarios:
            result["diagram_s"] += diagram_steps(scenario, stop)
            record = run(scenario, stop_at_convergence=stop)
            result["run_s_per_row"].append(record.timing["simulation_s"] / record.step.size)
            result["looks"].append(int(record.steps))
            calls = recorded_calls(variant(scenario, {"stop.max_steps": record.step.size - 1}) if stop else scenario)
            wall, cpu = maths_steps(calls)
            result["maths_wall_s"] += wall
            result["maths_cpu_s"] += cpu
        out[regime] = result
    return out


def batched_steps(sizes, seed, looks=30):
    """{N: ms per run and look} of the numpy twin (:func:`partial_servo.analysis.numpy_loop.run_batch`,
    the same estimator batched over N runs) on ``looks`` looks from N random starts of the
    default set (0.5 px; starts within +-8 cm and +-0.4 in slope, theta0 within +-1 rad)."""
    from partial_servo.analysis.numpy_loop import run_batch
    from partial_servo.scenario import load_scenario, variant

    scenario = variant(load_scenario(ROD), {"camera.pixel_noise": 0.5})
    rng = np.random.default_rng(seed)
    out = {}
    for count in sizes:
        p0 = np.concatenate([rng.uniform(-0.08, 0.08, (count, 3)), rng.uniform(-0.4, 0.4, (count, 2))], axis=1)
        theta0 = rng.uniform(-1.0, 1.0, count)
        began = time.perf_counter()
        run_batch(scenario, p0=p0, theta0=theta0, steps=looks)
        out[count] = 1e3 * (time.perf_counter() - began) / (looks * count)
    return out


def summary(values):
    values = 1e3 * np.asarray(values)
    return {
        "median_ms": float(np.median(values)),
        "p95_ms": float(np.percentile(values, 95)),
        "mean_ms": float(np.mean(values)),
        "count": int(values.size),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench", help="folder for estimator.json (default out/bench)")
    parser.add_argument("--steps", type=int, default=200, help="looks of the converged regime (default 200)")
    parser.add_argument("--starts", type=int, default=20, help="random starts of the looks regime (default 20)")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved repeats of each route (default 3)")
    parser.add_argument("--seed", type=int, default=2026, help="seed of the random starts (default 2026)")
    parser.add_argument("--before-src", help="another copy of src to time as the route 'before'")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--result", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        with open(args.result, "w", encoding="utf-8") as stream:
            json.dump(worker(args.worker, args.steps, args.starts, args.seed), stream)
        return

    root = os.path.abspath(os.path.join(HERE, ".."))
    routes = {route: os.path.join(root, "src") for route in ROUTES}
    if args.before_src:
        routes["before"] = os.path.abspath(args.before_src)
    pooled = {route: {} for route in routes}
    began = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        for repeat in range(args.repeats):
            for route, src in routes.items():
                result = os.path.join(folder, f"{route}_{repeat}.json")
                command = [sys.executable, os.path.abspath(__file__), "--worker", route, "--result", result]
                command += ["--steps", str(args.steps), "--starts", str(args.starts), "--seed", str(args.seed)]
                subprocess.run(command, check=True, env={**os.environ, "PYTHONPATH": src})
                with open(result, encoding="utf-8") as stream:
                    for regime, values in json.load(stream).items():
                        for key, entries in values.items():
                            pooled[route].setdefault(regime, {}).setdefault(key, []).extend(entries)
                print(f"repeat {repeat + 1}/{args.repeats}: {route} done", flush=True)

    results = {}
    for route, regimes in pooled.items():
        results[route] = {}
        for regime, values in regimes.items():
            results[route][regime] = {
                "diagram_step": summary(values["diagram_s"]),
                "run_per_row": summary(values["run_s_per_row"]),
                "maths_step_wall": summary(values["maths_wall_s"]),
                "maths_step_cpu": summary(values["maths_cpu_s"]),
                "looks_median": float(np.median(values["looks"])),
            }
    print(f"\nper look-and-move step [ms], median / p95 (target: the estimating step <= {TARGET_MS} ms)")
    print(f"  {'route':10s} {'regime':10s} {'diagram':>15s} {'run/row':>9s} {'maths wall':>15s} {'maths cpu':>15s}")
    for route, regimes in results.items():
        for regime, r in regimes.items():
            print(
                f"  {route:10s} {regime:10s} {r['diagram_step']['median_ms']:7.3f} / {r['diagram_step']['p95_ms']:6.3f}"
                f" {r['run_per_row']['median_ms']:9.3f}"
                f" {r['maths_step_wall']['median_ms']:7.3f} / {r['maths_step_wall']['p95_ms']:6.3f}"
                f" {r['maths_step_cpu']['median_ms']:7.3f} / {r['maths_step_cpu']['p95_ms']:6.3f}"
            )
    for regime in ("converged", "looks"):
        for other in [route for route in results if route != "closed"]:
            ratios = [
                results[other][regime][key]["median_ms"] / results["closed"][regime][key]["median_ms"]
                for key in ("diagram_step", "maths_step_cpu")
            ]
            print(f"  {regime}: {other} / closed = {ratios[0]:.1f}x (diagram), {ratios[1]:.1f}x (maths, cpu)")
    batched = batched_steps((1, 16, 256, 1024), args.seed)
    print("numpy twin, batched: ms per run and look " + ", ".join(f"N={n}: {ms:.3f}" for n, ms in batched.items()))
    wall = time.perf_counter() - began
    print(f"wall time {wall:.1f} s; load average {os.getloadavg()}")
    output = {
        "load_average_at_end": os.getloadavg(),
        "before_src": routes.get("before"),
        "scenario": "diagrams/rod_3d_fewest_looks.yaml",
        "steps": args.steps,
        "starts": args.starts,
        "repeats": args.repeats,
        "seed": args.seed,
        "target_ms": TARGET_MS,
        "results": results,
        "twin_batched_ms_per_run_look": batched,
        "wall_time_s": wall,
    }
    write_result(args.out, "estimator.json", output)


if __name__ == "__main__":
    main()
