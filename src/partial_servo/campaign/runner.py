"""Running a campaign on Dask distributed: one task per (trial, variant), results appended to a
table as they finish, resumable.

Engine: ``dask.distributed``. With no address, a ``LocalCluster`` of worker processes on this
machine (default one per core, one thread each, the scheduler and the workers bound to
127.0.0.1, the dashboard off unless asked for, then on 127.0.0.1); with ``scheduler`` an
existing cluster's address (``tcp://HOST:8786``; its workers need partial-servo installed).
Each trial is one task (:func:`partial_servo.campaign.trial.run_trial`; its warnings are in its
row, column ``warnings``, and logged here with the trial and variant, the first
:data:`WARNINGS_SHOWN` runs' of them). A task lost with its worker is rescheduled by
Dask's scheduler (``distributed.scheduler.allowed-failures``, 3 by default; after that the
trial is recorded as a crash, ``KilledWorker``). A trial that raises is never retried: the
trial function catches the error and returns a row that records it.

Each trial runs in a trial process of its worker, replaced after ``trials_per_process`` trials
(:mod:`partial_servo.campaign.worker`), so a worker's memory stays bounded whatever Drake leaks.
A cluster that makes no progress while runs are pending (no worker; every worker paused, as Dask
pauses one at its memory limit, or closing; running workers with nothing to process) for
``stall_seconds`` (30 s) is reported as :class:`CampaignStalled`: one line, the finished rows
kept, the campaign resumable.

The table is ``results.csv`` in the output folder, one row per (trial, variant), appended and
flushed as each finishes (a killed process loses no finished row; ``os.fsync`` at most once a
second and at the end, so a power cut loses at most the last second's). CSV rather than Parquet:
a CSV file can be appended a row at a time and stays readable after a kill (a torn last line is
dropped on resume), with no extra dependency; Parquet files are written whole (appending means
part files). Rerunning on the same folder resumes: the finished (trial, variant) pairs are
skipped, none is run twice. When every run is done the table is rewritten sorted by trial and
variant (a temporary file renamed over it), so it equals that of an uninterrupted run with the
same seed, column ``wall_s`` (the trial's own time) aside. ``campaign.json`` in the folder holds
the campaign's fingerprint: a folder started by another campaign file (or base scenario) is
refused. ``manifest.json`` lists the files the campaign wrote there
(:mod:`partial_servo.files.output_folders`): another command's folder is refused, and another command
replaces a campaign's folder only with ``--force``.
"""

import csv
import functools
import gc
import hashlib
import io
import json
import logging
import os
import time

from partial_servo.campaign.throughput import append_timing, chunk_size, session_throughput
from partial_servo.campaign.trial import LATER_COLUMNS, OUTCOME_COLUMNS, crash_row, run_trial, run_trials
from partial_servo.campaign.worker import TRIAL_EXECUTOR, TRIALS_PER_PROCESS, TrialProcesses
from partial_servo.files.output_folders import add_to_manifest, read_manifest
from partial_servo.scenario import ScenarioError

_logger = logging.getLogger(__name__)

TABLE = "results.csv"
FINGERPRINT = "campaign.json"  # the campaign's fingerprint (the folder's manifest.json is output_folders')


def columns(campaign):
    return ["trial", "variant", *campaign.distributions, *OUTCOME_COLUMNS]


def earlier_headers(names):
    """The headers a results table may have: this version's ``names`` and those of the earlier
    versions, without the newest of LATER_COLUMNS (none, the force limit, the wrist force,
    ``floor``, then ``warnings`` too)."""
    return [
        [name for name in names if name not in LATER_COLUMNS[count:]] for count in range(len(LATER_COLUMNS), -1, -1)
    ]


def _cell(value):
    """A CSV cell at full precision: floats by repr, lists as JSON, booleans as 0/1."""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return "" if value is None else str(value)


def _line(row, names):
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([_cell(row.get(name, "")) for name in names])
    return buffer.getvalue()


def read_table(path):
    """The finished rows of a results table [{column: text}] and its header; a torn last line
    (the run was killed while writing it) is dropped."""
    if not os.path.exists(path):
        return [], None
    with open(path, encoding="utf-8", newline="") as stream:
        text = stream.read()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    rows = [dict(zip(header, values)) for values in reader if len(values) == len(header)]
    return rows, header


