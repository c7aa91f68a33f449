"""Campaigns on Dask: a real LocalCluster, determinism whatever the worker count, resume after an
interruption, a worker killed mid-trial, a trial that raises, a changed campaign file, the
report's statistics, bad campaign files."""

import csv
import logging
import os
import signal
import subprocess
import sys
import time

import cloudpickle
import pytest

from conftest import RESULTS_TABLE_TAIL, ROOT, scenario_path
from partial_servo.campaign import load_campaign
from partial_servo.campaign.runner import TABLE, read_table, run_campaign, run_trial
from partial_servo.campaign.throughput import chunk_size, read_timing
from partial_servo.campaign.trial import run_trials
from partial_servo.cli import main
from partial_servo.report.campaign_report import campaign_report, mcnemar_exact, wilson_interval, write_campaign_report
from partial_servo.scenario import ScenarioError

# The workers unpickle this module's trial functions by value (they cannot import tests/).
cloudpickle.register_pickle_by_value(sys.modules[__name__])

CAMPAIGN = """scenario: {scenario}
trials: {trials}
seed: 7
distributions:
  task.p0: !Uniform {{low: [-8.0, -8.0], high: [8.0, 8.0]}}
  camera.theta0: !Uniform {{low: -1.0, high: 1.0}}
  calibration.r_error: !Normal {{mean: 0.0, std: 0.05}}
  policy.first_direction: !Choice {{values: [1.0, -1.0]}}
variants:
  lam03: {{controller.lam: 0.3}}
  lam05: {{controller.lam: 0.5}}
"""


def write_campaign(folder, trials=20, text=CAMPAIGN, name="campaign.yaml"):
    path = folder / name
    path.write_text(text.format(scenario=scenario_path("point_2d.yaml"), trials=trials))
    return str(path)


def table_without_wall_time(folder):
    rows, header = read_table(os.path.join(folder, TABLE))
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in rows], header


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    folder = tmp_path_factory.mktemp("campaign")
    campaign = load_campaign(write_campaign(folder))
    out = folder / "out"
    counts = run_campaign(campaign, str(out), workers=2, progress=False)
    return campaign, out, counts


def test_a_20_trial_campaign_on_a_local_cluster_of_2_workers(uninterrupted):
    campaign, out, counts = uninterrupted
    throughput = counts.pop("throughput")
    assert counts == {"ran": 40, "skipped": 0, "total": 40}
    # The session's throughput, in timing.json and in report.json (issue 34).
    assert throughput["workers"] == 2 and throughput["runs"] == 40
    assert throughput["span_s"] > 0 and 0.0 < throughput["busy_fraction"] <= 1.0
    assert throughput["runs_per_s"] == pytest.approx(40 / throughput["span_s"])
    assert throughput["runs_per_s_per_worker"] == pytest.approx(throughput["runs_per_s"] / 2)
    assert read_timing(str(out)) == [throughput]
    rows, header = read_table(os.path.join(out, TABLE))
    assert header[:2] == ["trial", "variant"] and len(rows) == 40
    assert [(int(r["trial"]), r["variant"]) for r in rows] == [(t, v) for t in range(20) for v in ("lam03", "lam05")]
    assert all(r["status"] == "ok" and r["converged"] == "1" for r in rows)
    assert all(int(r["floor"]) >= 2 for r in rows)  # the information floor: two views at least
    report = write_campaign_report(campaign, str(out))
    for name in ("report.md", "report.json", "looks_cdf.png", "by_parameter.png", "failures.png"):
        assert (out / name).stat().st_size > 200
    assert report["throughput"]["sessions"] == [throughput] and report["throughput"]["latest"] == throughput
    assert "runs per second" in (out / "report.md").read_text()
    stats = report["variants"]["lam03"]
    assert stats["trials"] == 20 and stats["successes"] == 20 and stats["crashes"] == 0
    assert stats["looks_over_floor"] >= 1.0  # the paper's law needs more looks than the floor
    # Paired: both variants ran on the same draws.
    draws = {(r["trial"], r["task.p0"], r["camera.theta0"]) for r in rows}
    assert len(draws) == 20


