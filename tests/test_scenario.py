"""Scenario files: every file loads, overrides work, bad input gives one clear error."""

import glob
import logging
import os

import pytest

from conftest import DIAGRAMS, scenario_path
from partial_servo.scenario import (InsertionScenario, PointScenario, RodScenario, ScenarioError,
                                    StereoScenario, load_scenario)


@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(DIAGRAMS, "*.yaml"))))
def test_every_scenario_file_loads(path):
    scenario = load_scenario(path)
    assert isinstance(scenario, (PointScenario, RodScenario, StereoScenario, InsertionScenario))


def test_the_files_hold_the_seed_values():
    point = load_scenario(scenario_path("point_2d.yaml"))
    assert (point.p0, point.camera_step, point.eps, point.theta0) == ([7.0, 7.0], 0.2, 0.01, 0.0)
    rod = load_scenario(scenario_path("rod_3d.yaml"))
    assert rod.p0 == [0.05, 0.10, -0.06, 0.3, -0.2] and rod.lam == 0.3 and rod.switch_period == 10
    assert rod.r == 0.35


def test_overrides_parse_yaml_and_dotted_keys_keep_siblings():
    scenario = load_scenario(scenario_path("rod_3d.yaml"),
                             ["lam=0.5", "p0=[0.01, 0, 0, 0, 0]", "calibration.r_error=0.2",
                              "calibration.f_error=-0.1", "policy=paper"])
    assert scenario.lam == 0.5 and scenario.p0 == [0.01, 0.0, 0.0, 0.0, 0.0]
    assert scenario.calibration.r_error == 0.2 and scenario.calibration.f_error == -0.1
    assert scenario.policy == "paper" and scenario.switch_period == 10
    partial = load_scenario(scenario_path("rod_3d.yaml"), ["calibration.r_error=0.3"])
    assert partial.calibration.r_error == 0.3 and partial.calibration.f_error == 0.0


BAD_OVERRIDES = [
    (["lam=2.0"], "lam must lie in \\(0, 2\\)"),
    (["lam=0"], "lam must lie in \\(0, 2\\)"),
    (["lam=abc"], "key 'lam'"),
    (["r=0"], "r \\(camera radius\\) must be positive"),
    (["f=-5"], "f \\(focal length\\) must be positive"),
    (["policy=spiral"], "policy must be one of"),
    (["measurement=orthographic"], "measurement must be one of"),
    (["unknown_key=1"], "unknown_key"),
    (["calibration.typo=1"], "typo"),
    (["p0=[1, 2]"], "p0 must have 5 entries"),
    (["calibration.r_error=-1"], "calibration.r_error must be > -1"),
    (["first_direction=0.5"], "first_direction must be"),
    (["switch_period=0"], "switch_period"),
    (["first_subtask=wrist"], "first_subtask"),
    (["camera_step=0"], "camera_step must be positive"),
    (["lam=.nan"], "finite"),
    (["measurement=perspective", "p0=[0, 0, -0.5, 0, 0]"], "not measurable"),
    (["task=point_2d"], "'task' cannot be changed"),
    (["lam"], "not KEY=VALUE"),
]


@pytest.mark.parametrize("overrides, message", BAD_OVERRIDES)
def test_bad_values_are_rejected_with_a_clear_message(overrides, message):
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(scenario_path("rod_3d.yaml"), overrides)
    assert "\n" not in str(info.value)


def test_bad_files(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(tmp_path / "missing.yaml")
    (tmp_path / "a.yaml").write_text("task: rod_3d\nlam: [1\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text("task: helicopter\n")
    with pytest.raises(ScenarioError, match="'task' must be one of"):
        load_scenario(tmp_path / "b.yaml")
    (tmp_path / "c.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError, match="mapping"):
        load_scenario(tmp_path / "c.yaml")
    (tmp_path / "d.yaml").write_text("task: point_2d\nlam: fast\n")
    with pytest.raises(ScenarioError, match="key 'lam'"):
        load_scenario(tmp_path / "d.yaml")


def test_a_static_camera_is_allowed_but_warned_about(caplog):
    with caplog.at_level(logging.WARNING):
        scenario = load_scenario(scenario_path("point_2d.yaml"), ["policy=static"])
    assert scenario.policy == "static"
    assert "cannot converge" in caplog.text