def _prepare_folder(campaign, out):
    """Create the campaign folder, or check that an existing one is this campaign's; return the
    finished (trial, variant) pairs."""
    fingerprint_path, table_path = os.path.join(out, FINGERPRINT), os.path.join(out, TABLE)
    names = columns(campaign)
    if os.path.isdir(out) and os.listdir(out):
        other = read_manifest(out)
        if other is not None and other["command"] != "campaign":
            raise ScenarioError(
                f"--out {out}: the folder holds the outputs of 'partial-servo {other['command']}', "
                "not a campaign's; name a new or empty folder"
            )
        if not os.path.exists(fingerprint_path):
            raise ScenarioError(
                f"--out {out}: the folder is not empty and holds no {FINGERPRINT}: "
                "it is not a campaign's; name a new or empty folder"
            )
        try:
            with open(fingerprint_path, encoding="utf-8") as stream:
                manifest = json.load(stream)
        except (OSError, ValueError) as error:
            raise ScenarioError(
                f"--out {out}: cannot read its {FINGERPRINT} ({' '.join(str(error).split())}); name a new folder"
            ) from None
        if manifest.get("fingerprint") != campaign.fingerprint:
            raise ScenarioError(
                f"--out {out}: the folder was started by another campaign: {campaign.path} or its base "
                f"scenario changed since (only trials may change to resume); name a new folder to run it"
            )
        rows, header = read_table(table_path)
        # A folder of an earlier version, without the later columns (warnings, floor), resumes with them blank.
        if header is not None and header not in earlier_headers(names):
            raise ScenarioError(f"--out {out}: {TABLE} has other columns than this campaign's")
        # Rewrite without a torn last line, so that appended rows start on a line of their own.
        with open(table_path, "w", encoding="utf-8", newline="") as stream:
            stream.write(_line(dict(zip(names, names)), names))
            for row in rows:
                stream.write(_line(row, names))
        add_to_manifest(out, "campaign", [FINGERPRINT, TABLE])
        return {(int(row["trial"]), row["variant"]) for row in rows}
    os.makedirs(out, exist_ok=True)
    manifest = {
        "fingerprint": campaign.fingerprint,
        "campaign": os.path.abspath(campaign.path),
        "scenario": campaign.scenario_path,
        "seed": campaign.seed,
        "variants": list(campaign.variants),
        "distributions": list(campaign.distributions),
    }
    with open(fingerprint_path + ".tmp", "w", encoding="utf-8") as stream:
        json.dump(manifest, stream, indent=2)
    os.replace(fingerprint_path + ".tmp", fingerprint_path)
    with open(table_path, "w", encoding="utf-8", newline="") as stream:
        stream.write(_line(dict(zip(names, names)), names))
    add_to_manifest(out, "campaign", [FINGERPRINT, TABLE])
    return set()


def _sort_table(campaign, out):
    """Rewrite the finished table sorted by (trial, variant in the file's order)."""
    path = os.path.join(out, TABLE)
    rows, _ = read_table(path)
    order = {name: index for index, name in enumerate(campaign.variants)}
    rows.sort(key=lambda row: (int(row["trial"]), order.get(row["variant"], len(order))))
    names = columns(campaign)
    with open(path + ".tmp", "w", encoding="utf-8", newline="") as stream:
        stream.write(_line(dict(zip(names, names)), names))
        for row in rows:
            stream.write(_line(row, names))
    os.replace(path + ".tmp", path)


class CampaignStalled(RuntimeError):
    """The cluster stopped making progress while runs were pending: no worker, every worker
    paused (at its memory limit) or closing, or workers idle. The finished rows are kept."""


def cluster_state(dask_scheduler):
    """{worker address: (status name, tasks processing)} (run on the scheduler)."""
    return {address: (state.status.name, len(state.processing)) for address, state in dask_scheduler.workers.items()}