def test_the_draws_and_results_do_not_depend_on_the_worker_count(uninterrupted, tmp_path):
    campaign, out, _ = uninterrupted
    run_campaign(campaign, str(tmp_path / "one"), workers=1, progress=False)
    assert table_without_wall_time(tmp_path / "one") == table_without_wall_time(out)
    # A campaign of fewer trials draws the first ones of the longer campaign.
    assert campaign.draws(3) == load_campaign(campaign.path, trials=5).draws(3)


def test_ctrl_c_keeps_the_finished_rows_and_a_rerun_resumes(uninterrupted, tmp_path):
    campaign, out, _ = uninterrupted
    folder = tmp_path / "interrupted"
    # 200 trials (400 runs) on the command line, so that Ctrl-C surely comes mid-campaign.
    command = [
        os.path.join(os.path.dirname(sys.executable), "partial-servo"),
        "campaign",
        campaign.path,
        "--out",
        str(folder),
        "--workers",
        "2",
        "--trials",
        "200",
        "--quiet",
    ]
    # SIGINT at its default in the child, as in a terminal (a background job, as CI may be, starts
    # with SIGINT ignored, and Python then never raises KeyboardInterrupt).
    process = subprocess.Popen(
        command,
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 120
    while time.time() < deadline:
        rows, _ = read_table(os.path.join(folder, TABLE))
        if len(rows) >= 4 or process.poll() is not None:
            break
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    finished, _ = read_table(os.path.join(folder, TABLE))
    assert process.returncode == 130 and err.strip().splitlines() == ["partial-servo: interrupted"], err
    assert 4 <= len(finished) < 400
    # A torn last line (a kill while writing) is dropped on resume.
    with open(os.path.join(folder, TABLE), "a", encoding="utf-8") as stream:
        stream.write("199,lam05,[0.1")
    counts = run_campaign(load_campaign(campaign.path, trials=200), str(folder), workers=2, progress=False)
    assert counts["skipped"] == len(finished) and counts["ran"] == 400 - len(finished)
    # The first 20 trials are those of the uninterrupted 20-trial campaign, row for row.
    resumed, header = table_without_wall_time(folder)
    expected, expected_header = table_without_wall_time(out)
    assert header == expected_header and resumed[:40] == expected and len(resumed) == 400


def test_a_larger_trial_count_adds_trials_with_the_same_draws(uninterrupted, tmp_path):
    campaign, out, _ = uninterrupted
    folder = str(tmp_path / "grown")
    run_campaign(load_campaign(campaign.path, trials=8), folder, workers=2, progress=False)
    counts = run_campaign(load_campaign(campaign.path, trials=20), folder, workers=2, progress=False)
    assert {k: counts[k] for k in ("ran", "skipped", "total")} == {"ran": 24, "skipped": 16, "total": 40}
    assert counts["throughput"]["runs"] == 24 and len(read_timing(folder)) == 2  # one session each
    assert table_without_wall_time(folder) == table_without_wall_time(out)


def killing_and_raising_trial(scenario_text, trial, variant_name, overrides, plugins=()):
    """Trial 3's first attempt kills its worker process; trial 5 raises; the others run. Each
    attempt leaves a marker file (the folder is in the environment)."""
    marks = os.environ["CAMPAIGN_TEST_MARKS"]
    attempt = len([f for f in os.listdir(marks) if f.startswith(f"{trial}-{variant_name}-")])
    with open(os.path.join(marks, f"{trial}-{variant_name}-{attempt}"), "w"):
        pass
    if trial == 3 and variant_name == "lam03" and attempt == 0:
        os._exit(1)
    if trial == 5 and variant_name == "lam05":
        raise RuntimeError("a trial that raises")
    return run_trial(scenario_text, trial, variant_name, overrides)


@pytest.mark.parametrize("runs_per_task", [None, 3])  # one run a task (chunk_size's for 16), and tasks of 3
def test_a_killed_worker_is_retried_and_a_trial_that_raises_is_recorded(tmp_path, monkeypatch, runs_per_task):
    marks = tmp_path / "marks"
    marks.mkdir()
    monkeypatch.setenv("CAMPAIGN_TEST_MARKS", str(marks))
    campaign = load_campaign(write_campaign(tmp_path, trials=8))
    out = str(tmp_path / "out")
    run_campaign(
        campaign, out, workers=2, progress=False, trial_function=killing_and_raising_trial, runs_per_task=runs_per_task
    )
    rows = {(int(r["trial"]), r["variant"]): r for r in read_table(os.path.join(out, TABLE))[0]}
    assert len(rows) == 16
    assert rows[(3, "lam03")]["status"] == "ok" and rows[(3, "lam03")]["converged"] == "1"
    assert sorted(f for f in os.listdir(marks) if f.startswith("3-lam03-")) == ["3-lam03-0", "3-lam03-1"]
    raised = rows[(5, "lam05")]
    assert raised["status"] == "crash" and "RuntimeError: a trial that raises" in raised["error"]
    assert os.listdir(marks).count("5-lam05-0") == 1 and "5-lam05-1" not in os.listdir(marks)  # not retried
    report = write_campaign_report(campaign, out)
    assert report["variants"]["lam05"]["crashes"] == 1
    failure = next(f for f in report["failures"] if f["trial"] == 5)
    assert (
        failure["reproducer"].startswith("partial-servo simulate ")
        and "--set 'controller.lam=0.5'" in failure["reproducer"]
    )


def settling_warning_trial(scenario_text, trial, variant_name, overrides, plugins=()):
    """The real trial, whose odd trials' runs warn as the robot cell's settling check does."""
    import logging

    import partial_servo.pipeline as pipeline

    real = pipeline.run

    def warning_run(scenario, **kwargs):
        record = real(scenario, **kwargs)
        if trial % 2:
            logging.getLogger("partial_servo.cell.diagram").warning(
                "%d images were taken before the arm had settled", trial
            )
        return record

    pipeline.run = warning_run
    try:
        return run_trial(scenario_text, trial, variant_name, overrides, plugins)
    finally:
        pipeline.run = real


def test_a_trials_warning_names_the_trial_and_is_in_its_row(tmp_path, caplog, capfd):
    campaign = load_campaign(write_campaign(tmp_path, trials=4))
    out = str(tmp_path / "out")
    with caplog.at_level(logging.WARNING):
        run_campaign(campaign, out, workers=1, progress=False, trial_function=settling_warning_trial)
    rows, header = read_table(os.path.join(out, TABLE))
    assert header[-len(RESULTS_TABLE_TAIL) :] == RESULTS_TABLE_TAIL
    warned = {(int(r["trial"]), r["variant"]): r["warnings"] for r in rows if r["warnings"]}
    assert warned == {
        (t, v): f"{t} images were taken before the arm had settled" for t in (1, 3) for v in ("lam03", "lam05")
    }
    said = sorted(r.getMessage() for r in caplog.records if r.name == "partial_servo.campaign.runner")
    assert said == [
        f"trial {t}, variant {v}: {t} images were taken before the arm had settled"
        for t in (1, 3)
        for v in ("lam03", "lam05")
    ]
    # Not printed by the trial process without its trial.
    assert "images were taken" not in capfd.readouterr().err


WRIST = ("max_wrist_force_n", "force_limit_exceeded")
JOINTS = ("joint_limit_failures", "min_joint_limit_margin_rad")
CONTACTS = ("max_net_contact_force_n", "max_single_contact_force_n")


@pytest.mark.parametrize(
    "later",
    [
        ("warnings", "floor", *WRIST, *JOINTS, *CONTACTS),
        ("floor", *WRIST, *JOINTS, *CONTACTS),
        (*WRIST, *JOINTS, *CONTACTS),
        (*WRIST[1:], *JOINTS, *CONTACTS),
        (*JOINTS, *CONTACTS),
        (*JOINTS[1:], *CONTACTS),
        CONTACTS,
    ],
    ids=[
        "no-warnings-no-floor",
        "no-floor",
        "no-wrist-force",
        "no-force-limit",
        "no-joint-limits",
        "no-margin",
        "no-contact-forces",
    ],
)
def test_a_folder_of_an_earlier_version_without_the_later_columns_resumes(tmp_path, later):
    import json

    from partial_servo.campaign.runner import FINGERPRINT, _prepare_folder, columns

    campaign = load_campaign(write_campaign(tmp_path, trials=2))
    out = tmp_path / "out"
    out.mkdir()
    (out / FINGERPRINT).write_text(json.dumps({"fingerprint": campaign.fingerprint}))
    old = [name for name in columns(campaign) if name not in later]
    assert old[-1] == ("error" if "warnings" in later else "warnings")
    if len(later) == 1:  # only the newest missing: the one before it is there
        assert old[-2] == "joint_limit_failures"
    with open(out / TABLE, "w", newline="") as stream:
        writer = csv.DictWriter(stream, old, restval="")
        writer.writeheader()
        writer.writerow({"trial": "0", "variant": "lam03", "status": "ok", "converged": "1", "looks": "9"})
    assert _prepare_folder(campaign, str(out)) == {(0, "lam03")}
    rows, header = read_table(str(out / TABLE))
    assert header == columns(campaign) and rows[0]["looks"] == "9"
    assert all(rows[0][name] == "" for name in later)
    # Columns in another order are another campaign's table.
    with open(out / TABLE, "w", newline="") as stream:
        csv.writer(stream).writerow([*old[:-1][::-1], old[-1]])
    with pytest.raises(ScenarioError, match="other columns"):
        _prepare_folder(campaign, str(out))


def test_a_changed_campaign_file_is_refused(tmp_path):
    path = write_campaign(tmp_path, trials=2)
    out = str(tmp_path / "out")
    run_campaign(load_campaign(path), out, workers=1, progress=False)
    changed = CAMPAIGN.replace("std: 0.05", "std: 0.06")
    write_campaign(tmp_path, trials=2, text=changed)
    with pytest.raises(ScenarioError, match="started by another campaign"):
        run_campaign(load_campaign(path), out, workers=1, progress=False)
    # The trial count alone may change: that resumes.
    write_campaign(tmp_path, trials=3)
    assert run_campaign(load_campaign(path), out, workers=1, progress=False)["ran"] == 2


def test_the_reports_statistics_on_a_hand_made_table(tmp_path):
    campaign = load_campaign(write_campaign(tmp_path, trials=10))
    out = tmp_path / "out"
    out.mkdir()
    header = [
        "trial",
        "variant",
        *campaign.distributions,
        "status",
        "converged",
        "looks",
        "final_position_error",
        "final_angle_error_deg",
        "inserted",
        "jammed",
        "max_contact_force_n",
        "max_axis_offset_mm",
        "wall_s",
        "error",
    ]
    rows = []
    for trial in range(10):
        draws = campaign.draws(trial)
        a = {"status": "ok", "converged": "1", "looks": str(10 + trial)}
        if trial in (8, 9):
            a = {"status": "ok", "converged": "0", "looks": ""}
        b = {"status": "ok", "converged": "1", "looks": str(5 + trial)}
        if trial == 0:
            b = {"status": "refused", "converged": "", "looks": "", "error": "not in view"}
        if trial == 1:
            b = {"status": "crash", "converged": "", "looks": "", "error": "RuntimeError: x"}
        if trial == 2:
            b = {"status": "nan", "converged": "", "looks": "", "error": "a result is not finite"}
        for name, outcome in (("lam03", a), ("lam05", b)):
            rows.append({"trial": str(trial), "variant": name, **{p: str(v) for p, v in draws.items()}, **outcome})
    with open(out / TABLE, "w", newline="") as stream:
        writer = csv.DictWriter(stream, header, restval="")
        writer.writeheader()
        writer.writerows(rows)
    report = campaign_report(campaign, str(out))
    a, b = report["variants"]["lam03"], report["variants"]["lam05"]
    assert (a["trials"], a["successes"], a["crashes"], a["nan_results"], a["refusals"]) == (10, 8, 0, 0, 0)
    assert a["success_rate"] == 0.8 and a["success_ci95"] == pytest.approx([0.4902, 0.9433], abs=1e-4)
    assert a["looks"] == {"median": 13.5, "p90": pytest.approx(16.3), "p95": pytest.approx(16.65), "max": 17.0}
    assert (b["trials"], b["successes"], b["crashes"], b["nan_results"], b["refusals"]) == (9, 7, 1, 1, 1)
    paired = report["paired"][0]
    # Trials 1..9 ran in both: both solved 3..7; only lam03: 1, 2; only lam05: 8, 9.
    assert (paired["trials"], paired["both_succeeded"], paired["only_first"], paired["only_second"]) == (9, 5, 2, 2)
    assert paired["mcnemar_p"] == 1.0 and paired["looks_difference_median"] == 5.0
    assert len(report["failures"]) == 4  # two not converged, a crash, a NaN; the refusal is not a failure
    assert wilson_interval(0, 0) == [0.0, 1.0] and mcnemar_exact(0, 6) == pytest.approx(2 / 64)


@pytest.mark.parametrize(
    "change, message",
    [
        (("task.p0: !Uniform", "task.p00: !Uniform"), "task.p00"),
        (("low: -1.0, high: 1.0", "low: 1.0, high: 1.0"), "the range is empty"),
        (("trials: {trials}", "trials: -3"), "trials must be a whole number"),
        (("!Normal {{mean: 0.0, std: 0.05}}", "!Normal {{mean: 0.0, std: -1}}"), "std must be positive"),
        (("!Choice {{values: [1.0, -1.0]}}", "!Gamma {{k: 1}}"), "expected one of !Uniform"),
        (("lam05: {{controller.lam: 0.5}}", "lam05: {{controller.lamm: 0.5}}"), "did you mean 'controller.lam'"),
        (("seed: 7", "seed: 7\nworkers: 2"), "unknown key 'workers'"),
    ],
)
def test_bad_campaign_files_get_one_line(tmp_path, capsys, change, message):
    path = write_campaign(tmp_path, text=CAMPAIGN.replace(*change))
    code = main(["campaign", path, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("partial-servo: error:") and message in err[0], err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "change, message",
    [
        (
            ("camera.theta0: !Uniform", "camera.theta: !Uniform"),
            "distributions: camera.theta: !Uniform (its midpoint 0.0): unknown key 'camera.theta'; "
            "did you mean 'camera.theta0'?",
        ),
        (
            ("!Choice {{values: [1.0, -1.0]}}", "!Choice {{values: [1.0, x]}}"),
            "distributions: policy.first_direction: !Choice (the value 'x'): key 'policy.first_direction'",
        ),
        (
            ("calibration.r_error: !Normal {{mean: 0.0, std: 0.05}}", "stop.max_steps: !Fixed {{value: -5}}"),
            "distributions: stop.max_steps: !Fixed (its value -5): stop.max_steps must lie in",
        ),
    ],
)
def test_a_bad_distribution_is_named_by_its_entry_not_blamed_on_a_variant(tmp_path, change, message):
    with pytest.raises(ScenarioError) as raised:
        load_campaign(write_campaign(tmp_path, text=CAMPAIGN.replace(*change)))
    assert message in str(raised.value) and "variant" not in str(raised.value)


def test_a_choice_of_names_is_reported(tmp_path):
    text = CAMPAIGN.replace(
        "policy.first_direction: !Choice {{values: [1.0, -1.0]}}",
        "policy.name: !Choice {{values: [paper, fixed_rotation]}}",
    )
    campaign = load_campaign(write_campaign(tmp_path, trials=4, text=text))
    out = str(tmp_path / "out")
    run_campaign(campaign, out, workers=1, progress=False)
    report = write_campaign_report(campaign, out)
    assert report["variants"]["lam03"]["trials"] == 4 and os.path.exists(os.path.join(out, "by_parameter.png"))
    rows, _ = read_table(os.path.join(out, TABLE))
    assert {r["policy.name"] for r in rows} <= {"paper", "fixed_rotation"}


@pytest.mark.parametrize("address", ["foo", "tcp://[::1"])
def test_a_malformed_scheduler_address_is_one_line_and_leaves_nothing(tmp_path, capsys, address):
    path = write_campaign(tmp_path, trials=2)
    code = main(["campaign", path, "--out", str(tmp_path / "out"), "--scheduler", address])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--scheduler" in err[0], err
    assert not (tmp_path / "out").exists()


def test_the_local_cluster_listens_on_localhost_only():
    from test_meshcat_replay import _is_loopback, _listening_addresses

    from partial_servo.campaign.runner import make_client

    client, cluster = make_client(workers=1)
    try:
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
        ports = [int(client.scheduler.address.rsplit(":", 1)[1]), *client.scheduler_info()["services"].values()]
        for port in ports:  # the scheduler, and its HTTP endpoint (no dashboard: bokeh is not installed)
            addresses = _listening_addresses(port)
            assert addresses and all(_is_loopback(a) for a in addresses), (port, addresses)
    finally:
        client.close()
        cluster.close()


def test_the_shipped_campaigns_load():
    for name in ("rod_3d_policies", "stereo_occlusion", "insertion"):
        campaign = load_campaign(os.path.join(ROOT, "diagrams", "campaigns", f"{name}.yaml"))
        assert campaign.trials >= 100 and len(campaign.variants) >= 2
    assert len(load_campaign(os.path.join(ROOT, "diagrams", "campaigns", "rod_3d_policies.yaml")).variants) == 4


def test_a_variant_that_sets_a_drawn_path_shows_its_own_value_in_the_column(tmp_path):
    """robustness.yaml draws camera.pixel_noise (Fixed 0.5) and its variants set it: each row's
    column holds the value that run used, not the draw."""
    text = CAMPAIGN.replace(
        "  lam03: {{controller.lam: 0.3}}\n  lam05: {{controller.lam: 0.5}}\n",
        "  drawn: {{controller.lam: 0.3}}\n  own: {{controller.lam: 0.3, calibration.r_error: 0.1}}\n",
    )
    campaign = load_campaign(write_campaign(tmp_path, trials=3, text=text))
    run_campaign(campaign, str(tmp_path / "out"), workers=1, progress=False)
    rows, _ = read_table(os.path.join(tmp_path / "out", TABLE))
    for row in rows:
        drawn = campaign.draws(int(row["trial"]))["calibration.r_error"]
        expected = 0.1 if row["variant"] == "own" else drawn
        assert float(row["calibration.r_error"]) == pytest.approx(expected)
    assert {row["variant"] for row in rows} == {"drawn", "own"}


def test_runs_go_in_tasks_of_up_to_16_with_20_tasks_a_worker_at_least():
    assert chunk_size(40, 2) == 1 and chunk_size(16, 2) == 1 and chunk_size(0, 1) == 1
    assert chunk_size(400, 2) == 10 and chunk_size(2000, 2) == 16 and chunk_size(40_000, 2) == 16
    assert chunk_size(2000, 0) == 16  # no worker known yet: as one


def test_a_task_of_several_runs_records_a_run_that_raises_and_runs_the_next():
    def trial_function(source, trial, name, overrides, plugins):
        if trial == 1:
            raise ValueError("trial 1\nfails")
        return {"trial": trial, "variant": name, "status": "ok", "seen": overrides["x"]}

    rows = run_trials(trial_function, "scenario", [(0, "a", {"x": 1}), (1, "a", {"x": 2}), (2, "b", {"x": 3})])
    assert [(row["trial"], row["variant"], row["status"]) for row in rows] == [
        (0, "a", "ok"),
        (1, "a", "crash"),
        (2, "b", "ok"),
    ]
    assert rows[1]["error"] == "ValueError: trial 1 fails" and rows[2]["seen"] == 3
