"""The command line's failure paths: bad inputs, bad output paths and interruptions give one line
``partial-servo: error: ...`` (or ``partial-servo: interrupted``) and a documented exit status
(2: bad input, 130: Ctrl-C), before any long work; no traceback; no partial, stale or mixed
output folder."""

import ast
import csv
import glob
import json
import logging
import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import ROOT, scenario_path
from partial_servo import __version__
from partial_servo.cli import main

POINT = scenario_path("point_2d.yaml")
ROD = scenario_path("rod_3d.yaml")
CELL = scenario_path("rod_insertion.yaml")
ROD_POSE = "-0.04,0.03,0.05,-0.2,0.15"


def one_error_line(capsys, fragment=None):
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("partial-servo: error:"), err
    if fragment is not None:
        assert fragment in lines[0], err
    return lines[0]


def snapshot(folder):
    """{relative path: bytes} of every file under ``folder``."""
    files = {}
    for path in sorted(glob.glob(os.path.join(folder, "**"), recursive=True)):
        if os.path.isfile(path):
            with open(path, "rb") as stream:
                files[os.path.relpath(path, folder)] = stream.read()
    return files


def earlier_run(
    folder, names=("summary.json", "trajectory.csv", "image_error.png", "subtask_errors.png"), command="simulate"
):
    """A folder as an earlier run of ``command`` left it (contents marked 'old', its manifest)."""
    from partial_servo.files.output_folders import write_manifest

    os.makedirs(folder)
    for name in names:
        with open(os.path.join(folder, name), "w") as stream:
            stream.write(f"old {name}")
    write_manifest(str(folder), command, names)
    return snapshot(folder)


def leftovers(parent):
    """Temporary siblings a writer left behind."""
    return [name for name in os.listdir(parent) if name.startswith(".")]