def stall_reason(state):
    """Why a cluster with pending work makes no progress, from :func:`cluster_state`; None if it
    may (some running worker is processing a task)."""
    if not state:
        return "the cluster has no workers (lost, or none joined)"
    running = [processing for status, processing in state.values() if status == "running"]
    if any(running):
        return None
    if running:
        return f"{len(running)} running worker{'s' * (len(running) > 1)} but none is processing a task"
    statuses = sorted({status for status, _ in state.values()})
    if statuses == ["paused"]:
        return f"every worker ({len(state)}) is paused (Dask pauses a worker at its memory limit)"
    return f"no worker is running (statuses: {', '.join(statuses)})"


def make_client(scheduler=None, workers=None, dashboard=False, security=None):
    """(client, cluster or None): a Client of the cluster at ``scheduler`` (with ``security``, a
    :class:`distributed.security.Security` for ``tls://``: :mod:`partial_servo.campaign.security`), or of a new
    LocalCluster with ``workers`` processes (default: one per core), one thread each, bound
    to 127.0.0.1, its dashboard on 127.0.0.1:8787 only if ``dashboard`` (else the scheduler's
    HTTP endpoint on a free port of 127.0.0.1). The local workers are not daemon processes, so
    that they can start their trial processes (:mod:`partial_servo.campaign.worker`)."""
    import dask
    from dask.distributed import Client, LocalCluster

    for name in ("distributed", "bokeh", "tornado"):  # the engine's start and stop lines are noise here
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler:
        try:
            return Client(scheduler, timeout="20s", security=security), None
        except (OSError, TimeoutError, ValueError, TypeError) as error:
            message = " ".join(str(error).split())
        # The half-made Client is collected now, with nothing of distributed's running: left to
        # a later garbage collection, its __del__ closed its loop inside another cluster's start
        # and deadlocked there (distributed 2026.11.0, seen once in the suite on Python 3.11).
        gc.collect()
        raise ScenarioError(f"--scheduler {scheduler}: cannot connect: {message}")
    count = workers or os.cpu_count() or 1
    with dask.config.set(LOCAL_WORKER_CONFIG):
        cluster = LocalCluster(
            n_workers=count,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            # No dashboard (bokeh is not installed) but the scheduler's HTTP endpoint
            # (health, metrics), on a free loopback port: 8787 would clash with another
            # campaign's and warn.
            dashboard_address="127.0.0.1:8787" if dashboard else "127.0.0.1:0",
            worker_dashboard_address=None,
            silence_logs=logging.ERROR,
            preload=["partial_servo.campaign.worker"],
        )
    client = Client(cluster)
    if dashboard:
        _logger.info("Dask dashboard: %s", client.dashboard_link)
    return client, cluster


# The local cluster's Dask configuration (the scheduler, the Nannies and, passed on by each
# Nanny when it (re)starts its worker process, the workers): workers that may have children
# (not daemons), and the engine's own periodic work made rare. The trials run in the workers'
# child processes, on the same cores as the engine: with the defaults (the workers' statistical
# profiler sampling every 10 ms, every process's event-loop tick every 20 ms, each Nanny's
# memory poll every 100 ms, the system monitor every 500 ms, work stealing every 100 ms) an idle
# 2-worker cluster used a tenth of this machine's cores, with these next to nothing
# (docs/PERFORMANCE.md, "The tight cell's campaign"). None of them changes what runs: every
# trial is one task of about the same cost, queued on the scheduler, so nothing needs stealing;
# the memory limit is still enforced, within a second.
LOCAL_WORKER_CONFIG = {
    "distributed.worker.daemon": False,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.scheduler.work-stealing": False,
}
# The runs whose warnings are logged (with their trial); the others are in results.csv only.
WARNINGS_SHOWN = 10
# How long a stalled cluster is waited on before it is reported; how often it is looked at.
STALL_SECONDS = 30.0
_CHECK_SECONDS = 2.0
# How often the client looks for finished runs (a trial takes seconds).
_POLL_SECONDS = 0.2


def _in_local_worker_config(function):
    """``function`` called with :data:`LOCAL_WORKER_CONFIG` set (the local cluster's Dask
    configuration, which its processes read as they start)."""

    @functools.wraps(function)
    def configured(*args, **kwargs):
        import dask

        with dask.config.set(LOCAL_WORKER_CONFIG):
            return function(*args, **kwargs)

    return configured


