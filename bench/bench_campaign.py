"""Benchmark: the campaign engine's overhead per kinematic trial, and 2 workers against 1.

    .venv/bin/python bench/bench_campaign.py [--trials 50] [--out out/bench]

Runs the first --trials trials of diagrams/campaigns/rod_3d_policies.yaml (all four variants:
kinematic 3-D rod runs of 10 to 500 looks) three ways in one process: in-process, one trial
after another (the trials' own time); then through :func:`partial_servo.campaign.runner.
run_campaign` on a warm LocalCluster of 1 worker and of 2 workers (the clusters are started and
their workers have imported pydrake before the clock starts; the results table is written as
in a real campaign). Prints, and writes to OUT/bench_campaign.json:

- the engine's overhead per trial with 2 workers, (2 x wall - sum of the trials' own times) /
  runs, as a fraction of the mean trial time (target <= 10 %);
- the throughput of 2 workers over 1 (target >= 1.7).
"""

import argparse
import os
import shutil
import tempfile
import time

from benchkit import write_result

from partial_servo.campaign import load_campaign
from partial_servo.campaign.runner import TABLE, make_client, read_table, run_campaign, run_trial

HERE = os.path.dirname(os.path.abspath(__file__))
CAMPAIGN = os.path.join(HERE, "..", "diagrams", "campaigns", "rod_3d_policies.yaml")


def in_process(campaign):
    total = 0.0
    run_trial(
        campaign.scenario_text, 0, next(iter(campaign.variants)), campaign.overrides(0, next(iter(campaign.variants)))
    )
    for trial in range(campaign.trials):
        for name in campaign.variants:
            total += run_trial(campaign.scenario_text, trial, name, campaign.overrides(trial, name))["wall_s"]
    return total


def on_cluster(campaign, workers):
    """(wall seconds, sum of the trials' own seconds) of the campaign on a warm cluster."""
    client, cluster = make_client(workers=workers)
    folder = tempfile.mkdtemp(prefix="bench-campaign-")
    try:
        warm = [
            client.submit(run_trial, campaign.scenario_text, 0, name, campaign.overrides(0, name), pure=False)
            for name in campaign.variants
            for _ in range(workers)
        ]
        client.gather(warm)
        start = time.perf_counter()
        run_campaign(campaign, os.path.join(folder, "out"), progress=False, client=client)
        wall = time.perf_counter() - start
        rows, _ = read_table(os.path.join(folder, "out", TABLE))
        return wall, sum(float(r["wall_s"]) for r in rows)
    finally:
        client.close()
        cluster.close()
        shutil.rmtree(folder, ignore_errors=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=50, help="trials of the campaign (default 50; 4 runs each)")
    parser.add_argument("--out", default="out/bench", help="folder for bench_campaign.json (default out/bench)")
    args = parser.parse_args()
    campaign = load_campaign(CAMPAIGN, trials=args.trials)
    runs = campaign.trials * len(campaign.variants)
    serial = in_process(campaign)
    wall_1, own_1 = on_cluster(campaign, 1)
    wall_2, own_2 = on_cluster(campaign, 2)
    mean_trial = own_2 / runs
    overhead = (2.0 * wall_2 - own_2) / runs
    result = {
        "campaign": "diagrams/campaigns/rod_3d_policies.yaml",
        "runs": runs,
        "in_process_s": serial,
        "mean_trial_s_in_process": serial / runs,
        "one_worker_wall_s": wall_1,
        "two_workers_wall_s": wall_2,
        "mean_trial_s_on_two_workers": mean_trial,
        "overhead_per_trial_s": overhead,
        "overhead_fraction": overhead / mean_trial,
        "throughput_two_over_one": wall_1 / wall_2,
        "targets": "overhead_fraction <= 0.10, throughput_two_over_one >= 1.7",
    }
    print(
        f"{runs} runs: in process {serial:.2f} s ({1000 * serial / runs:.1f} ms a run); 1 worker {wall_1:.2f} s, "
        f"2 workers {wall_2:.2f} s"
    )
    print(
        f"  engine overhead per run with 2 workers: {1000 * overhead:.2f} ms = {100 * overhead / mean_trial:.1f} % "
        f"of a run's {1000 * mean_trial:.1f} ms (target <= 10 %)"
    )
    print(f"  throughput 2 workers / 1 worker: {wall_1 / wall_2:.2f} (target >= 1.7)")
    return write_result(args.out, "bench_campaign.json", result)


if __name__ == "__main__":
    main()
