"""Scenario files: every file loads, the --set contract holds on every file, overrides into the
tagged task keep the file's other task fields, bad input gives one clear error."""

import glob
import logging
import os
import re

import pytest
from pydrake.systems.analysis import SimulatorConfig

from conftest import DIAGRAMS, scenario_path
from partial_servo.scenario import (
    IbvsPoints,
    InsertionCell,
    PointTask,
    RodTask,
    Scenario,
    ScenarioError,
    StereoRods,
    load_scenario,
    scenario_as_dict,
    variant,
)

FILES = sorted(glob.glob(os.path.join(DIAGRAMS, "*.yaml")))
KINDS = {
    "point_2d.yaml": PointTask,
    "rod_3d.yaml": RodTask,
    "stereo_occluded.yaml": StereoRods,
    "rod_insertion.yaml": InsertionCell,
    "point_2d_fewest_looks.yaml": PointTask,
    "rod_3d_fewest_looks.yaml": RodTask,
    "rod_insertion_fewest_looks.yaml": InsertionCell,
    "rod_insertion_tight.yaml": InsertionCell,
    "rod_insertion_7dof.yaml": InsertionCell,
    "ibvs_4points.yaml": IbvsPoints,
    "ibvs_2points.yaml": IbvsPoints,
}

# The public --set paths (README: the scenario contract) and a value to set.
CONTRACT = {
    "task.p0": None,  # the task's own size, below
    "camera.theta0": 0.1,
    "camera.step": 0.15,
    "camera.measurement": "perspective",
    "camera.pixel_noise": 0.3,
    "camera.seed": 7,
    "controller.lam": 0.25,
    "calibration.r_error": 0.07,
    "calibration.f_error": -0.03,
    "policy.name": "fixed_rotation",
    "policy.first_direction": -1.0,
    "stop.eps": 0.002,
    "stop.max_steps": 12,
    "robot.move_error": 0.05,
    "robot.move_noise": 0.001,
    "camera.step_error": 0.02,
    "camera.outlier_probability": 0.1,
    "camera.dropout_probability": 0.1,
}


def _get(scenario, path):
    node = scenario
    for part in path.split("."):
        node = getattr(node, part)
    return node


def test_a_missing_scenario_file_gets_the_nearest_name():
    with pytest.raises(ScenarioError, match=r"No such file or directory; did you mean '.*rod_3d.yaml'\?"):
        load_scenario(os.path.join(DIAGRAMS, "rod3d.yaml"))
    with pytest.raises(ScenarioError, match=r"No such file or directory$"):
        load_scenario(os.path.join(DIAGRAMS, "no_such_folder", "rod3d.yaml"))


def test_every_file_has_its_task_kind():
    assert {os.path.basename(f) for f in FILES} == set(KINDS)
    for path in FILES:
        scenario = load_scenario(path)
        assert isinstance(scenario, Scenario) and type(scenario.task) is KINDS[os.path.basename(path)]


def test_the_files_hold_the_seed_values():
    point = load_scenario(scenario_path("point_2d.yaml"))
    assert (point.task.p0, point.camera.step, point.stop.eps, point.camera.theta0) == ([7.0, 7.0], 0.2, 0.01, 0.0)
    rod = load_scenario(scenario_path("rod_3d.yaml"))
    assert rod.task.p0 == [0.05, 0.10, -0.06, 0.3, -0.2] and rod.controller.lam == 0.3
    assert rod.policy.switch_period == 10 and rod.camera.r == 0.35
    cell = load_scenario(scenario_path("rod_insertion.yaml"))
    assert cell.camera.f == 500.0 and cell.task.plant.time_step == 0.02 and cell.camera.period == 0.4


# The contract paths each kind of task refuses (it does not use them); every other one applies.
REFUSED = {
    StereoRods: {"camera.theta0", "camera.step", "camera.step_error", "policy.name", "policy.first_direction"},
    InsertionCell: {"camera.measurement", "camera.pixel_noise", "camera.step_error", "stop.eps"},
    IbvsPoints: {
        "camera.theta0",
        "camera.step",
        "camera.step_error",
        "camera.outlier_probability",
        "camera.dropout_probability",
        "robot.move_error",
        "robot.move_noise",
        "camera.measurement",
        "camera.pixel_noise",
        "camera.seed",
        "calibration.r_error",
        "calibration.f_error",
        "policy.name",
        "policy.first_direction",
    },
}