@_in_local_worker_config
def run_campaign(
    campaign,
    out,
    scheduler=None,
    workers=None,
    dashboard=False,
    progress=True,
    trial_function=run_trial,
    client=None,
    trials_per_process=TRIALS_PER_PROCESS,
    stall_seconds=STALL_SECONDS,
    runs_per_task=None,
    security=None,
):
    """Run every (trial, variant) of ``campaign`` not yet in ``out``/results.csv.

    Args:
        campaign: :class:`partial_servo.campaign.spec.Campaign`.
        out: the campaign folder (created, or resumed).
        scheduler, workers, dashboard, security: see :func:`make_client`.
        progress: a progress bar (trials done, failures so far, the time left).
        trial_function: the task (tests substitute one that fails on purpose); same signature
            and row as :func:`run_trial` (its last argument the plugin modules); importable by
            name (it runs in a trial process).
        client: a ``dask.distributed.Client`` to use (and leave open) instead of making one.
        trials_per_process: trials each trial process runs before it is replaced (worker
            memory stays bounded whatever Drake leaks: :mod:`partial_servo.campaign.worker`).
        stall_seconds: how long the cluster may make no progress with no running worker
            processing a task (all paused, lost, idle) before :class:`CampaignStalled`.
        runs_per_task: runs in one Dask task (:func:`partial_servo.campaign.trial.run_trials`),
            or None for :func:`chunk_size`'s; a trial process then runs ``trials_per_process``
            // runs_per_task tasks.

    Returns:
        {"ran": runs made now, "skipped": runs found finished, "total": all runs,
        "throughput": this session's :func:`partial_servo.campaign.throughput.session_throughput`
        (None when nothing ran)}; the throughput is appended to ``out``/timing.json too.

    Raises:
        CampaignStalled: one line naming the cluster's state; every finished row is kept
            (rerun to resume).

    Ctrl-C (KeyboardInterrupt) cancels the tasks and stops the workers; every finished row
    is kept, and it propagates.
    """
    import dask
    from tqdm import tqdm

    from partial_servo.scenario.registry import loaded_plugins

    plugins = loaded_plugins()  # the workers import what this process registered
    own = client is None
    if own and scheduler:  # connect before the folder is made: a wrong address leaves nothing
        client, cluster = make_client(scheduler, workers, dashboard, security)
    try:
        finished = _prepare_folder(campaign, out)
    except BaseException:
        if own and scheduler:
            client.close()
        raise
    todo = [
        (trial, name) for trial in range(campaign.trials) for name in campaign.variants if (trial, name) not in finished
    ]
    total = campaign.trials * len(campaign.variants)
    ran, throughput = 0, None
    if not todo and own and scheduler:
        client.close()
    if todo:
        if own and not scheduler:
            client, cluster = make_client(scheduler, workers, dashboard, security)
        elif own:
            cluster = None
        futures = {}
        bar = tqdm(total=total, initial=total - len(todo), desc="campaign", unit="run", disable=not progress)
        try:
            workers_now = len(client.scheduler_info()["workers"])
            size = runs_per_task or chunk_size(len(todo), workers_now)
            client.register_plugin(TrialProcesses(max(1, trials_per_process // size)))
            tag = hashlib.sha256(f"{campaign.fingerprint}{time.time()}".encode()).hexdigest()[:10]
            chunks = [todo[i : i + size] for i in range(0, len(todo), size)]
            with dask.annotate(executor=TRIAL_EXECUTOR):  # one graph: 40,000 single submits take minutes
                submitted = client.map(
                    run_trials,
                    [trial_function] * len(chunks),
                    [campaign.scenario_source] * len(chunks),
                    [[(trial, name, campaign.overrides(trial, name)) for trial, name in chunk] for chunk in chunks],
                    [plugins] * len(chunks),
                    key=[f"runs-{chunk[0][0]}-{chunk[0][1]}-{len(chunk)}-{tag}" for chunk in chunks],
                    pure=False,
                )
            futures = dict(zip(submitted, chunks))
            with open(os.path.join(out, TABLE), "a", encoding="utf-8", newline="") as table:
                ran, times = _collect(campaign, client, futures, table, bar, stall_seconds, out)
            throughput = session_throughput(workers_now, ran, *times)
            append_timing(out, throughput)
        except BaseException:
            # A quiet teardown after Ctrl-C: distributed's sync() may log, through tornado's
            # application logger, a NameError of its own cancel (seen 1 time in 3 here).
            for name in ("distributed", "tornado", "asyncio"):
                logging.getLogger(name).setLevel(logging.CRITICAL)
            client.cancel(list(futures))
            raise
        finally:
            bar.close()
            if own:
                client.close()
                if cluster is not None:
                    cluster.close()
    if len(finished) + ran >= total:
        _sort_table(campaign, out)
    return {"ran": ran, "skipped": len(finished), "total": total, "throughput": throughput}


def _collect(campaign, client, futures, table, bar, stall_seconds, out):
    """Append each finished run's row to ``table`` as it comes; return (the runs written,
    (their summed ``wall_s``, the first run's start, the last one's finish)).
    Watches the cluster while nothing finishes (:func:`stall_reason`)."""
    from dask.distributed import KilledWorker, as_completed

    names = columns(campaign)
    ran = failures = warned = 0
    busy, first_start, last_finish = 0.0, None, None
    synced = checked = time.monotonic()
    stalled_since = None
    pending = as_completed(futures)
    while not pending.is_empty():
        batch = pending.next_batch(block=False)
        if not batch:
            now = time.monotonic()
            if now - checked >= _CHECK_SECONDS:
                checked = now
                reason = stall_reason(client.run_on_scheduler(cluster_state))
                stalled_since = None if reason is None else (stalled_since or now)
                if reason is not None and now - stalled_since >= stall_seconds:
                    raise CampaignStalled(
                        f"campaign stalled: {reason}, for {now - stalled_since:.0f} s with {len(futures) - ran} "
                        f"runs pending; the {ran} runs finished now are in {os.path.join(out, TABLE)} "
                        "(run the same command again to resume)"
                    )
            time.sleep(_POLL_SECONDS)
            continue
        stalled_since, checked = None, time.monotonic()
        for future in batch:
            runs = futures[future]
            try:
                rows = future.result()
            except Exception as error:
                # The task erred (its worker was lost too often: KilledWorker; or a trial function
                # raised outside run_trials' guard): a crash row for each of its runs. Anything
                # else (a lost scheduler, a cancelled task) is the engine's: it propagates, and the
                # runs stay unfinished, to run again on resume.
                if future.status != "error" and not isinstance(error, KilledWorker):
                    raise
                rows = [crash_row(trial, name, error) for trial, name in runs]
            for row in rows:
                ran, failures, warned = _write_row(campaign, row, table, names, ran, failures, warned, bar)
                if "started_at" in row and "finished_at" in row:  # (a crash row made here has no times)
                    busy += float(row.get("wall_s") or 0.0)
                    first_start = row["started_at"] if first_start is None else min(first_start, row["started_at"])
                    last_finish = row["finished_at"] if last_finish is None else max(last_finish, row["finished_at"])
            if time.monotonic() - synced > 1.0:  # on the disk: at most a second lost to a power cut
                os.fsync(table.fileno())
                synced = time.monotonic()
            future.release()
    os.fsync(table.fileno())
    if warned > WARNINGS_SHOWN:
        _logger.warning(
            "%d runs warned, %d more than shown: see the column warnings of %s",
            warned,
            warned - WARNINGS_SHOWN,
            os.path.join(out, TABLE),
        )
    return ran, (busy, first_start, last_finish)


def _write_row(campaign, row, table, names, ran, failures, warned, bar):
    """Append one run's row to the table (its drawn columns as the run used them); returns the
    counts (ran, failures, warned) after it."""
    trial, name = row["trial"], row["variant"]
    # The drawn paths' columns hold what the run used: a variant's own value where it sets a
    # drawn path (robustness.yaml's camera.pixel_noise), else the draw.
    used = campaign.overrides(trial, name)
    row.update({path: used[path] for path in campaign.distributions})
    if row.get("warnings"):
        warned += 1
        if warned <= WARNINGS_SHOWN:
            _logger.warning("trial %d, variant %s: %s", trial, name, row["warnings"])
    table.write(_line(row, names))
    table.flush()  # in the kernel: a killed process loses no row
    failures += row.get("status") != "ok" or not row.get("converged")
    bar.update(1)
    bar.set_postfix(failures=failures)
    return ran + 1, failures, warned
