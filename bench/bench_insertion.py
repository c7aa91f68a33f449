"""Benchmark: the default robot-cell insertion (640x480 images) on this machine.

    .venv/bin/python bench/bench_insertion.py [--out out/bench]

Prints the wall time, the wall time per look-and-move step split into render, image
measurement, arm motion (IK) and plant simulation (with the framework's overhead), the number
of renders and the real-time factor, and writes them to OUT/bench_insertion.json.
"""

import argparse
import json
import os
import platform
import time

from partial_servo.cell_diagram import run_insertion
from partial_servo.scenario import load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(HERE, "..", "diagrams", "rod_insertion.yaml")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    args = parser.parse_args()
    scenario = load_scenario(SCENARIO)
    start = time.perf_counter()
    record, _ = run_insertion(scenario, progress=False)
    wall = time.perf_counter() - start
    summary = record.summary
    result = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}",
        "scenario": "diagrams/rod_insertion.yaml", "image": [scenario.width, scenario.height],
        "inserted": summary["inserted"], "steps": int(record.step.size), "wall_time_s": wall,
        "renders": summary["renders"], "simulated_time_s": summary["simulated_time_s"],
        "real_time_factor": summary["real_time_factor"], "per_step_s": summary["time_per_step_s"],
    }
    print(f"insertion: inserted={summary['inserted']} after {record.step.size} look-and-move steps, "
          f"{summary['renders']} renders, wall {wall:.2f} s (build included), "
          f"{summary['simulated_time_s']:.1f} s simulated, real-time factor {summary['real_time_factor']:.1f}")
    for key, value in result["per_step_s"].items():
        print(f"  per step {key:32s} {1000 * value:8.2f} ms")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_insertion.json"), "w", encoding="utf-8") as stream:
        json.dump(result, stream, indent=2)


if __name__ == "__main__":
    main()
