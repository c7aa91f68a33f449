"""Benchmark: what the station + controller split costs per image, against another checkout.

    git worktree add /tmp/one-diagram 48a480d     # the last commit with the cell as one diagram
    .venv/bin/python bench/bench_cell_split.py --baseline /tmp/one-diagram [--rounds 4] [--repeats 3] [--out out/bench]

Runs the robot cell's scenarios (``diagrams/rod_insertion.yaml``, ``rod_insertion_tight.yaml``,
``rod_insertion_fewest_looks.yaml``) with :func:`partial_servo.pipeline.run`, in this checkout
and in the ``--baseline`` checkout (its ``src`` and ``models`` on ``PYTHONPATH``, this venv's
Python), one process per checkout and round, the two checkouts alternating round by round so
that the machine's drift falls on both alike. Each process runs each scenario ``--repeats`` times
and keeps the fastest look: the simulation's time per look-and-move step, in CPU seconds of the
process (``time.process_time``: the time the machine gave this process, which a shared
machine's other load disturbs less than the wall clock). Prints, per scenario, the fastest look
of each checkout over all rounds and their ratio (this / baseline), and the median over the
rounds of each round's ratio (the two processes of a round ran back to back: a paired
comparison, robust to the machine's slower spells), and writes them to
OUT/bench_cell_split.json. Without ``--baseline`` it times this checkout alone.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

from benchkit import write_result

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SCENARIOS = ("rod_insertion", "rod_insertion_tight", "rod_insertion_fewest_looks")

# Run in each checkout's own process: the fastest look of each scenario [CPU s], as JSON.
PROBE = """
import json, logging, sys, time
logging.disable(logging.WARNING)
time.perf_counter = time.process_time  # the pipeline times its phases with perf_counter
from partial_servo.pipeline import run
from partial_servo.scenario import load_scenario
repeats, names = int(sys.argv[1]), sys.argv[2:]
looks = {}
for name in names:
    scenario = load_scenario(f"diagrams/{name}.yaml")
    best = None
    for _ in range(repeats):
        record = run(scenario)
        look = record.timing["simulation_s"] / record.step.size
        best = look if best is None else min(best, look)
    looks[name] = {"look_s": best, "looks": int(record.step.size)}
print(json.dumps(looks))
"""


def probe(checkout, repeats, names):
    """{scenario: {look_s, looks}} of one process in ``checkout`` (None: this one)."""
    env = dict(os.environ)
    cwd = ROOT
    if checkout is not None:
        cwd = os.path.abspath(checkout)
        # The checkout's package and its models (installed as partial_servo_models).
        packages = tempfile.mkdtemp(prefix="bench-cell-split-")
        os.symlink(os.path.join(cwd, "models"), os.path.join(packages, "partial_servo_models"))
        env["PYTHONPATH"] = os.pathsep.join([os.path.join(cwd, "src"), packages])
    result = subprocess.run(
        [sys.executable, "-c", PROBE, str(repeats), *names], cwd=cwd, env=env, capture_output=True, text=True
    )
    if result.returncode != 0:
        raise SystemExit(f"bench_cell_split: the probe failed in {cwd}: {result.stderr.strip().splitlines()[-1:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="a checkout to compare with (e.g. a git worktree of an earlier commit)")
    parser.add_argument("--rounds", type=int, default=4, help="alternating rounds (default 4)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each scenario per round (default 3)")
    parser.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated diagrams/*.yaml names")
    parser.add_argument("--out", default="out/bench", help="folder for bench_cell_split.json (default out/bench)")
    args = parser.parse_args()
    names = [name for name in args.scenarios.split(",") if name]
    checkouts = {"this": None} if args.baseline is None else {"baseline": args.baseline, "this": None}
    rounds = {label: [] for label in checkouts}
    for k in range(max(args.rounds, 1)):
        for label, checkout in checkouts.items():
            rounds[label].append(probe(checkout, args.repeats, names))
            looks = ", ".join(f"{n} {1e3 * rounds[label][-1][n]['look_s']:.2f} ms" for n in names)
            print(f"round {k + 1}: {label}: {looks}")
    result = {
        "method": "CPU seconds (time.process_time) of the simulation per look-and-move step; the fastest of "
        f"{args.repeats} runs per process, then the fastest over {args.rounds} alternating rounds",
        "baseline": args.baseline,
        "scenarios": {},
    }
    for name in names:
        entry = {label: min(r[name]["look_s"] for r in runs) for label, runs in rounds.items()}
        entry["looks"] = {label: runs[-1][name]["looks"] for label, runs in rounds.items()}
        if "baseline" in entry:
            entry["ratio"] = entry["this"] / entry["baseline"]
            paired = [a[name]["look_s"] / b[name]["look_s"] for a, b in zip(rounds["this"], rounds["baseline"])]
            entry["paired_ratios"] = paired
            entry["median_paired_ratio"] = statistics.median(paired)
        result["scenarios"][name] = entry
        ratio = (
            f", {100 * (entry['ratio'] - 1):+.1f} % (median of the rounds' ratios "
            f"{100 * (entry['median_paired_ratio'] - 1):+.1f} %)"
            if "ratio" in entry
            else ""
        )
        print(
            f"{name}: this {1e3 * entry['this']:.2f} ms a look"
            + (f", baseline {1e3 * entry['baseline']:.2f} ms{ratio}" if "baseline" in entry else "")
        )
    write_result(args.out, "bench_cell_split.json", result)


if __name__ == "__main__":
    main()
