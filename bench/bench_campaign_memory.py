"""Benchmark: the memory of a long campaign's workers, and whether it finishes.

    .venv/bin/python bench/bench_campaign_memory.py [--trials 10000] [--workers 2] [--out out/bench]

Runs ``partial-servo campaign diagrams/campaigns/rod_3d_policies.yaml --trials N`` (four runs a
trial) on a local cluster in a child process, from the Python of this interpreter's venv, and
samples once a second, with psutil, the resident memory of every process below it: the client
(with the scheduler), each Dask worker, and each worker's trial process
(:mod:`partial_servo.campaign.worker`). Prints, and writes to OUT/bench_campaign_memory.json:

- the peak RSS of each worker process, of each worker together with its trial process (the
  issue's "every worker below 2 GB"), and of the client;
- the wall time, runs a second, the exit status and the rows written;
- the Python and Drake it ran on.
"""

import argparse
import importlib.metadata
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

import psutil
from benchkit import write_result

HERE = os.path.dirname(os.path.abspath(__file__))
CAMPAIGN = os.path.join(HERE, "..", "diagrams", "campaigns", "rod_3d_policies.yaml")
MIB = 1024.0 * 1024.0


def classify(process, client_pid):
    """'client', 'worker' (a Dask worker process) or 'trial' (a worker's child), or None."""
    try:
        if process.pid == client_pid:
            return "client"
        command = " ".join(process.cmdline())
        parent = process.parent()
        parent_command = " ".join(parent.cmdline()) if parent else ""
    except psutil.Error:
        return None
    if "multiprocessing" in command and "spawn_main" in command:
        if parent is not None and parent.pid == client_pid:
            return "worker"
        if "spawn_main" in parent_command:
            return "trial"
    return None


def sample(client_pid):
    """{pid: (kind, parent pid, rss bytes)} of the campaign's processes now."""
    found = {}
    try:
        root = psutil.Process(client_pid)
        processes = [root, *root.children(recursive=True)]
    except psutil.Error:
        return found
    for process in processes:
        kind = classify(process, client_pid)
        if kind is None:
            continue
        try:
            found[process.pid] = (kind, process.ppid(), process.memory_info().rss)
        except psutil.Error:
            pass
    return found


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=10000, help="trials (four runs each)")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes")
    parser.add_argument("--campaign", default=CAMPAIGN, help="the campaign file")
    parser.add_argument("--out", default="out/bench", help="folder for bench_campaign_memory.json")
    args = parser.parse_args()
    executable = os.path.join(os.path.dirname(sys.executable), "partial-servo")
    folder = tempfile.mkdtemp(prefix="bench-campaign-memory-")
    command = [
        executable,
        "campaign",
        args.campaign,
        "--trials",
        str(args.trials),
        "--workers",
        str(args.workers),
        "--out",
        os.path.join(folder, "out"),
        "--quiet",
    ]
    print("running:", " ".join(command), flush=True)
    peaks = {"client": 0, "worker": {}, "trial": {}, "worker_with_trial": {}}
    trial_processes = set()
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    last_report = start
    try:
        while process.poll() is None:
            now = sample(process.pid)
            by_worker = {}
            for pid, (kind, parent, rss) in now.items():
                if kind == "client":
                    peaks["client"] = max(peaks["client"], rss)
                elif kind == "worker":
                    peaks["worker"][pid] = max(peaks["worker"].get(pid, 0), rss)
                    by_worker[pid] = by_worker.get(pid, 0) + rss
                else:
                    trial_processes.add(pid)
                    peaks["trial"][pid] = max(peaks["trial"].get(pid, 0), rss)
                    by_worker[parent] = by_worker.get(parent, 0) + rss
            for pid, rss in by_worker.items():
                peaks["worker_with_trial"][pid] = max(peaks["worker_with_trial"].get(pid, 0), rss)
            if time.perf_counter() - last_report > 60:
                last_report = time.perf_counter()
                table = os.path.join(folder, "out", "results.csv")
                rows = sum(1 for _ in open(table)) - 1 if os.path.exists(table) else 0
                print(
                    f"{last_report - start:7.0f} s: {rows} rows; now "
                    + ", ".join(f"worker {pid} {rss / MIB:.0f} MiB" for pid, rss in sorted(by_worker.items())),
                    flush=True,
                )
            time.sleep(1.0)
        _, err = process.communicate()
        wall = time.perf_counter() - start
        table = os.path.join(folder, "out", "results.csv")
        rows = sum(1 for _ in open(table)) - 1 if os.path.exists(table) else 0
    finally:
        if process.poll() is None:
            process.kill()
        shutil.rmtree(folder, ignore_errors=True)
    result = {
        "campaign": os.path.relpath(args.campaign),
        "trials": args.trials,
        "workers": args.workers,
        "exit_status": process.returncode,
        "stderr_tail": err.strip().splitlines()[-3:],
        "rows": rows,
        "runs_expected": 4 * args.trials,
        "wall_s": wall,
        "runs_per_s": rows / wall,
        "peak_client_mib": peaks["client"] / MIB,
        "peak_worker_mib": max(peaks["worker"].values(), default=0) / MIB,
        "peak_trial_process_mib": max(peaks["trial"].values(), default=0) / MIB,
        "peak_worker_with_trial_process_mib": max(peaks["worker_with_trial"].values(), default=0) / MIB,
        "worker_processes": len(peaks["worker"]),
        "trial_processes": len(trial_processes),
        "python": platform.python_version(),
        "drake": importlib.metadata.version("drake"),
    }
    for key, value in result.items():
        print(f"{key}: {value:.1f}" if isinstance(value, float) else f"{key}: {value}")
    write_result(args.out, "bench_campaign_memory.json", result)
    return 0 if process.returncode == 0 and rows == 4 * args.trials else 1


if __name__ == "__main__":
    sys.exit(main())
