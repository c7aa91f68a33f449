"""The command line, as a user runs it."""

import csv
import json
import os
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT, scenario_path
from partial_servo.cli import main
from partial_servo.report.outputs import trajectory_columns
from partial_servo.scenario import load_scenario


def test_simulate_writes_summary_trajectory_and_figures(tmp_path):
    out = tmp_path / "rod"
    assert main(["simulate", scenario_path("rod_3d.yaml"), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] is True
    assert summary["final_position_error_m"] < 1e-3 and summary["final_angle_error_deg"] < 1.0
    for key in ("steps", "travel", "final_image_error", "scenario", "unmeasurable_steps"):
        assert key in summary
    assert summary["scenario"]["controller"]["lam"] == 0.3
    assert summary["scenario"]["task"]["kind"] == "RodTask" and summary["task"] == "RodTask"
    with open(out / "trajectory.csv") as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == trajectory_columns(load_scenario(scenario_path("rod_3d.yaml")))
    assert len(rows) == summary["steps"] + 2  # header + rows 0..steps
    for name in ("image_error", "camera_angle", "path", "subtask_errors"):
        assert (out / f"{name}.png").stat().st_size > 10_000


def test_an_estimating_run_says_theorem1_does_not_apply_and_what_its_estimate_did(tmp_path):
    out = tmp_path / "fewest"
    assert main(["-q", "simulate", scenario_path("rod_3d_fewest_looks.yaml"), "--no-figures", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    theorem1, estimator = summary["theorem1"], summary["estimator"]
    assert summary["converged"] and summary["steps"] == 2
    assert theorem1["applies"] is False and "holds" not in theorem1 and "paper's law" in theorem1["reason"]
    assert (theorem1["moves_by_paper_law"], theorem1["moves_on_estimate"]) == (1, 1)
    with open(out / "trajectory.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert estimator["first_confident_step"] == 1 == min(j for j, r in enumerate(rows) if r["confident"] == "1")
    assert (estimator["moves_by_paper_law"], estimator["moves_on_estimate"], estimator["inconsistent_images"]) == (
        1,
        1,
        0,
    )
    assert estimator["final_covariance_trace"] == float(rows[-1]["covariance_trace"])
    final = [float(rows[-1][f"Phat_{k}"]) - float(rows[-1][f"P_{k}"]) for k in ("X", "Y", "Z", "dalpha", "dbeta")]
    assert estimator["final_estimate_error"] == pytest.approx(final, abs=1e-12)
    assert all(r["block_margin"] == "" for r in rows)  # no block check where the theorem does not apply


def test_simulate_with_overrides(tmp_path):
    out = tmp_path / "p"
    assert (
        main(
            [
                "simulate",
                scenario_path("point_2d.yaml"),
                "--set",
                "controller.lam=0.2",
                "--set",
                "task.p0=[3, -2]",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"]["controller"]["lam"] == 0.2 and summary["scenario"]["task"]["p0"] == [3.0, -2.0]
    assert summary["converged"] and summary["final_distance"] < 0.01


def test_sweep_writes_csv_and_figures(tmp_path):
    out = tmp_path / "sweep"
    assert (
        main(
            [
                "sweep",
                scenario_path("point_2d.yaml"),
                "--param",
                "controller.lam",
                "--values",
                "0.1:0.5:0.2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    with open(out / "sweep.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert [float(r["value"]) for r in rows] == [0.1, 0.3, 0.5]
    assert all(r["converged"] == "1" for r in rows)
    assert (out / "fig4.png").exists() and (out / "fig5.png").exists()


def test_sweep_comma_values_of_a_nested_key(tmp_path):
    out = tmp_path / "cal"
    assert (
        main(
            [
                "sweep",
                scenario_path("point_2d.yaml"),
                "--param",
                "calibration.r_error",
                "--values",
                "0,0.5",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert (out / "sweep.csv").read_text().count("\n") == 3


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "no/such/file.yaml"], "cannot read scenario file"),
        (
            ["simulate", scenario_path("point_2d.yaml"), "--set", "controller.lam=3"],
            "controller.lam must lie in (0, 2)",
        ),
        (["simulate", scenario_path("point_2d.yaml"), "--set", "policy.name=nope"], "policy.name must be one of"),
        (
            ["simulate", scenario_path("point_2d.yaml"), "--set", "lam=0.2"],
            "unknown key 'lam'; it is now 'controller.lam'",
        ),
        (
            ["simulate", scenario_path("point_2d.yaml"), "--record", "replay.html"],
            "only a task that draws in Meshcat can",
        ),
        (
            ["simulate", scenario_path("rod_insertion.yaml"), "--meshcat-wait", "none"],
            "--meshcat-wait goes with --meshcat",
        ),
        (
            ["simulate", scenario_path("rod_insertion.yaml"), "--meshcat", "--meshcat-serve", "-1"],
            "--meshcat-serve must be a finite number of seconds >= 0",
        ),
        (["simulate", scenario_path("rod_insertion.yaml"), "--meshcat", "--meshcat-wait", "enter"], "invalid choice"),
        (["sweep", scenario_path("point_2d.yaml"), "--param", "controller.lam", "--values", "a:b"], "--values"),
        (
            ["sweep", scenario_path("point_2d.yaml"), "--param", "controller.lam", "--values", "0.5,2.5"],
            "controller.lam must lie",
        ),
        (["sweep", scenario_path("point_2d.yaml"), "--param", "lam", "--values", "0.5"], "it is now 'controller.lam'"),
    ],
)
def test_bad_input_gives_one_line_and_exit_2(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("partial-servo: error:") and message in err
    assert len(err.splitlines()) == 1


def test_console_script_reports_errors_without_a_traceback():
    result = subprocess.run(
        [sys.executable, "-m", "partial_servo.cli", "simulate", scenario_path("point_2d.yaml"), "--set", "camera.r=-2"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ},
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "camera.r must lie in (0, 1000]; got -2" in result.stderr


def test_draw_writes_the_diagram_description(tmp_path):
    # A .dot picture needs no Graphviz.
    out = tmp_path / "rod.dot"
    assert main(["draw", scenario_path("rod_3d.yaml"), "--out", str(out)]) == 0
    dot = out.read_text()
    for name in ("robot", "camera", "measurement", "controller", "policy"):
        assert f"name={name}" in dot


def test_draw_writes_the_same_description_every_time(tmp_path):
    # Drake names the graph and its nodes by process-wide system ids and lists the edges in the
    # order of the systems' addresses: draw renumbers and sorts them, so that a redrawn picture
    # changes only with the diagram.
    first, second, other = tmp_path / "a.dot", tmp_path / "b.dot", tmp_path / "c.dot"
    for out in (first, second):
        assert main(["draw", scenario_path("rod_insertion.yaml"), "--out", str(out)]) == 0
    command = [sys.executable, "-m", "partial_servo.cli", "-q", "draw", scenario_path("rod_insertion.yaml")]
    result = subprocess.run([*command, "--out", str(other)], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    text = first.read_text()
    assert second.read_text() == text and other.read_text() == text
    assert "digraph _0 {" in text and "Source_0_" in text


def test_stable_dot_renumbers_the_ids_and_sorts_the_edges():
    from partial_servo.report.draw import stable_dot

    text = "\n".join(
        [
            "digraph _14 {",
            "subgraph cluster14diagram {",
            "s20 [shape=none, label=<name=s20 keeps its name>];",
            's16 [shape=none, label=<<TD PORT="u0">Source_33_pose</TD>>];',
            "}",
            "s20:y1:e -> s16:u0:w",
            "s16:y0:e -> s20:u0:w",
            "s20:y0:e -> s16:u1:w",
            "}",
        ]
    )
    assert stable_dot(text).splitlines() == [
        "digraph _0 {",
        "subgraph cluster0diagram {",
        "s1 [shape=none, label=<name=s20 keeps its name>];",
        's2 [shape=none, label=<<TD PORT="u0">Source_0_pose</TD>>];',
        "}",
        "s1:y0:e -> s2:u1:w",
        "s1:y1:e -> s2:u0:w",
        "s2:y0:e -> s1:u0:w",
        "}",
    ]


def test_draw_hands_the_description_to_graphviz(tmp_path, monkeypatch):
    # A stand-in for Graphviz's dot on PATH (the real one may be missing): the picture is what
    # dot wrote, rendered from the .dot file written beside it.
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "dot"
    fake.write_text('#!/bin/sh\n# dot -Tsvg IN -o OUT\nprintf "<svg>%s</svg>" "$1" > "$4"\n')
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    out = tmp_path / "rod.svg"
    assert main(["draw", scenario_path("rod_3d.yaml"), "--out", str(out)]) == 0
    assert out.read_text() == "<svg>-Tsvg</svg>"
    assert "name=controller" in (tmp_path / "rod.dot").read_text()


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot is not installed (Debian: graphviz)")
def test_draw_renders_an_svg_with_graphviz(tmp_path):
    out = tmp_path / "rod.svg"
    assert main(["draw", scenario_path("rod_3d.yaml"), "--out", str(out)]) == 0
    assert out.read_text().lstrip().startswith(("<?xml", "<svg"))


def test_draw_rejects_an_unknown_picture_format(tmp_path, capsys):
    assert main(["draw", scenario_path("rod_3d.yaml"), "--out", str(tmp_path / "rod.gif")]) == 2
    assert ".svg, .png or .dot" in capsys.readouterr().err


def test_no_module_chooses_a_matplotlib_backend_or_uses_pyplot():
    # The figures are Figure objects on their own Agg canvas (report/canvas.py): nothing calls
    # matplotlib.use (a notebook keeps its inline backend) and nothing uses pyplot's global state.
    import ast

    def offends(node):
        if isinstance(node, ast.Import):
            return any(alias.name == "matplotlib.pyplot" for alias in node.names)
        if isinstance(node, ast.ImportFrom):
            return node.module == "matplotlib.pyplot" or (
                node.module == "matplotlib" and any(alias.name == "pyplot" for alias in node.names)
            )
        return (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "use"
            and isinstance(node.func.value, ast.Name)
            and node.func.value.id == "matplotlib"
        )

    package = os.path.join(ROOT, "src", "partial_servo")
    users = []
    for folder, _, names in os.walk(package):
        for name in names:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                with open(path, encoding="utf-8") as stream:
                    tree = ast.parse(stream.read())
                if any(offends(node) for node in ast.walk(tree)):
                    users.append(os.path.relpath(path, package))
    assert users == []


def test_simulate_no_figures_writes_the_summary_and_trajectory_only(tmp_path):
    out = tmp_path / "rod"
    assert main(["simulate", scenario_path("rod_3d.yaml"), "--out", str(out), "--no-figures"]) == 0
    assert sorted(os.listdir(out)) == ["manifest.json", "summary.json", "trajectory.csv"]
    assert json.loads((out / "summary.json").read_text())["converged"] is True


@pytest.mark.parametrize(
    "kind_file, line",
    [
        ("rod_3d.yaml", "final position error"),
        ("point_2d.yaml", "final distance to the goal"),
        ("stereo_occluded.yaml", "final position error"),
        ("ibvs_4points.yaml", "final camera pose error"),
    ],
)
def test_each_task_kind_logs_its_own_summary_line(kind_file, line, caplog):
    """The line after the common one comes from the task kind's ``summary_line`` hook, not from
    sniffing the summary's keys."""
    import logging

    from partial_servo.scenario import kind_of

    with caplog.at_level(logging.INFO, logger="partial_servo"):
        assert main(["simulate", scenario_path(kind_file), "--set", "stop.max_steps=30"]) == 0
    kind = kind_of(load_scenario(scenario_path(kind_file)).task)
    assert kind.summary_line.startswith("partial_servo.report.summary_lines:")
    assert any(record.getMessage().startswith(line) for record in caplog.records)


def test_the_cell_line_gives_the_clearance_and_what_counts_as_inserted():
    """Issue 35's defect: the tight cell's log said ``clearance 0.3 mm`` (its summary 0.25 mm)
    and did not say why an offset above the clearance is inserted."""
    from partial_servo.report.summary_lines import insertion_line
    from partial_servo.scenario import kind_of

    summary = {
        "inserted": True,
        "insertion_step": 5,
        "insertion_depth_mm": 22.6,
        "max_axis_offset_mm": 0.2527,
        "clearance_mm": 0.25,
        "inserted_axis_offset_limit_mm": 0.55,
        "renders": 10,
        "real_time_factor": 5.4,
    }
    line = insertion_line(summary)
    assert "max axis offset 0.253 mm (clearance 0.25 mm; inserted counts up to 0.55 mm" in line
    assert "polygonal bore" in line
    kind = kind_of(load_scenario(scenario_path("rod_insertion_tight.yaml")).task)
    assert kind.summary_line.endswith(":insertion_line") and kind.renders() == 2


def test_one_meshcat_refusal_for_the_command_line_and_the_pipeline():
    from partial_servo.pipeline import build
    from partial_servo.scenario import ScenarioError

    scenario = load_scenario(scenario_path("rod_3d.yaml"))
    with pytest.raises(
        ScenarioError,
        match=r"a Meshcat to draw in: only a task that draws in Meshcat can \(!InsertionCell\), not !RodTask",
    ):
        build(scenario, meshcat=object())


def test_keys_lists_the_paths_of_a_scenario_with_its_values(capsys):
    from partial_servo.scenario import kind_of
    from partial_servo.scenario.reference import keys_of

    path = scenario_path("rod_3d.yaml")
    assert main(["keys", path, "--set", "controller.lam=0.2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"# {path}: !RodTask,") and lines[1].split() == [
        "path",
        "value",
        "default",
        "unit",
        "allowed",
    ]
    rows = {line.split()[0]: line.split() for line in lines[2:]}
    expected = {key.path for key in keys_of(kind_of(load_scenario(path).task))}
    assert set(rows) == expected
    assert rows["controller.lam"][1:3] == ["0.2", "0.3"]  # the file's value with the override, the default
    assert rows["camera.r"][1:] == ["0.35", "0.35", "m", "(0,", "1000]"]
    assert main(["keys"]) == 0
    assert "task.insertion_depth" in capsys.readouterr().out  # every kind's keys
    assert main(["keys", path, "--set", "lambda=1"]) == 2
    assert "did you mean 'controller.lam'" in capsys.readouterr().err