@pytest.mark.parametrize("path", FILES, ids=os.path.basename)
@pytest.mark.parametrize("key", sorted(CONTRACT))
def test_the_set_contract_works_on_every_file_where_it_applies(path, key):
    base = load_scenario(path)
    value = CONTRACT[key]
    if key == "task.p0":
        value = [0.9 * v for v in base.task.p0]
    if key == "camera.measurement" and base.camera.measurement == value:
        value = "weak"
    text = repr(value) if not isinstance(value, str) else value
    if key in REFUSED.get(type(base.task), ()):
        with pytest.raises(ScenarioError, match=f"{key.split('.')[0]}.* does not apply to"):
            load_scenario(path, [f"{key}={text}"])
        return
    scenario = load_scenario(path, [f"{key}={text}"])
    assert _get(scenario, key) == value != _get(base, key)
    # Everything else is the file's.
    assert scenario.task.__class__ is base.task.__class__
    if key != "task.p0":  # (Drake's config structs have no ==: compare the resolved data)
        assert scenario_as_dict(scenario)["task"] == scenario_as_dict(base)["task"]


def test_a_task_override_keeps_the_files_other_task_fields():
    # yaml_load_typed picks a union's first alternative for an untagged override; the loader
    # writes the loaded task's tag, so the rest of the task survives.
    cell = load_scenario(scenario_path("rod_insertion.yaml"), ["task.p0=[0.02, 0.08, -0.03, 0.3, -0.25]"])
    assert isinstance(cell.task, InsertionCell)
    assert cell.task.bore_radius == 0.007 and cell.task.alignment.px == 1.5 and cell.task.pipe_length == 0.12
    stereo = load_scenario(scenario_path("stereo_occluded.yaml"), ["task.occlusion.pattern=[[1, 0], [0, 1]]"])
    assert stereo.task.camera_angles == [0.0, 1.2] and stereo.task.occlusion.probability == 0.5
    plant = load_scenario(scenario_path("rod_insertion.yaml"), ["task.plant.time_step=0.001"])
    assert plant.task.plant.time_step == 0.001 and plant.task.insertion_depth == 0.02


def test_nested_overrides_keep_siblings():
    scenario = load_scenario(scenario_path("rod_3d.yaml"), ["calibration.r_error=0.3"])
    assert scenario.calibration.r_error == 0.3 and scenario.calibration.f_error == 0.0


def test_variants_are_validated_and_leave_the_original_alone():
    rod = load_scenario(scenario_path("rod_3d.yaml"))
    other = variant(rod, {"controller.lam": 0.5, "camera.theta0": 0.3})
    assert (other.controller.lam, other.camera.theta0) == (0.5, 0.3) and rod.controller.lam == 0.3
    with pytest.raises(ScenarioError, match="controller.lam must lie in"):
        variant(rod, {"controller.lam": 2.5})
    assert variant(rod, {"controller.lam": 2.5}, check_gain=False).controller.lam == 2.5
    with pytest.raises(ScenarioError, match="camera.r"):
        variant(rod, {"camera.r": -1.0})
    with pytest.raises(ScenarioError, match="unknown key 'camera.radius'"):
        variant(rod, {"camera.radius": 1.0})
    # The same checks as an override: the keys that apply, the types.
    stereo = load_scenario(scenario_path("stereo_occluded.yaml"))
    with pytest.raises(ScenarioError, match="camera.step does not apply"):
        variant(stereo, {"camera.step": 0.1})
    with pytest.raises(ScenarioError, match="key 'stop.max_steps'"):
        variant(rod, {"stop.max_steps": 2.5})
    with pytest.raises(ScenarioError, match="key 'controller.lam'"):
        variant(rod, {"controller.lam": "abc"})


def test_the_resolved_scenario_is_plain_json_and_names_its_task():
    data = scenario_as_dict(load_scenario(scenario_path("rod_insertion.yaml")))
    assert data["task"]["kind"] == "InsertionCell" and data["task"]["alignment"]["steps"] == 6
    assert data["controller"]["lam"] == 0.3 and data["task"]["plant"]["time_step"] == 0.02


