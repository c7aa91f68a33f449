"""Benchmark: look-and-move steps per second of the kinematic 3-D diagram (Drake Simulator)
and of the vectorised numpy batch (10,000 initial poses), on this machine.

    .venv/bin/python bench/bench_kinematic.py [--out out/bench] [--steps 2000] [--batch 10000]

Prints both numbers and their ratio, and writes them to OUT/bench_kinematic.json.
"""

import argparse
import json
import os
import platform
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from partial_servo.kinematic_diagram import build_kinematic_diagram
from partial_servo.numpy_loop import run_batch
from partial_servo.scenario import load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(HERE, "..", "diagrams", "rod_3d.yaml")


def diagram_steps_per_second(scenario, steps, repeats):
    """Steps/s of Simulator.AdvanceTo over ``steps`` periods of the kinematic diagram (no
    monitor: the loggers, sampled by the pipeline's monitor, stay idle)."""
    best = 0.0
    for _ in range(repeats):
        diagram = build_kinematic_diagram(scenario).diagram
        simulator = Simulator(diagram)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(steps * scenario.camera.period)
        best = max(best, steps / (time.perf_counter() - start))
    return best


def batch_steps_per_second(scenario, batch, steps, repeats, seed=0):
    """Sum over the batch of steps/s for ``batch`` random initial poses around the scenario's."""
    rng = np.random.default_rng(seed)
    p0 = np.asarray(scenario.task.p0) * rng.uniform(-1.0, 1.0, (batch, scenario.task.maths.pose_size))
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        result = run_batch(scenario, p0=p0, steps=steps)
        best = max(best, batch * steps / (time.perf_counter() - start))
    return best, float(np.mean(result.steps >= 0))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench", help="folder for bench_kinematic.json (default out/bench)")
    parser.add_argument("--steps", type=int, default=2000,
                        help="look-and-move steps of the Drake diagram run (default 2000)")
    parser.add_argument("--batch", type=int, default=10000,
                        help="initial poses in the numpy batch (default 10000)")
    parser.add_argument("--batch-steps", type=int, default=100,
                        help="look-and-move steps of the numpy batch (default 100)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="timed repeats of each; the best is kept (default 3)")
    args = parser.parse_args()
    scenario = load_scenario(SCENARIO)
    diagram_rate = diagram_steps_per_second(scenario, args.steps, args.repeats)
    batch_rate, converged = batch_steps_per_second(scenario, args.batch, args.batch_steps, args.repeats)
    result = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}",
        "scenario": "diagrams/rod_3d.yaml",
        "diagram_steps_per_second": diagram_rate,
        "diagram_steps": args.steps,
        "batch_size": args.batch,
        "batch_steps": args.batch_steps,
        "batch_steps_per_second": batch_rate,
        "batch_converged_fraction": converged,
        "batch_over_diagram": batch_rate / diagram_rate,
    }
    print(f"kinematic 3-D diagram : {diagram_rate:10.0f} look-and-move steps/s")
    print(f"numpy batch of {args.batch:5d}: {batch_rate:10.0f} steps/s (summed over the batch; "
          f"{100 * converged:.1f}% converged in {args.batch_steps} steps)")
    print(f"ratio batch / diagram : {batch_rate / diagram_rate:10.1f}")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_kinematic.json"), "w", encoding="utf-8") as stream:
        json.dump(result, stream, indent=2)


if __name__ == "__main__":
    main()
