"""Convergence-basin maps (``analyse --basin``): the batch twin's caller."""

import csv
import json
import pathlib

import numpy as np
import pytest

from partial_servo.analysis import basin
from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.cli import main
from partial_servo.scenario import ScenarioError, load_scenario

DIAGRAMS = pathlib.Path(__file__).resolve().parents[1] / "diagrams"
POINT, ROD = str(DIAGRAMS / "point_2d.yaml"), str(DIAGRAMS / "rod_3d.yaml")


def test_the_map_is_the_twin_run_start_by_start_and_the_diagram_agrees():
    scenario = load_scenario(ROD, ["policy.name=time_sharing"])
    result = basin.basin_map(scenario, (0, 2), grid=(7, 5), checks=4)
    assert result.looks.shape == (5, 7)
    for row, column in ((0, 0), (2, 3), (4, 6)):
        p0 = np.array(scenario.task.p0, dtype=float)
        p0[0], p0[2] = result.a[column], result.b[row]
        alone = run_batch(scenario, p0=p0[None, :], kernel="general")
        assert result.looks[row, column] == alone.steps[0]
    assert result.a[0] == -0.1 and result.b[-1] == pytest.approx(0.12)  # +-2 |p0| of X and Z
    summary = result.summary()
    assert summary["diagram_check"]["points"] == 4
    assert summary["diagram_check"]["agree"] == 4  # time sharing: no round-off tail here
    assert summary["converged_fraction"] == 1.0


def test_until_converged_gives_the_same_looks_and_travel():
    scenario = load_scenario(ROD, ["policy.name=paper", "camera.pixel_noise=0.3"])
    rng = np.random.default_rng(3)
    p0 = np.asarray(scenario.task.p0) + rng.uniform(-0.03, 0.03, (3000, 5))
    full = run_batch(scenario, p0=p0, steps=400, chunk_size=500)
    early = run_batch(scenario, p0=p0, steps=400, chunk_size=500, until_converged=True)
    np.testing.assert_array_equal(early.steps, full.steps)
    np.testing.assert_array_equal(early.travel, full.travel)


def test_the_command_writes_the_map(tmp_path):
    out = tmp_path / "basin"
    args = ["analyse", POINT, "--basin", "X,Z", "--grid", "40x30", "--check", "3", "--span", "-8:8,-6:6"]
    assert main(["-q", *args, "--out", str(out)]) == 0
    summary = json.loads((out / "basin.json").read_text())
    assert summary["grid"] == [40, 30] and summary["starts"] == 1200
    assert summary["span"] == [[-8.0, 8.0], [-6.0, 6.0]]
    assert summary["coordinates"] == ["X", "Z"] and summary["policy"] == "paper"
    with open(out / "basin.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 1200 and set(rows[0]) == {"X", "Z", "looks", "converged", "roundoff_sensitive"}
    looks = np.array([int(row["looks"]) for row in rows])
    assert np.median(looks) == summary["looks_median"]
    assert (out / "basin.png").stat().st_size > 10_000
    assert json.loads((out / "manifest.json").read_text())["command"] == "analyse"


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--basin", "X"], "two different pose coordinates"),
        (["--basin", "X,X"], "two different pose coordinates"),
        (["--basin", "X,Q"], "X, Z"),
        (["--basin", "X,Z", "--grid", "1"], "--grid"),
        (["--basin", "X,Z", "--grid", "ax3"], "--grid"),
        (["--basin", "X,Z", "--span", "1:0,0:1"], "LOW < HIGH"),
        (["--basin", "X,Z", "--pose", "1,2"], "no --pose"),
        (["--basin", "X,Z", "--set", "controller.name=estimating"], "does not apply"),
    ],
)
def test_bad_basin_requests_exit_2_with_one_line(extra, message, capsys):
    assert main(["analyse", POINT, *extra]) == 2
    assert message in capsys.readouterr().err


def test_a_rod_coordinate_is_named_by_the_rod_labels():
    scenario = load_scenario(ROD)
    assert basin.parse_coordinates("dalpha,Y", scenario.task) == (3, 1)
    with pytest.raises(ScenarioError, match="dbeta"):
        basin.parse_coordinates("X,theta", scenario.task)
