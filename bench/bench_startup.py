"""Benchmark: the wall time of ``partial-servo simulate diagrams/rod_3d.yaml --out DIR`` (the
default rod task, figures included) against importing numpy and pydrake alone, each in a fresh
interpreter, on this machine.

    .venv/bin/python bench/bench_startup.py [--out out/bench] [--repeats 5] [--scenario diagrams/rod_3d.yaml]
                                            [--before-src /tmp/before/src]

Commands, timed from outside (``subprocess.run``, wall clock), interleaved round-robin so that
a change in the machine's load touches them all alike; min and median of ``--repeats``:

- ``python``: ``python -c pass`` (the interpreter's own start);
- ``baseline``: ``import numpy, pydrake.systems.framework, pydrake.systems.analysis``: the
  pydrake modules a kinematic simulate needs (the issue's "import pydrake and numpy alone";
  the target: simulate <= 2 x this);
- ``baseline_all``: ``import numpy, pydrake.all`` (every pydrake module; issue 34's target:
  simulate, figures included, <= 2 x this);
- ``simulate``: the console script ``partial-servo simulate SCENARIO --out TMP`` (as a user runs it);
- ``simulate_no_figures``: the same with ``--no-figures`` (summary.json and trajectory.csv);
- ``simulate_long``: the same with ``--set policy.name=static``: 2,000 steps that never converge
  (a static camera cannot), so the Theorem 1 check of summary.json and trajectory.csv covers
  2,000 steps (the issue's second target: at most 2 x ``simulate``);
- ``simulate_before`` (with ``--before-src DIR``): ``python -m partial_servo.cli simulate ...``
  with ``PYTHONPATH=DIR``, another copy of the package's ``src`` (e.g. ``git archive HEAD src |
  tar -x -C /tmp/before``), for a before/after comparison in the same interleaved runs.

Then a phase breakdown of one run in a fresh interpreter (medians over the repeats): the
baseline imports, the package's modules, loading the scenario, the simulation (build and run),
summary and trajectory, the figure modules' import (matplotlib), drawing and writing the figures,
one after another in one process (the command itself imports matplotlib in its figure process
while it simulates: :class:`partial_servo.report.figure_writer.FigureProcess`, so its wall time
is less than their sum); and the largest cumulative entries of ``python -X importtime`` of the
simulate's own process. Prints the times and the ratios, writes OUT/bench_startup.json.
"""

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from benchkit import write_result

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SCENARIO = os.path.join("diagrams", "rod_3d.yaml")
TARGET_RATIO = 2.0

BASELINE = "import numpy, pydrake.systems.framework, pydrake.systems.analysis"
BASELINE_ALL = "import numpy, pydrake.all"

# One run, timed phase by phase in its own interpreter; prints a JSON line.
PHASES = r"""
import json, os, sys, time
t = [time.perf_counter()]
import numpy, pydrake.systems.framework, pydrake.systems.analysis
t.append(time.perf_counter())
from partial_servo.cli import main  # noqa: F401  (the command line's own module)
from partial_servo import pipeline
from partial_servo.report import outputs
from partial_servo.scenario import load_scenario
t.append(time.perf_counter())
scenario = load_scenario(sys.argv[1])
t.append(time.perf_counter())
record = pipeline.run(scenario)
t.append(time.perf_counter())
out = sys.argv[2]
os.makedirs(out, exist_ok=True)
outputs.write_run(record, out, stage=False, draw_figures=False)
t.append(time.perf_counter())
with outputs.drawing():  # as write_run draws (the cyclic collector paused)
    import partial_servo.report.plotting  # noqa: F401  (matplotlib's Figure and Agg canvas)
    from partial_servo.report.figure_writer import write_figures
    t.append(time.perf_counter())
    makers, lazy = outputs.figure_makers(record)
    write_figures(makers, out, processes=2 if lazy else 1)
t.append(time.perf_counter())
names = ["import numpy + pydrake (baseline)", "import partial_servo (cli, pipeline, outputs, scenario)",
         "load the scenario", "simulate (build + run)", "summary.json + trajectory.csv",
         "import the figure modules (matplotlib)", "draw and write the figures"]
print(json.dumps({"phases": dict(zip(names, [b - a for a, b in zip(t, t[1:])])),
                  "simulation_s": record.timing["simulation_s"], "build_s": record.timing["build_s"]}))
"""


