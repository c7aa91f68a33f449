"""A campaign of any length finishes: the trials run in child processes of the workers that are
replaced after a bounded number of trials (worker memory stays bounded whatever Drake leaks), and
a cluster that makes no progress while runs are pending (paused, lost or idle workers) is
reported with one line, not waited on for ever."""

import os
import sys
import time

import cloudpickle
import dask
import pytest
from dask.distributed import Client, LocalCluster

from conftest import point_campaign_file
from partial_servo.campaign import load_campaign
from partial_servo.campaign.runner import (
    LOCAL_WORKER_CONFIG,
    TABLE,
    CampaignStalled,
    cluster_state,
    read_table,
    run_campaign,
    stall_reason,
)
from partial_servo.campaign.worker import TrialProcesses
from partial_servo.cli import main

cloudpickle.register_pickle_by_value(sys.modules[__name__])


def write_campaign(folder, trials):
    return load_campaign(str(point_campaign_file(folder, trials)))


def process_recording_trial(scenario_text, trial, variant_name, overrides, plugins=()):
    """A quick trial (no simulation) that records the process it ran in and that process's parent."""
    marks = os.environ["CAMPAIGN_TEST_MARKS"]
    with open(os.path.join(marks, f"{trial}-{variant_name}"), "w") as stream:
        stream.write(f"{os.getpid()} {os.getppid()}")
    return {
        "trial": trial,
        "variant": variant_name,
        "status": "ok",
        "converged": True,
        "looks": 1,
        "final_position_error": 0.0,
        "error": "",
        "wall_s": 0.0,
    }


def test_trial_processes_are_replaced_after_their_trials(tmp_path, monkeypatch):
    marks = tmp_path / "marks"
    marks.mkdir()
    monkeypatch.setenv("CAMPAIGN_TEST_MARKS", str(marks))
    campaign = write_campaign(tmp_path, trials=9)
    out = tmp_path / "out"
    counts = run_campaign(
        campaign, str(out), workers=1, progress=False, trial_function=process_recording_trial, trials_per_process=3
    )
    assert {k: counts[k] for k in ("ran", "skipped", "total")} == {"ran": 18, "skipped": 0, "total": 18}
    rows, _ = read_table(os.path.join(out, TABLE))
    assert len(rows) == 18 and all(row["status"] == "ok" for row in rows)
    processes = [tuple(map(int, (marks / name).read_text().split())) for name in os.listdir(marks)]
    children = {child for child, _ in processes}
    workers = {parent for _, parent in processes}
    assert len(workers) == 1 and os.getpid() not in children | workers  # not the client, one worker
    assert len(children) == 6  # 18 trials, 3 a process
    assert workers.isdisjoint(children)


def test_trials_per_process_must_be_a_positive_count():
    with pytest.raises(ValueError, match="trials_per_process"):
        TrialProcesses(0)


def test_a_daemon_worker_runs_the_trials_itself(tmp_path, monkeypatch):
    # A cluster that is not ours (here with Dask's default daemon workers): the trials still run.
    marks = tmp_path / "marks"
    marks.mkdir()
    monkeypatch.setenv("CAMPAIGN_TEST_MARKS", str(marks))
    campaign = write_campaign(tmp_path, trials=3)
    with (
        LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        run_campaign(
            campaign, str(tmp_path / "out"), progress=False, trial_function=process_recording_trial, client=client
        )
        worker_pid = next(iter(client.run(os.getpid).values()))
    processes = [tuple(map(int, (marks / name).read_text().split())) for name in os.listdir(marks)]
    assert len(processes) == 6 and {child for child, _ in processes} == {worker_pid}


@pytest.mark.parametrize(
    "state, fragment",
    [
        ({}, "no workers"),
        ({"tcp://a": ("paused", 1), "tcp://b": ("paused", 0)}, "every worker (2) is paused"),
        ({"tcp://a": ("running", 0)}, "none is processing"),
        ({"tcp://a": ("closing_gracefully", 0)}, "no worker is running"),
    ],
)
def test_a_stalled_cluster_is_named(state, fragment):
    assert fragment in stall_reason(state)


def test_a_working_cluster_is_not_stalled():
    assert stall_reason({"tcp://a": ("paused", 0), "tcp://b": ("running", 1)}) is None


def test_a_cluster_without_workers_is_reported_not_waited_on(tmp_path):
    campaign = write_campaign(tmp_path, trials=2)
    out = tmp_path / "out"
    start = time.monotonic()
    with (
        LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        with pytest.raises(CampaignStalled, match="no workers") as info:
            run_campaign(campaign, str(out), progress=False, client=client, stall_seconds=1.0)
    assert time.monotonic() - start < 30
    assert "\n" not in str(info.value) and "resume" in str(info.value)
    rows, header = read_table(os.path.join(out, TABLE))
    assert rows == [] and header[:2] == ["trial", "variant"]


def test_paused_workers_are_reported_within_a_minute(tmp_path):
    # Dask pauses a worker whose memory passes distributed.worker.memory.pause of its limit: here
    # at once (a worker needs far more than 1 % of 2 GB), as a leaking worker did at 80 % of 12 GB.
    campaign = write_campaign(tmp_path, trials=2)
    config = {
        **LOCAL_WORKER_CONFIG,
        "distributed.worker.memory.pause": 0.01,
        "distributed.worker.memory.terminate": False,
        "distributed.worker.memory.target": False,
        "distributed.worker.memory.spill": False,
    }
    start = time.monotonic()
    with (
        dask.config.set(config),
        LocalCluster(
            n_workers=1,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            memory_limit="2 GB",
        ) as cluster,
        Client(cluster) as client,
    ):
        # The worker pauses at its memory monitor's first tick: wait for it, so that the trials
        # cannot finish on a worker not yet paused (a race seen once on Python 3.11).
        while time.monotonic() - start < 30 and not any(
            status == "paused" for status, _ in client.run_on_scheduler(cluster_state).values()
        ):
            time.sleep(0.05)
        with pytest.raises(CampaignStalled, match="paused"):
            run_campaign(campaign, str(tmp_path / "out"), progress=False, client=client, stall_seconds=3.0)
    assert time.monotonic() - start < 60


def test_the_command_line_reports_a_stall_with_one_line_and_exit_1(tmp_path, monkeypatch, capsys):
    import partial_servo.campaign.runner as runner

    def stalled(*args, **kwargs):
        raise CampaignStalled("campaign stalled: the cluster has no workers (lost, or none joined), for 30 s")

    monkeypatch.setattr(runner, "run_campaign", stalled)
    path = point_campaign_file(tmp_path, 2)
    assert main(["campaign", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "partial-servo: error: campaign stalled: the cluster has no workers (lost, or none joined), for 30 s"
    ]


def test_trial_processes_start_without_dasks_malloc_trim_threshold(monkeypatch):
    from partial_servo.campaign.worker import _default_malloc_for_children

    dasks = str(dask.config.get("distributed.nanny.pre-spawn-environ")["MALLOC_TRIM_THRESHOLD_"])
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", dasks)  # as a Nanny starts its worker
    _default_malloc_for_children()
    assert "MALLOC_TRIM_THRESHOLD_" not in os.environ
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "1048576")  # a user's own value stays
    _default_malloc_for_children()
    assert os.environ["MALLOC_TRIM_THRESHOLD_"] == "1048576"
