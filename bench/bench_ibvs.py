"""Benchmark: time per iteration of the IBVS loop (diagrams/ibvs_4points.yaml, ViSP's
tutorial-ibvs-4pts) as the project's Drake diagram, as the pipeline's whole run (the monitor and
the loggers sampled once per period), as the numpy twin, and as ViSP's own loop when its peer is
built (sh bench/peers/build.sh; docs/IBVS.md), on this machine.

    .venv/bin/python bench/bench_ibvs.py [--out out/bench] [--steps 2000] [--repeats 3]

Prints the numbers and writes them to OUT/bench_ibvs.json.
"""

import argparse
import functools
import json
import os
import platform
import subprocess

from benchkit import best_of, write_result
from pydrake.systems.analysis import Simulator

from partial_servo.diagrams.ibvs import build_ibvs_diagram
from partial_servo.maths import ibvs
from partial_servo.pipeline import run
from partial_servo.scenario import load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(HERE, "..", "diagrams", "ibvs_4points.yaml")
PEER = os.path.join(HERE, "peers", "build", "ibvs_4pts_visp")


def diagram_seconds_per_step(scenario, steps, repeats):
    """Best s/step of Simulator.AdvanceTo over ``steps`` periods of the IBVS diagram (no monitor,
    no logging: the loggers are forced-publish only)."""
    best = float("inf")
    for _ in range(repeats):  # the build and Initialize outside the timing
        simulator = Simulator(build_ibvs_diagram(scenario, log=False).diagram)
        simulator.Initialize()
        advance = functools.partial(simulator.AdvanceTo, steps * scenario.camera.period)
        best = min(best, best_of(1, advance)[0] / steps)
    return best


def pipeline_seconds_per_step(scenario, repeats):
    """Best s/step of pipeline.run to convergence (the monitor samples every logger each period)."""
    records = [run(scenario) for _ in range(repeats)]  # the pipeline times its own simulation
    return min(record.wall_time_s / record.step.size for record in records), records[-1].step.size


def numpy_seconds_per_step(scenario, repeats):
    """Best s/step of the numpy twin (:func:`partial_servo.maths.ibvs.servo_loop`) to convergence."""
    task = scenario.task

    def one():
        return ibvs.servo_loop(
            task.object_points(),
            task.initial_pose(),
            task.goal_pose(),
            scenario.controller.lam,
            scenario.camera.period,
            task.interaction,
            scenario.stop.eps,
            scenario.stop.max_steps,
            scenario.controller.rank_tolerance,
        )

    fastest, _, result = best_of(repeats, one)
    return fastest / (result["steps"] + 1), result["steps"] + 1


def visp_seconds_per_step(repeats):
    """ViSP's loop (the peer's best of ``repeats`` runs), or None when the peer is not built."""
    if not os.path.exists(PEER):
        return None
    output = subprocess.run([PEER, "--repeats", str(max(repeats, 20))], capture_output=True, text=True, check=True)
    result = json.loads(output.stdout)
    return result["seconds_per_iteration"], result["steps"] + 1, result["visp_version"]


def cpu_model():
    """The processor's model name (Linux's /proc/cpuinfo), else the platform's word for it."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as stream:
            for line in stream:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench", help="folder for bench_ibvs.json (default out/bench)")
    parser.add_argument("--steps", type=int, default=2000, help="periods of the bare Drake diagram run (default 2000)")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats of each; the best is kept (default 3)")
    args = parser.parse_args()
    scenario = load_scenario(SCENARIO)
    diagram = diagram_seconds_per_step(scenario, args.steps, args.repeats)
    pipeline, pipeline_steps = pipeline_seconds_per_step(scenario, args.repeats)
    numpy, numpy_steps = numpy_seconds_per_step(scenario, args.repeats)
    visp = visp_seconds_per_step(args.repeats)
    result = {
        "processor": cpu_model(),
        "scenario": "diagrams/ibvs_4points.yaml",
        "diagram_seconds_per_step": diagram,
        "diagram_steps": args.steps,
        "pipeline_seconds_per_step": pipeline,
        "pipeline_steps": pipeline_steps,
        "numpy_seconds_per_step": numpy,
        "numpy_steps": numpy_steps,
        "diagram_over_numpy": diagram / numpy,
    }
    print(f"Drake diagram (Simulator)  : {1e6 * diagram:9.1f} us/step ({args.steps} steps)")
    print(f"pipeline.run (monitor+logs): {1e6 * pipeline:9.1f} us/step ({pipeline_steps} steps)")
    print(f"numpy twin                 : {1e6 * numpy:9.1f} us/step ({numpy_steps} steps)")
    if visp is not None:
        result.update(
            {
                "visp_seconds_per_step": visp[0],
                "visp_steps": visp[1],
                "visp_version": visp[2],
                "diagram_over_visp": diagram / visp[0],
            }
        )
        print(f"{'ViSP ' + visp[2] + ' (C++ peer)':27s}: {1e6 * visp[0]:9.1f} us/step ({visp[1]} steps)")
    else:
        print("ViSP peer not built (sh bench/peers/build.sh): left out")
    write_result(args.out, "bench_ibvs.json", result)


if __name__ == "__main__":
    main()