BAD_OVERRIDES = [
    (["controller.lam=2.0"], "controller.lam must lie in \\(0, 2\\)"),
    (["controller.lam=0"], "controller.lam must lie in \\(0, 2\\)"),
    (["controller.lam=abc"], "key 'controller.lam'"),
    (["camera.r=0"], r"camera.r must lie in \(0, 1000\]; got 0"),
    (["camera.f=-5"], r"camera.f must lie in \(0, 1e6\]; got -5"),
    (["policy.name=spiral"], "policy.name must be one of"),
    (["camera.measurement=orthographic"], "camera.measurement must be one of"),
    (["unknown_key=1"], "unknown key 'unknown_key'"),
    (["calibration.typo=1"], "unknown key 'calibration.typo'"),
    (["controller.lamm=1"], "did you mean 'controller.lam'"),
    (["lam=0.5"], "it is now 'controller.lam'"),
    (["camera_step=0.1"], "it is now 'camera.step'"),
    (["p0=[1, 2]"], "it is now 'task.p0'"),
    (["task.p0=[1, 2]"], r"task.p0 must have 5 entries \(X, Y, Z, dalpha, dbeta\); got 2"),
    (["lambda=0.3"], "unknown key 'lambda'; did you mean 'controller.lam'"),
    (["camera.axis_offset=[1]"], r"camera.axis_offset must have 2 entries \(x, z\)"),
    (["calibration.r_error=-1"], r"calibration.r_error must lie in \(-1, 10\]"),
    (["policy.first_direction=0.5"], "policy.first_direction must be"),
    (["policy.switch_period=0"], "policy.switch_period"),
    (["policy.first_subtask=wrist"], "policy.first_subtask"),
    (["camera.step=0"], "camera.step must be positive"),
    (["controller.lam=.nan"], "finite"),
    (["camera.seed=-1"], "camera.seed must lie in"),
    (["camera.measurement=perspective", "task.p0=[0, 0, -0.5, 0, 0]"], "not measurable"),
    (["calibration.base_to_table_error=0.01"], "applies only to the robot cell"),
    (["controller=3"], "'controller' must be a mapping"),
    (["controller.lam"], "not KEY=VALUE"),
    (["task.plant.time_step=0.001"], "unknown key 'task.plant'"),
    (["simulator.integration_scheme=foo"], "simulator.integration_scheme must be one of"),
    (["simulator.target_realtime_rate=-1"], r"simulator.target_realtime_rate must lie in \[0, 1e6\]"),
    (["controller.name=magic"], "controller.name must be one of"),
    (["estimator.pixel_noise=0"], r"estimator.pixel_noise must lie in \(0, 1000\]"),
]


# A key of Drake's SimulatorConfig that newer Drakes dropped: refused by value where the
# installed Drake has it, and as an unknown key where it does not.
if hasattr(SimulatorConfig(), "publish_every_time_step"):
    BAD_OVERRIDES.append((["simulator.publish_every_time_step=true"], "publish_every_time_step must be false"))
else:
    BAD_OVERRIDES.append((["simulator.publish_every_time_step=true"], "publish_every_time_step"))


