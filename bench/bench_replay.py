"""Benchmark: a replay of a recorded run's images against their simulation, and what the LCM
seam costs a simulation.

    .venv/bin/python bench/bench_replay.py [--looks 100] [--repeats 3] [--out out/bench]

For ``diagrams/rod_insertion.yaml`` (and ``--scenario``), with ``stop.max_steps = --looks`` and no
stop at convergence (so the run takes exactly that many images):

- ``one_diagram_s``: the one Diagram's simulation (``cell.interface: simulated``);
- ``lcm_s``: the two Diagrams over ``memq://`` in lock step, recording every message
  (``cell.interface: lcm``, :func:`partial_servo.pipeline.run_over_lcm`);
- ``replay_s``: the controller's side alone on that recording's sensor messages
  (:func:`partial_servo.cell.replay.replay`), which must reproduce the recorded commands
  (its largest difference is printed);

each the fastest of ``--repeats``, in CPU seconds of this process (``time.process_time``), the
simulation's time only (not the build). Prints the ratios replay / simulation (the issue's
target: under 2) and LCM / one Diagram, and writes them to OUT/bench_replay.json.
"""

import argparse
import logging
import os
import sys
import time

from benchkit import write_result

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenario", default=os.path.join(ROOT, "diagrams", "rod_insertion.yaml"), help="a robot cell's scenario"
    )
    parser.add_argument("--looks", type=int, default=100, help="images of the run (stop.max_steps; default 100)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each, the fastest kept (default 3)")
    parser.add_argument("--out", default=os.path.join(ROOT, "out", "bench"), help="folder of bench_replay.json")
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    time.perf_counter = time.process_time  # the pipeline and the replay time their phases with it
    from partial_servo.cell.replay import replay
    from partial_servo.pipeline import run, run_over_lcm
    from partial_servo.scenario import load_scenario

    overrides = [f"stop.max_steps={args.looks}"]
    one, seam, again = [], [], []
    difference = images = None
    for _ in range(args.repeats):
        record = run(load_scenario(args.scenario, overrides), stop_at_convergence=False)
        one.append(record.timing["simulation_s"])
        events = []
        scenario = load_scenario(args.scenario, overrides + ["cell.interface=lcm"])
        record = run_over_lcm(scenario, stop_at_convergence=False, lcm_events=events)
        seam.append(record.timing["simulation_s"])
        result = replay(scenario, events)
        again.append(result.timing["replay_s"])
        difference, images = result.max_difference(), result.images
    results = {
        "scenario": os.path.relpath(args.scenario, ROOT),
        "looks": args.looks,
        "images_replayed": images,
        "one_diagram_s": min(one),
        "lcm_s": min(seam),
        "replay_s": min(again),
        "replay_over_simulation": min(again) / min(seam),
        "replay_over_one_diagram": min(again) / min(one),
        "lcm_over_one_diagram": min(seam) / min(one),
        "replay_max_difference": difference,
        "repeats": args.repeats,
    }
    for key, value in results.items():
        print(f"{key:>26}: {value:.4g}" if isinstance(value, float) else f"{key:>26}: {value}")
    write_result(args.out, "bench_replay.json", results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