def console_script():
    """The venv's ``partial-servo`` beside this interpreter (else ``python -m partial_servo.cli``)."""
    script = os.path.join(os.path.dirname(sys.executable), "partial-servo")
    return [script] if os.path.exists(script) else [sys.executable, "-m", "partial_servo.cli"]


def wall(command, env=None):
    start = time.perf_counter()
    done = subprocess.run(
        command, cwd=ROOT, capture_output=True, text=True, env=None if env is None else {**os.environ, **env}
    )
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"failed ({done.returncode}): {' '.join(command)}\n{done.stderr}")
    return elapsed, done


def stats(values):
    return {"min_s": min(values), "median_s": statistics.median(values), "runs_s": values}


def import_tops(scenario, out, count=12):
    """The largest cumulative times of ``-X importtime`` for the simulate: [(module, ms, depth)]."""
    command = [sys.executable, "-X", "importtime", "-m", "partial_servo.cli", "simulate", scenario, "--out", out]
    _, done = wall(command)
    rows = []
    for line in done.stderr.splitlines():
        match = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)", line)
        if match:
            rows.append((match.group(4), int(match.group(2)) / 1000.0, len(match.group(3)) // 2))
    top_level = sorted((row for row in rows if row[2] == 0), key=lambda row: -row[1])[:count]
    return [{"module": name, "cumulative_ms": round(ms, 1)} for name, ms, _ in top_level]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--out", default=os.path.join(ROOT, "out", "bench"), help="folder of bench_startup.json (default out/bench)"
    )
    parser.add_argument("--repeats", type=int, default=5, help="timed runs of each command (default 5)")
    parser.add_argument("--scenario", default=SCENARIO, help=f"the scenario simulated (default {SCENARIO})")
    parser.add_argument(
        "--before-src",
        metavar="DIR",
        help="also time the simulate of the package in DIR (PYTHONPATH=DIR python -m partial_servo.cli)",
    )
    args = parser.parse_args()
    scratch = tempfile.mkdtemp(prefix="bench-startup-")
    try:
        run_out = os.path.join(scratch, "run")
        commands = {
            "python": [sys.executable, "-c", "pass"],
            "baseline": [sys.executable, "-c", BASELINE],
            "baseline_all": [sys.executable, "-c", BASELINE_ALL],
            "simulate": console_script() + ["simulate", args.scenario, "--out", run_out],
            "simulate_no_figures": console_script() + ["simulate", args.scenario, "--out", run_out, "--no-figures"],
            "simulate_long": console_script()
            + ["simulate", args.scenario, "--out", run_out, "--set", "policy.name=static", "--quiet"],
        }
        envs = {}
        if args.before_src:
            commands["simulate_before"] = [
                sys.executable,
                "-m",
                "partial_servo.cli",
                "simulate",
                args.scenario,
                "--out",
                run_out,
            ]
            commands["simulate_long_before"] = commands["simulate_before"] + ["--set", "policy.name=static", "--quiet"]
            for name in ("simulate_before", "simulate_long_before"):
                envs[name] = {"PYTHONPATH": os.path.abspath(args.before_src)}
        for name, command in commands.items():  # warm the file cache and the bytecode once
            wall(command, envs.get(name))
        times = {name: [] for name in commands}
        phases = []
        for _ in range(args.repeats):
            for name, command in commands.items():
                times[name].append(wall(command, envs.get(name))[0])
            shutil.rmtree(run_out, ignore_errors=True)
            _, done = wall([sys.executable, "-c", PHASES, args.scenario, os.path.join(scratch, "phases")])
            phases.append(json.loads(done.stdout.strip().splitlines()[-1]))
            shutil.rmtree(os.path.join(scratch, "phases"), ignore_errors=True)
        tops = import_tops(args.scenario, os.path.join(scratch, "importtime"))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)

    results = {name: stats(values) for name, values in times.items()}
    phase_names = list(phases[0]["phases"])
    breakdown = {name: statistics.median(p["phases"][name] for p in phases) for name in phase_names}
    ratios = {}
    for name in [name for name in commands if name.startswith("simulate")]:
        for base in ("baseline", "baseline_all"):
            ratios[f"{name} / {base}"] = {key: results[name][key] / results[base][key] for key in ("min_s", "median_s")}
    target = ratios["simulate / baseline"]["median_s"]
    target_all = ratios["simulate / baseline_all"]["median_s"]
    for long, default in (("simulate_long", "simulate"), ("simulate_long_before", "simulate_before")):
        if long in results:
            ratios[f"{long} / {default}"] = {
                key: results[long][key] / results[default][key] for key in ("min_s", "median_s")
            }
    long_ratio = ratios["simulate_long / simulate"]["median_s"]
    report = {
        "scenario": args.scenario,
        "repeats": args.repeats,
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "commands": {name: " ".join(command) for name, command in commands.items()},
        "wall": results,
        "ratios": ratios,
        "before_src": os.path.abspath(args.before_src) if args.before_src else None,
        "target": {
            "ratio": TARGET_RATIO,
            "against": "baseline",
            "measured_median_ratio": target,
            "met": target <= TARGET_RATIO,
        },
        "target_pydrake_all": {
            "ratio": TARGET_RATIO,
            "against": "baseline_all",
            "measured_median_ratio": target_all,
            "met": target_all <= TARGET_RATIO,
        },
        "long_run_target": {
            "ratio": TARGET_RATIO,
            "against": "simulate",
            "measured_median_ratio": long_ratio,
            "met": long_ratio <= TARGET_RATIO,
        },
        "phases_median_s": breakdown,
        "simulation_s_median": statistics.median(p["simulation_s"] for p in phases),
        "importtime_top_level": tops,
    }

    print(f"wall time, fresh interpreters ({args.repeats} runs each, interleaved; min / median):")
    for name, result in results.items():
        print(f"  {name:22s} {result['min_s']:6.3f} / {result['median_s']:6.3f} s")
    print("ratios (min / median):")
    for name, ratio in ratios.items():
        print(f"  {name:40s} {ratio['min_s']:5.2f} / {ratio['median_s']:5.2f}")
    print(
        f"target: simulate <= {TARGET_RATIO:g} x baseline ({BASELINE!r}): "
        f"{'met' if report['target']['met'] else 'NOT met'} ({target:.2f} x, medians)"
    )
    print(
        f"target (issue 34): simulate <= {TARGET_RATIO:g} x baseline_all ({BASELINE_ALL!r}): "
        f"{'met' if report['target_pydrake_all']['met'] else 'NOT met'} ({target_all:.2f} x, medians)"
    )
    print(
        f"target: a 2,000-step static run <= {TARGET_RATIO:g} x the default simulate: "
        f"{'met' if report['long_run_target']['met'] else 'NOT met'} ({long_ratio:.2f} x, medians)"
    )
    print("phases of one run (medians, in-process; the interpreter's own start is apart):")
    for name, seconds in breakdown.items():
        print(f"  {name:58s} {seconds:6.3f} s")
    print("largest top-level imports of the simulate (-X importtime, cumulative):")
    for row in tops:
        print(f"  {row['module']:58s} {row['cumulative_ms']:7.1f} ms")
    write_result(args.out, "bench_startup.json", report)


if __name__ == "__main__":
    main()
