"""A campaign session's throughput: runs per second, per worker, and how busy the workers were;
and how many runs a Dask task makes (:func:`chunk_size`)
(issue 34: two workers should give twice one's throughput; docs/PERFORMANCE.md, "Campaigns that
scale with their workers"). The runner appends each session's numbers to the folder's
``timing.json``; the report (``report.json``: ``throughput``) reads them back."""

import json
import os

from partial_servo.files.output_folders import add_to_manifest, staged_file

TIMING = "timing.json"  # each session's throughput (session_throughput), for report.json
# Tasks of several runs (chunk_size): at least this many tasks a worker, at most so many runs a task.
TASKS_PER_WORKER = 20
MAX_RUNS_PER_TASK = 16


def session_throughput(workers, runs, busy_s, first_started_at, last_finished_at):
    """One session's throughput: ``runs`` runs on ``workers`` workers, the first started at
    ``first_started_at`` and the last finished at ``last_finished_at`` (UNIX time [s]; the
    cluster's start and the trial processes' imports before the first run are not in it),
    ``busy_s`` the sum of the runs' own times (``wall_s``).

    Returns:
        {"workers", "runs", "span_s", "runs_per_s", "runs_per_s_per_worker", "busy_fraction"
        (busy_s / (workers span_s): how much of the span the workers spent in runs), "busy_s"};
        the rates None where no run has its times (crash rows only).
    """
    span = (last_finished_at - first_started_at) if runs and first_started_at is not None else None
    rate = runs / span if span else None
    return {
        "workers": workers,
        "runs": runs,
        "span_s": span,
        "runs_per_s": rate,
        "runs_per_s_per_worker": rate / workers if rate and workers else None,
        "busy_fraction": busy_s / (workers * span) if span and workers else None,
        "busy_s": busy_s,
    }


def append_timing(out, throughput):
    """Add a session's throughput to ``out``/timing.json ({"sessions": [...]}, written whole)."""
    path = os.path.join(out, TIMING)
    sessions = read_timing(out)  # (a damaged file is replaced: it holds no result)
    with staged_file(path) as temp:
        with open(temp, "w", encoding="utf-8") as stream:
            json.dump({"sessions": sessions + [throughput]}, stream, indent=2)
    add_to_manifest(out, "campaign", [TIMING])


def read_timing(out):
    """The sessions of ``out``/timing.json (a list, oldest first; empty without the file)."""
    try:
        with open(os.path.join(out, TIMING), encoding="utf-8") as stream:
            sessions = json.load(stream).get("sessions", [])
    except (OSError, ValueError, AttributeError):
        return []
    return [session for session in sessions if isinstance(session, dict)]


def chunk_size(runs, workers):
    """Runs per Dask task: as many as leaves at least :data:`TASKS_PER_WORKER` tasks a worker,
    at most :data:`MAX_RUNS_PER_TASK`, at least 1. Each task costs the engine a few milliseconds
    on the scheduler, the worker and the client, and on a machine whose cores run the trials too
    that came to a tenth of a 2-worker campaign of 30 ms runs (docs/PERFORMANCE.md, "Campaigns
    that scale with their workers"); a few dozen tasks a worker keep the end balanced."""
    return max(1, min(MAX_RUNS_PER_TASK, runs // (TASKS_PER_WORKER * max(1, workers))))
