"""No command deletes a file it did not write: an output folder is replaced only when its
manifest.json is ours, lists every file in it and names the same command (another command's
folder with --force); anything else is refused with one line before any work."""

import json
import os

import pytest

from conftest import scenario_path
from partial_servo import __version__
from partial_servo.cli import main
from partial_servo.files.output_folders import (
    MANIFEST,
    OutputPathError,
    check_output_folder,
    folder_files,
    read_manifest,
    write_manifest,
)

POINT = scenario_path("point_2d.yaml")
QUICK = ["--set", "stop.max_steps=3", "--no-figures"]


def error_line(capsys):
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith("partial-servo: error:"), err
    return err


def users_folder(path):
    path.mkdir()
    (path / "my_plot.png").write_bytes(b"\x89PNG mine")
    (path / "mydata.csv").write_text("a,b\n1,2\n")
    return {name: (path / name).read_bytes() for name in os.listdir(path)}


def contents(path):
    return {name: (path / name).read_bytes() for name in folder_files(path)}


def test_a_folder_of_the_users_files_is_refused_and_kept(tmp_path, capsys):
    out = tmp_path / "mine"
    before = users_folder(out)
    assert main(["simulate", POINT, *QUICK, "--out", str(out)]) == 2
    assert "did not write" in error_line(capsys)
    assert contents(out) == before


@pytest.mark.parametrize(
    "command",
    [
        ["sweep", "-q", POINT, "--param", "controller.lam", "--values", "0.3,0.6"],
        ["analyse", scenario_path("rod_3d.yaml"), "--quick"],
    ],
)
def test_every_folder_command_refuses_the_users_files(command, tmp_path, capsys):
    out = tmp_path / "mine"
    before = users_folder(out)
    assert main([*command, "--out", str(out)]) == 2
    error_line(capsys)
    assert contents(out) == before


def test_force_never_replaces_the_users_files(tmp_path, capsys):
    out = tmp_path / "mine"
    before = users_folder(out)
    assert main(["simulate", POINT, *QUICK, "--force", "--out", str(out)]) == 2
    error_line(capsys)
    assert contents(out) == before


def test_a_run_writes_its_manifest_and_replaces_its_own_folder(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", POINT, *QUICK, "--out", str(out)]) == 0
    manifest = read_manifest(out)
    assert manifest["command"] == "simulate" and manifest["version"] == __version__
    assert manifest["files"] == [name for name in folder_files(out) if name != MANIFEST]
    assert manifest["files"] == ["summary.json", "trajectory.csv"]
    first = (out / "summary.json").read_text()
    assert main(["simulate", POINT, "--set", "stop.max_steps=4", "--no-figures", "--out", str(out)]) == 0
    assert (out / "summary.json").read_text() != first


def test_a_file_the_user_added_to_an_output_folder_is_refused_and_kept(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", POINT, *QUICK, "--out", str(out)]) == 0
    (out / "notes.txt").write_text("mine")
    (out / "extra").mkdir()
    (out / "extra" / "more.csv").write_text("mine too")
    before = contents(out)
    assert main(["simulate", POINT, *QUICK, "--out", str(out)]) == 2
    assert "'extra/more.csv' and 1 more" in error_line(capsys)
    assert contents(out) == before


def test_another_commands_folder_needs_force(tmp_path, capsys):
    out = tmp_path / "fig4"
    assert (
        main(
            [
                "sweep",
                "-q",
                POINT,
                "--param",
                "controller.lam",
                "--values",
                "0.3,0.6",
                "--set",
                "stop.max_steps=3",
                "--no-fig5",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    before = contents(out)
    assert main(["simulate", POINT, *QUICK, "--out", str(out)]) == 2
    line = error_line(capsys)
    assert "'partial-servo sweep'" in line and "--force" in line
    assert contents(out) == before
    assert main(["simulate", POINT, *QUICK, "--force", "--out", str(out)]) == 0
    assert read_manifest(out)["command"] == "simulate" and not (out / "sweep.csv").exists()


def test_a_folder_without_a_manifest_or_with_a_broken_one_is_refused(tmp_path, capsys):
    old = tmp_path / "old"  # an older version's folder: outputs but no manifest
    old.mkdir()
    (old / "summary.json").write_text("{}")
    assert main(["simulate", POINT, *QUICK, "--out", str(old)]) == 2
    assert f"no {MANIFEST}" in error_line(capsys)
    (old / MANIFEST).write_text("{not json")
    assert main(["simulate", POINT, *QUICK, "--out", str(old)]) == 2
    assert "unreadable" in error_line(capsys)
    assert (old / "summary.json").read_text() == "{}"


def test_a_campaigns_folder_is_named_as_such(tmp_path, capsys):
    out = tmp_path / "campaign"
    out.mkdir()
    (out / "results.csv").write_text("trial\n")
    (out / "campaign.json").write_text("{}")
    write_manifest(str(out), "campaign", ["results.csv", "campaign.json"])
    assert main(["simulate", POINT, *QUICK, "--out", str(out)]) == 2
    assert "'partial-servo campaign'" in error_line(capsys)
    assert (out / "results.csv").read_text() == "trial\n"


def test_a_campaign_refuses_another_commands_folder(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", POINT, *QUICK, "--out", str(out)]) == 0
    assert main(["campaign", scenario_path("campaigns/rod_3d_policies.yaml"), "--trials", "1", "--out", str(out)]) == 2
    assert "'partial-servo simulate', not a campaign's" in error_line(capsys)
    assert sorted(os.listdir(out)) == [MANIFEST, "summary.json", "trajectory.csv"]


def test_the_library_writer_checks_too(tmp_path):
    # write_run outside the command line: the check at the moment of the replace.
    from partial_servo.pipeline import run
    from partial_servo.report.outputs import write_run
    from partial_servo.scenario import load_scenario

    out = tmp_path / "mine"
    before = users_folder(out)
    record = run(load_scenario(POINT, ["stop.max_steps=3"]))
    with pytest.raises(OutputPathError, match="did not write"):
        write_run(record, str(out), draw_figures=False)
    assert contents(out) == before
    assert [name for name in os.listdir(tmp_path) if name.startswith(".")] == []


def test_an_empty_folder_or_one_holding_only_a_manifest_is_written(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    check_output_folder(str(empty), "simulate")
    write_manifest(str(empty), "sweep", [])
    check_output_folder(str(empty), "simulate")
    assert json.loads((empty / MANIFEST).read_text())["files"] == []


def test_draw_keeps_a_dot_file_it_did_not_write(tmp_path, capsys):
    dot = tmp_path / "rod.dot"
    dot.write_text("digraph mine {}\n")
    assert main(["draw", scenario_path("rod_3d.yaml"), "--out", str(tmp_path / "rod.svg")]) == 2
    assert "--force" in error_line(capsys)
    assert dot.read_text() == "digraph mine {}\n"
