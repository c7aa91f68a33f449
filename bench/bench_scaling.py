"""Benchmark: a campaign's throughput on 1 and 2 workers against the same runs in one process
(issue 34: 2 workers at least 1.8 x one process), on the robot cell and on the kinematic rod.

    .venv/bin/python bench/bench_scaling.py [--campaign diagrams/campaigns/insertion_tight.yaml]
        [--trials 12] [--variant no_chamfer] [--workers 1,2] [--repeats 1] [--out out/bench]

Runs the campaign's first ``--trials`` trials of each ``--variant`` (default: all of the file's)
three ways: in this process, one run after another (:func:`partial_servo.campaign.trial.run_trial`,
after one warm-up run that is not counted: the imports); then by
:func:`partial_servo.campaign.runner.run_campaign` on a new LocalCluster of each ``--workers``
count, as ``partial-servo campaign`` runs it (trial processes and all). The cluster's throughput
is the session's (:func:`partial_servo.campaign.throughput.session_throughput`): runs over the
span from the first run's start to the last one's finish, so the cluster's start and the trial
processes' imports (a few seconds, once per campaign) are not in it; ``wall_s`` is the whole call.

``--repeats`` rounds, each of all three; the ratios are taken within a round (this machine's
speed drifts by 10-30 % from minute to minute) and their median is the result.

Prints, and writes to OUT/bench_scaling.json: runs per second in process and on each cluster,
per worker, the workers' busy fraction, and the ratios to one process and to one worker, per
round and their medians. The machine is shared: numbers from a loaded machine are not comparable.
"""

import argparse
import os
import shutil
import statistics
import tempfile
import time

from benchkit import write_result

HERE = os.path.dirname(os.path.abspath(__file__))
CAMPAIGN = os.path.join(HERE, "..", "diagrams", "campaigns", "insertion_tight.yaml")


def in_process(campaign, runs):
    """(runs per second, seconds) of ``runs`` [(trial, variant)] one after another here."""
    from partial_servo.campaign.trial import run_trial

    trial, name = runs[0]
    run_trial(campaign.scenario_source, trial, name, campaign.overrides(trial, name))  # warm-up
    start = time.perf_counter()
    for trial, name in runs:
        run_trial(campaign.scenario_source, trial, name, campaign.overrides(trial, name))
    seconds = time.perf_counter() - start
    return len(runs) / seconds, seconds


def on_cluster(campaign, workers):
    """run_campaign's result on a new LocalCluster of ``workers`` workers, with its wall time."""
    from partial_servo.campaign.runner import run_campaign

    folder = tempfile.mkdtemp(prefix="bench-scaling-")
    try:
        start = time.perf_counter()
        result = run_campaign(campaign, os.path.join(folder, "out"), workers=workers, progress=False)
        result["wall_s"] = time.perf_counter() - start
        return result
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", default=CAMPAIGN, help="the campaign file (default insertion_tight.yaml)")
    parser.add_argument("--trials", type=int, default=12, help="the campaign's first TRIALS trials (default 12)")
    parser.add_argument(
        "--variant", action="append", help="a variant to run (repeatable; default: every variant of the file)"
    )
    parser.add_argument("--workers", default="1,2", help="the cluster sizes, comma-separated (default 1,2)")
    parser.add_argument("--repeats", type=int, default=1, help="rounds of all three (default 1)")
    parser.add_argument("--out", default=os.path.join("out", "bench"), help="folder of bench_scaling.json")
    args = parser.parse_args()
    from partial_servo.campaign import load_campaign

    campaign = load_campaign(args.campaign, trials=args.trials)
    if args.variant:
        unknown = sorted(set(args.variant) - set(campaign.variants))
        if unknown:
            parser.error(f"--variant {', '.join(unknown)}: the campaign's variants are {', '.join(campaign.variants)}")
        campaign.variants = {name: campaign.variants[name] for name in args.variant}
    runs = [(trial, name) for trial in range(campaign.trials) for name in campaign.variants]
    sizes = [int(w) for w in args.workers.split(",")]
    print(f"{len(runs)} runs of {os.path.basename(args.campaign)} ({', '.join(campaign.variants)})")
    rounds = []
    for repeat in range(args.repeats):
        rate_here, seconds_here = in_process(campaign, runs)
        print(f"round {repeat + 1}: in process {rate_here:.3f} runs/s ({seconds_here:.1f} s)")
        clusters = {}
        for workers in sizes:
            result = on_cluster(campaign, workers)
            session = result["throughput"]
            clusters[workers] = {
                **session,
                "wall_s": result["wall_s"],
                "over_one_process": session["runs_per_s"] / rate_here,
            }
            print(
                f"  {workers} worker{'s' * (workers > 1)}: {session['runs_per_s']:.3f} runs/s "
                f"({session['runs_per_s_per_worker']:.3f} per worker, busy {100 * session['busy_fraction']:.0f} %), "
                f"{session['runs_per_s'] / rate_here:.2f} x one process; the call {result['wall_s']:.1f} s"
            )
        rounds.append({"in_process": {"runs_per_s": rate_here, "seconds": seconds_here}, "clusters": clusters})
    medians = {w: statistics.median(r["clusters"][w]["over_one_process"] for r in rounds) for w in sizes}
    report = {
        "load_average": list(os.getloadavg()),
        "campaign": os.path.relpath(args.campaign),
        "variants": list(campaign.variants),
        "runs": len(runs),
        "rounds": rounds,
        "median_over_one_process": medians,
        "target": "2 workers >= 1.8 x one process",
    }
    print("median over the rounds, x one process: " + ", ".join(f"{w} workers {m:.2f}" for w, m in medians.items()))
    if 1 in medians and 2 in medians:
        report["median_two_workers_over_one"] = statistics.median(
            r["clusters"][2]["runs_per_s"] / r["clusters"][1]["runs_per_s"] for r in rounds
        )
        print(f"  2 workers / 1 worker: {report['median_two_workers_over_one']:.2f}")
    write_result(args.out, "bench_scaling.json", report)


if __name__ == "__main__":
    main()