@pytest.mark.parametrize("overrides, message", BAD_OVERRIDES)
def test_bad_values_are_rejected_with_a_clear_message(overrides, message):
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(scenario_path("rod_3d.yaml"), overrides)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "name, override, message",
    [
        ("stereo_occluded.yaml", "policy.name=paper", "policy does not apply to a StereoRods scenario"),
        ("stereo_occluded.yaml", "camera.step=0.1", "camera.step does not apply"),
        ("rod_insertion.yaml", "camera.measurement=weak", "camera.measurement does not apply to an InsertionCell"),
        ("rod_insertion.yaml", "policy.name=active", "only with controller.name: estimating"),
        ("stereo_occluded.yaml", "controller.name=estimating", "need a turntable camera task"),
        ("rod_insertion.yaml", "stop.eps=0.01", "stop.eps does not apply"),
        ("point_2d.yaml", "stop.angle_tolerance_deg=2", "stop.angle_tolerance_deg does not apply"),
    ],
)
def test_keys_a_task_does_not_use_are_refused(name, override, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(scenario_path(name), [override])


@pytest.mark.parametrize(
    "override, message",
    [
        ("task.plant.contact_model=foo", "task.plant.contact_model must be one of"),
        ("task.plant.discrete_contact_approximation=foo", "discrete_contact_approximation must be one of"),
        ("task.plant.penetration_allowance=-1", "task.plant.penetration_allowance must lie in (0, 1]"),
        ("task.plant.stiction_tolerance=.nan", "finite"),
        ("task.plant.sap_near_rigid_threshold=-1", "task.plant.sap_near_rigid_threshold must lie in [0, 100]"),
        ("task.visualization.publish_period=0", "task.visualization.publish_period must lie in (0, 3600]"),
        ("task.visualization.lcm_bus=foo", "lcm_bus must stay 'default'"),
    ],
)
def test_the_cells_drake_configs_are_checked_before_drake_sees_them(override, message):
    with pytest.raises(ScenarioError, match=re.escape(message)):
        load_scenario(scenario_path("rod_insertion.yaml"), [override])


def test_bad_files(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(tmp_path / "missing.yaml")
    cases = {
        "a.yaml": ("task: !RodTask {}\ncontroller: {lam: [1\n", "not valid YAML"),
        "b.yaml": ("task: !Helicopter {}\n", "'task' must be a tagged mapping"),
        "c.yaml": ("- 1\n- 2\n", "mapping"),
        "d.yaml": ("task: !PointTask {}\ncontroller: {lam: fast}\n", "key 'controller.lam'"),
        "e.yaml": ("task: {p0: [1, 2]}\n", "'task' must be a tagged mapping"),
        "f.yaml": ("task: !PointTask {}\nlam: 0.3\n", "it is now 'controller.lam'"),
    }
    for name, (text, message) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(ScenarioError, match=message):
            load_scenario(tmp_path / name)


def test_a_static_camera_is_allowed_but_warned_about(caplog):
    with caplog.at_level(logging.WARNING):
        scenario = load_scenario(scenario_path("point_2d.yaml"), ["policy.name=static"])
    assert scenario.policy.name == "static"
    assert "cannot converge" in caplog.text


def test_a_list_given_as_comma_text_is_named_as_a_list():
    with pytest.raises(ScenarioError, match=r"task.p0 is a list: write it in brackets, task.p0=\[0.1,0.2,0.1,0,0\]"):
        load_scenario(scenario_path("rod_3d.yaml"), ["task.p0=0.1,0.2,0.1,0,0"])


def test_a_single_number_given_to_a_list_is_named_as_a_list():
    with pytest.raises(ScenarioError, match=r"task.p0 is a list: write it in brackets, task.p0=\[...\] \(got the"):
        load_scenario(scenario_path("rod_3d.yaml"), ["task.p0=1.0"])


def test_a_misspelt_task_tag_is_named_with_the_closest_tag(tmp_path):
    path = tmp_path / "misspelt.yaml"
    path.write_text("task: !Rodtask {}\n")
    with pytest.raises(ScenarioError, match=r"'!Rodtask' is not one \(did you mean '!RodTask'\?\)"):
        load_scenario(str(path))


def test_the_tag_of_another_kind_names_the_kind_the_keys_belong_to(tmp_path):
    path = tmp_path / "rod_as_point.yaml"
    path.write_text(open(scenario_path("rod_3d.yaml")).read().replace("!RodTask", "!PointTask"))
    with pytest.raises(ScenarioError) as raised:
        load_scenario(str(path))
    message = str(raised.value)
    assert "the task's keys 'alpha_d', 'beta_d', 'rod_length', 'pipe_length' belong to task kind RodTask" in message
    assert "(tag !RodTask;" in message and "not to PointTask" in message and "did you mean" not in message
    # A misspelt key of the right kind is still an unknown key with the closest one.
    path.write_text(open(scenario_path("rod_3d.yaml")).read().replace("alpha_d:", "alpha_x:"))
    with pytest.raises(ScenarioError, match=r"unknown key 'task.alpha_x'; did you mean 'task.alpha_d'\?"):
        load_scenario(str(path))


def test_a_campaign_file_given_as_a_scenario_says_to_run_campaign():
    path = os.path.join(DIAGRAMS, "campaigns", "rod_3d_policies.yaml")
    with pytest.raises(ScenarioError, match="this is a campaign file .* run it with 'partial-servo campaign"):
        load_scenario(path)


@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(DIAGRAMS, "*.yaml"))), ids=os.path.basename)
def test_a_scenario_loads_the_same_from_its_text(path):
    # A campaign's workers load the base scenario from its text (no file written).
    from partial_servo.scenario.loading import load_scenario_text

    with open(path, encoding="utf-8") as stream:
        text = stream.read()
    assert scenario_as_dict(load_scenario_text(text, "the base")) == scenario_as_dict(load_scenario(path))
    assert load_scenario_text(text, "the base", ["stop.max_steps=7"]).stop.max_steps == 7


def test_a_bad_scenario_text_is_refused_naming_where_it_came_from():
    from partial_servo.scenario.loading import load_scenario_text

    with pytest.raises(ScenarioError, match="^the base: the file is empty"):
        load_scenario_text("  \n", "the base")
    with pytest.raises(ScenarioError, match="^the base: not valid YAML"):
        load_scenario_text("task: [", "the base")
    with pytest.raises(ScenarioError, match="^the base: expected a mapping"):
        load_scenario_text("- 1\n", "the base")


def test_every_registered_task_block_is_a_task_block():
    """The task block's interface is a typing.Protocol (registry.TaskBlock), not prose."""
    from partial_servo.scenario.registry import TaskBlock, task_kinds

    for name, kind in task_kinds().items():
        block = kind.block()
        assert isinstance(block, TaskBlock), name
        assert len(block.goal_pose()) == block.maths.pose_size == len(block.initial_pose())

    class NotATask:
        def validate(self):
            pass

    assert not isinstance(NotATask(), TaskBlock)