@pytest.fixture
def no_work(monkeypatch):
    """Any simulation, sweep run, analysis or diagram build fails the test: the error must come first."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the long work started before the bad input was refused")

    import partial_servo.analysis.study as study
    import partial_servo.campaign.sweep as sweep
    import partial_servo.pipeline as pipeline
    import partial_servo.report.draw as draw
    import partial_servo.report.meshcat as meshcat

    monkeypatch.setattr(pipeline, "run", forbidden)
    monkeypatch.setattr(sweep, "run", forbidden)
    monkeypatch.setattr(study, "analyse", forbidden)
    monkeypatch.setattr(draw, "build_for_drawing", forbidden)
    monkeypatch.setattr(meshcat, "make_meshcat", forbidden)


# 1. Bad output paths are refused up front, with exit 2.


@pytest.mark.parametrize(
    "command, make",
    [
        ("simulate --out {file}", None),
        ("simulate --out {file}/sub", None),
        ("simulate --out /proc/partial-servo-out", None),
        ("simulate-cell --record {folder}", None),
        ("simulate-cell --record /proc/partial-servo/replay.html", None),
        ("draw --out {folder}", "folder.svg"),
        ("draw --out /proc/partial-servo.svg", None),
        ("draw --out {file}/rod.svg", None),
        ("sweep --out {file}", None),
        ("sweep --out /proc/partial-servo-sweep", None),
        ("analyse --out {file}", None),
    ],
)
def test_bad_output_paths_fail_before_the_work_with_exit_2(command, make, tmp_path, no_work, capsys):
    file = tmp_path / "a_file"
    file.write_text("not a folder")
    folder = tmp_path / (make or "a_folder")
    folder.mkdir()
    task, *rest = command.format(file=file, folder=folder).split()
    args = {
        "simulate": ["simulate", POINT],
        "simulate-cell": ["simulate", CELL],
        "draw": ["draw", ROD],
        "sweep": ["sweep", POINT, "--param", "controller.lam", "--values", "0.2,0.3"],
        "analyse": ["analyse", ROD, "--quick"],
    }[task] + rest
    assert main(args) == 2
    one_error_line(capsys)
    assert file.read_text() == "not a folder" and os.listdir(folder) == []
    assert leftovers(tmp_path) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_unwritable_output_folder_fails_up_front(tmp_path, no_work, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert main(["simulate", POINT, "--out", str(locked / "run")]) == 2
    finally:
        locked.chmod(0o700)
    one_error_line(capsys, "cannot write in the folder")


def test_an_output_folder_holding_other_files_is_not_replaced(tmp_path, no_work, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["simulate", POINT, "--out", str(tmp_path)]) == 2
    one_error_line(capsys, "notes.txt")
    assert (tmp_path / "notes.txt").read_text() == "mine"


# 2. Output folders and files are replaced whole, never mixed with an earlier run's.


def test_a_point_run_replaces_a_rod_folder_whole(tmp_path):
    out = tmp_path / "run"
    earlier_run(out)
    assert main(["simulate", POINT, "--out", str(out)]) == 0
    assert not (out / "subtask_errors.png").exists()
    assert json.loads((out / "summary.json").read_text())["task"] == "PointTask"
    assert leftovers(tmp_path) == []


def test_a_failure_while_writing_keeps_the_earlier_folder(tmp_path, monkeypatch, capsys):
    import partial_servo.report.outputs as outputs

    out = tmp_path / "run"
    before = earlier_run(out)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs, "write_trajectory", interrupted)
    assert main(["simulate", POINT, "--out", str(out)]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "partial-servo: interrupted"
    assert snapshot(out) == before
    assert leftovers(tmp_path) == []


def test_a_sweep_over_another_key_leaves_no_old_fig5(tmp_path):
    out = tmp_path / "sweep"
    earlier_run(out, ("sweep.csv", "fig4.png", "fig5.png"), command="sweep")
    assert (
        main(
            [
                "sweep",
                POINT,
                "--param",
                "calibration.r_error",
                "--values",
                "0,0.5",
                "--set",
                "stop.max_steps=50",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert sorted(os.listdir(out)) == ["fig4.png", "manifest.json", "sweep.csv"]
    assert leftovers(tmp_path) == []


def test_an_interrupted_record_leaves_no_empty_folder(tmp_path, monkeypatch, capsys):
    import partial_servo.pipeline as pipeline
    import partial_servo.report.meshcat as meshcat

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(meshcat, "make_meshcat", lambda host: FakeMeshcat())
    monkeypatch.setattr(pipeline, "run", interrupted)
    assert main(["simulate", CELL, "--record", str(tmp_path / "dir" / "replay.html")]) == 130
    assert os.listdir(tmp_path) == []


class FakeMeshcat:
    def StaticHtml(self):
        return "<html>replay</html>"

    def web_url(self):
        return "http://localhost:7000"


def test_a_record_inside_the_out_folder_survives_the_folder_replace(tmp_path, monkeypatch):
    # make demo: --out out/insertion --record out/insertion/replay.html
    import partial_servo.pipeline as pipeline
    import partial_servo.report.meshcat as meshcat
    from partial_servo.scenario import load_scenario

    real_run = pipeline.run
    monkeypatch.setattr(meshcat, "make_meshcat", lambda host: FakeMeshcat())
    monkeypatch.setattr(pipeline, "run", lambda scenario, **kwargs: real_run(load_scenario(POINT)))
    out = tmp_path / "insertion"
    earlier_run(out, ("summary.json", "replay.html", "fig9.png"))
    assert main(["simulate", CELL, "--out", str(out), "--record", str(out / "replay.html")]) == 0
    assert (out / "replay.html").read_text() == "<html>replay</html>"
    assert not (out / "fig9.png").exists() and (out / "summary.json").exists()
    assert leftovers(tmp_path) == []


def test_a_record_file_is_written_whole(tmp_path, monkeypatch):
    import partial_servo.pipeline as pipeline
    import partial_servo.report.meshcat as meshcat
    from partial_servo.scenario import load_scenario

    real_run = pipeline.run
    monkeypatch.setattr(meshcat, "make_meshcat", lambda host: FakeMeshcat())
    monkeypatch.setattr(pipeline, "run", lambda scenario, **kwargs: real_run(load_scenario(POINT)))
    record = tmp_path / "replays" / "replay.html"
    assert main(["simulate", CELL, "--record", str(record)]) == 0
    assert record.read_text() == "<html>replay</html>"
    assert os.listdir(record.parent) == ["replay.html"]


def test_the_staged_folder_is_all_or_nothing(tmp_path):
    from partial_servo.report.outputs import staged_folder

    out = tmp_path / "run"
    before = earlier_run(out)
    with pytest.raises(KeyboardInterrupt):
        with staged_folder(str(out), "simulate") as folder:
            (open(os.path.join(folder, "summary.json"), "w")).close()
            raise KeyboardInterrupt
    assert snapshot(out) == before and leftovers(tmp_path) == []
    with staged_folder(str(out), "simulate") as folder:
        with open(os.path.join(folder, "analysis.json"), "w") as stream:
            stream.write("new")
    after = snapshot(out)
    assert sorted(after) == ["analysis.json", "manifest.json"] and after["analysis.json"] == b"new"
    assert json.loads(after["manifest.json"])["files"] == ["analysis.json"]
    assert leftovers(tmp_path) == []
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask  # as mkdir makes it, not mkdtemp's 0o700


def test_draw_replaces_its_files_whole(tmp_path):
    out = tmp_path / "rod.dot"
    out.write_text("old")
    assert main(["draw", ROD, "--out", str(out)]) == 0
    assert "name=controller" in out.read_text()
    assert out.read_text().startswith("// written by partial-servo draw\n")
    assert os.listdir(tmp_path) == ["rod.dot"]


# 3. Ctrl-C: one line, exit 130, the earlier folder untouched.


def test_ctrl_c_during_a_long_simulate_keeps_the_earlier_folder(tmp_path):
    out = tmp_path / "run"
    before = earlier_run(out)
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "partial_servo.cli",
            "simulate",
            ROD,
            "--set",
            "policy.name=static",
            "--set",
            "stop.max_steps=200000",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        # a shell's background job ignores SIGINT, and Python then keeps ignoring it
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        time.sleep(3.0)
        assert process.poll() is None, process.communicate()
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert err.strip().splitlines()[-1] == "partial-servo: interrupted"
    assert err.count("partial-servo: interrupted") == 1
    assert snapshot(out) == before
    assert leftovers(tmp_path) == []


# 4. Negative numbers after --pose and --values.


def test_a_negative_pose_is_read(monkeypatch):
    import partial_servo.analysis.study as study

    seen = {}

    def analyse(scenario, pose, theta, quick=False, compare=None, progress=True):
        seen["pose"], seen["theta"] = pose.tolist(), theta
        return {"eig_A": [0.5], "eig_Jpers_pinvJweak": [1.0], "cycle": {"at_scenario": {}}}, None

    monkeypatch.setattr(study, "analyse", analyse)
    assert main(["analyse", ROD, "--pose", ROD_POSE, "--theta", "-0.3"]) == 0
    assert seen == {"pose": [-0.04, 0.03, 0.05, -0.2, 0.15], "theta": -0.3}


@pytest.mark.parametrize("values", ["-0.2,0,0.2", "-0.2:0.2:0.2"])
def test_negative_sweep_values_are_read(values, tmp_path):
    out = tmp_path / "sweep"
    assert (
        main(
            [
                "sweep",
                POINT,
                "--param",
                "calibration.r_error",
                "--values",
                values,
                "--set",
                "stop.max_steps=30",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    with open(out / "sweep.csv") as stream:
        assert [float(row["value"]) for row in csv.DictReader(stream)] == [-0.2, 0.0, 0.2]


# 5. and 7. Bad values and files: one line naming the problem, exit 2.


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["sweep", POINT, "--param", "controller.lam", "--values", "0.1:inf:0.1"], "finite"),
        (["sweep", POINT, "--param", "controller.lam", "--values", "0.1,nan"], "finite"),
        (["sweep", POINT, "--param", "controller.lam", "--values", "0.9:0.1:0.1"], "need start <= stop and step > 0"),
        (["simulate", POINT, "--set", "camera.seed=-1"], "camera.seed must lie in [0, 2^32)"),
        (["simulate", CELL, "--set", "task.width=100000"], "task.width must lie in [64, 8192]; got 100000"),
        (["simulate", POINT, "--set", "calibration=null"], "'calibration' must be a mapping"),
        (["simulate", POINT, "--set", "task.p0=null"], "task.p0 must be set"),
        (["analyse", ROD, "--theta", "nan"], "--theta must be a finite number"),
        (["analyse", ROD, "--theta", "inf"], "--theta must be a finite number"),
    ],
)
def test_bad_values_give_one_line_and_exit_2(args, fragment, no_work, capsys):
    assert main(args) == 2
    one_error_line(capsys, fragment)


def test_a_binary_scenario_file_is_refused(tmp_path, no_work, capsys):
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\x00\xff\xfe\x80 binary")
    assert main(["simulate", str(path)]) == 2
    one_error_line(capsys, "not a text (UTF-8) file")


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n"])
def test_an_empty_scenario_file_is_named_empty(text, tmp_path, no_work, capsys):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    assert main(["simulate", str(path)]) == 2
    assert "is empty" in one_error_line(capsys)


def test_a_duplicate_key_is_refused_with_its_line(tmp_path, no_work, capsys):
    path = tmp_path / "twice.yaml"
    text = open(POINT).read().replace("  lam: 0.3", "  lam: 0.3\n  lam: 0.5")
    path.write_text(text)
    line = [n for n, row in enumerate(text.splitlines(), 1) if row.startswith("  lam: 0.5")][0]
    assert main(["simulate", str(path)]) == 2
    message = one_error_line(capsys, "duplicate key 'lam'")
    assert f"line {line}" in message


def test_a_duplicate_key_in_an_override_is_refused(no_work, capsys):
    assert main(["simulate", POINT, "--set", "controller={lam: 0.2, lam: 0.4}"]) == 2
    one_error_line(capsys, "duplicate key 'lam'")


# 6. Sweeps are bounded and load their scenarios lazily.


@pytest.mark.parametrize("values", ["0.01:1.99:0.0001", "0:1:1e-12", ",".join(["0.5"] * 10_001)])
def test_too_many_sweep_values_are_refused_at_once(values, no_work, capsys, monkeypatch):
    import partial_servo.campaign.sweep as sweep

    loaded, real_load = [], sweep.load_scenario

    def counting_load(*args, **kwargs):
        loaded.append(args)
        return real_load(*args, **kwargs)

    monkeypatch.setattr(sweep, "load_scenario", counting_load)
    assert main(["sweep", POINT, "--param", "controller.lam", "--values", values]) == 2
    one_error_line(capsys, "at most 10000")
    assert len(loaded) <= 1  # refused before a scenario per value was made


def test_a_sweep_loads_its_scenarios_as_it_runs(monkeypatch):
    import partial_servo.campaign.sweep as sweep

    loads = []
    real_load = sweep.load_scenario

    def load(*args, **kwargs):
        loads.append(args)
        return real_load(*args, **kwargs)

    class Stop(Exception):
        pass

    def run(scenario):
        raise Stop

    monkeypatch.setattr(sweep, "load_scenario", load)
    monkeypatch.setattr(sweep, "run", run)
    with pytest.raises(Stop):
        sweep.run_sweep(POINT, "controller.lam", sweep.parse_values("0.01:1.99:0.001"), progress=False)
    assert len(loads) <= 5


def test_a_bad_value_late_in_a_sweep_is_refused_before_the_first_run(no_work, capsys):
    assert main(["sweep", POINT, "--param", "controller.lam", "--values", "0.5:2.5:0.5"]) == 2
    one_error_line(capsys, "controller.lam must lie")


def test_a_sweep_of_a_vector_key_says_it_is_a_vector(no_work, capsys):
    assert main(["sweep", ROD, "--param", "task.p0", "--values", "1,2"]) == 2
    message = one_error_line(capsys, "--param task.p0 is a vector (5 numbers")
    assert "not iterable" not in message and "simulate --set 'task.p0=[...]'" in message and "!Choice" in message


def test_a_static_sweep_warns_once_with_its_count(caplog):
    # One warning for the sweep and its Fig. 5 rows (not one per value), under -q too.
    static = ["--set", "policy.name=static", "--set", "stop.max_steps=5"]
    with caplog.at_level(logging.WARNING):
        assert main(["-q", "sweep", POINT, *static, "--param", "controller.lam", "--values", "0.1:0.5:0.1"]) == 0
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 1 and "policy 'static'" in warned[0], warned
    assert warned[0].endswith("(at all 5 values of controller.lam)")


# 9. draw without Graphviz.


def test_draw_without_graphviz_exits_2_and_keeps_the_dot(tmp_path, monkeypatch, capsys):
    import shutil

    monkeypatch.setattr(shutil, "which", lambda name, *args, **kwargs: None)
    out = tmp_path / "rod.svg"
    assert main(["draw", ROD, "--out", str(out)]) == 2
    assert "graphviz" in one_error_line(capsys)
    assert "name=controller" in (tmp_path / "rod.dot").read_text()
    assert not out.exists()
    assert leftovers(tmp_path) == []


# 10. Habits: --version, --quiet, -v after the subcommand, the hint without --out, the help.


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"partial-servo {__version__}" == "partial-servo 0.1.0"


@pytest.mark.parametrize("command", ["simulate", "sweep", "analyse", "draw", "campaign"])
def test_version_after_the_subcommand(capsys, command):
    # Before any required argument is checked: "partial-servo simulate --version" needs no scenario.
    assert main([command, "--version"]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == f"partial-servo {__version__}" and captured.err == ""


def test_quiet_and_verbose_after_the_subcommand(tmp_path, caplog):
    caplog.set_level(logging.DEBUG)
    assert main(["draw", ROD, "--out", str(tmp_path / "a.dot"), "--quiet"]) == 0
    assert not [r for r in caplog.records if r.levelno < logging.WARNING and r.name.startswith("partial_servo")]
    caplog.clear()
    assert main(["simulate", POINT, "-v", "--out", str(tmp_path / "run")]) == 0
    names = {r.name for r in caplog.records if r.levelno == logging.DEBUG}
    assert any(name.startswith("partial_servo") for name in names)
    assert not [name for name in names if name.split(".")[0] in ("matplotlib", "PIL")]
    caplog.clear()
    assert main(["-q", "simulate", POINT]) == 0
    assert not [r for r in caplog.records if r.levelno < logging.WARNING and r.name.startswith("partial_servo")]


def test_simulate_without_out_says_nothing_was_written(caplog):
    caplog.set_level(logging.INFO)
    assert main(["simulate", POINT]) == 0
    assert any("nothing written" in r.getMessage() and "--out" in r.getMessage() for r in caplog.records)


def test_help_shows_examples_and_each_tasks_pose_order(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "--pose X,Y,Z,dalpha,dbeta for the rod, X,Z for the point" in " ".join(out.split())
    assert "partial-servo simulate diagrams/" in out
    assert main(["draw", "--help"]) == 0
    draw_help = " ".join(capsys.readouterr().out.split())
    assert "--set KEY=VALUE override" in draw_help


def test_usage_errors_are_one_line_with_exit_2(capsys):
    assert main(["simulate"]) == 2
    one_error_line(capsys, "scenario")
    assert main(["sweep", POINT, "--values", "1"]) == 2
    one_error_line(capsys, "--param")


def test_every_bench_option_has_a_help_text():
    for path in glob.glob(os.path.join(ROOT, "bench", "*.py")):
        tree = ast.parse(open(path).read())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "add_argument":
                assert "help" in [k.arg for k in node.keywords], f"{os.path.basename(path)}:{node.lineno}"
