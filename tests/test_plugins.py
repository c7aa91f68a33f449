"""The registry is open to the user's code: a controller and a camera policy defined outside the
package (tests/plugins/servo_plugin.py) run through the pipeline, the numpy twin, the command
line and a campaign; a plugin found by its entry point; the package without one task's module.
The guide's example (notebooks/my_servo.py, docs/YOUR_OWN_CONTROLLER.md) converges, runs in the
twin and from the command line, and is linearised by Drake."""

import json
import os
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from partial_servo.maths import camera_policies
from partial_servo.scenario import ScenarioError, load_scenario, registry

ROOT = pathlib.Path(__file__).resolve().parents[1]
PLUGINS = ROOT / "tests" / "plugins"
NOTEBOOKS = ROOT / "notebooks"  # my_servo.py, the guide's example
ROD = str(ROOT / "diagrams" / "rod_3d.yaml")
USER_LOOP = ["controller.name=half_gain", "policy.name=alternating"]


def _registered(monkeypatch, folder, module):
    """``module`` (in ``folder``) imported and registered for one test; the registry restored afterwards."""
    saved = (dict(registry._TASKS), dict(registry._CONTROLLERS), list(registry._PLUGINS))
    rules = dict(camera_policies._USER_RULES)
    monkeypatch.syspath_prepend(str(folder))
    sys.modules.pop(module, None)
    registry.load_plugins([module])
    yield sys.modules[module]
    sys.modules.pop(module, None)
    registry._TASKS.clear(), registry._TASKS.update(saved[0])
    registry._CONTROLLERS.clear(), registry._CONTROLLERS.update(saved[1])
    registry._PLUGINS[:] = saved[2]
    camera_policies._USER_RULES.clear(), camera_policies._USER_RULES.update(rules)


@pytest.fixture
def plugin(monkeypatch):
    """servo_plugin (half_gain, alternating) registered for one test."""
    yield from _registered(monkeypatch, PLUGINS, "servo_plugin")


@pytest.fixture
def own(monkeypatch):
    """my_servo (adaptive_gain, largest_hidden), the guide's example, registered for one test."""
    yield from _registered(monkeypatch, NOTEBOOKS, "my_servo")


def _environment():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PLUGINS), env.get("PYTHONPATH", "")]).strip(os.pathsep)
    return env


def test_a_users_controller_and_policy_run_through_the_pipeline_and_the_twin(plugin):
    from partial_servo.analysis.numpy_loop import run_batch
    from partial_servo.pipeline import run

    scenario = load_scenario(ROD, USER_LOOP)
    record = run(scenario)
    assert record.converged
    assert type(record.built.systems["controller"]).__name__ == "HalfGainController"
    # The policy: five looks one way, five the other.
    step = scenario.camera.step
    np.testing.assert_allclose(record.camera_step[:10], step * np.array([1.0] * 5 + [-1.0] * 5))
    # The controller: the paper's first move at half the gain.
    paper = run(load_scenario(ROD, ["policy.name=alternating"]), stop_at_convergence=False)
    np.testing.assert_allclose(record.move[0], 0.5 * paper.move[0], rtol=1e-12, atol=1e-15)
    # The numpy twin runs the user's policy too (its general path), step for step as the diagram.
    twin = run_batch(load_scenario(ROD, ["policy.name=alternating"]), steps=40, record=True)
    np.testing.assert_allclose(twin.trajectory["pose"][:40, 0], paper.pose[:40], atol=1e-12)


def test_unknown_names_list_the_registered_ones(plugin):
    with pytest.raises(ScenarioError, match="jacobian, estimating, half_gain"):
        load_scenario(ROD, ["controller.name=quarter_gain"])
    with pytest.raises(ScenarioError, match="alternating, active"):
        load_scenario(ROD, ["policy.name=wander"])


def test_a_users_controller_is_refused_where_it_cannot_run(plugin):
    from partial_servo.analysis import study
    from partial_servo.analysis.numpy_loop import run_batch

    scenario = load_scenario(ROD, ["controller.name=half_gain"])
    with pytest.raises(ValueError, match="not in the numpy twin"):
        run_batch(scenario, steps=3)
    with pytest.raises(ScenarioError, match="analyse linearises the built-in controllers"):
        study.analyse(scenario, quick=True, progress=False)
    stereo = str(ROOT / "diagrams" / "stereo_occluded.yaml")
    with pytest.raises(ScenarioError, match="one-camera controller"):
        load_scenario(stereo, ["controller.name=half_gain"])


def test_a_users_policy_reads_numpy_arrays_on_the_float_path(plugin):
    """The float path hands a user's rule arrays, as the twin does (E_now[..., 0] works)."""
    from partial_servo.pipeline import run

    def first_error_sign(params, task, step_index, has_previous, direction, E_prev, E_now, theta_prev, theta, move):
        sign = np.where(E_now[..., 0] >= 0.0, 1.0, -1.0)
        return params.camera_step * sign, sign

    camera_policies.register_policy("first_error_sign", first_error_sign)
    record = run(load_scenario(ROD, ["policy.name=first_error_sign", "stop.max_steps=5"]))
    assert np.all(np.abs(record.camera_step[:5]) > 0.0)


def test_a_registration_made_in_a_script_is_refused_for_campaigns(plugin):
    def system(scenario, period, offset):
        raise AssertionError("not built")

    system.__module__ = "__main__"
    registry.register_controller("scripted", system)
    with pytest.raises(ScenarioError, match="importable module"):
        registry.loaded_plugins()


def test_the_command_line_and_a_campaign_load_the_plugin(tmp_path):
    env = _environment()
    command = [sys.executable, "-m", "partial_servo.cli", "-q", "--plugin", "servo_plugin"]
    out = tmp_path / "run"
    done = subprocess.run(  # --plugin after the subcommand too
        [
            *command[:4],
            "simulate",
            "--plugin",
            "servo_plugin",
            ROD,
            *sum((["--set", item] for item in USER_LOOP), []),
            "--out",
            str(out),
            "--no-figures",
        ],
        env=env,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["scenario"]["controller"]["name"] == "half_gain"
    # A campaign whose variants name them: its local workers import the plugin too.
    campaign = tmp_path / "users.yaml"
    campaign.write_text(
        textwrap.dedent(
            f"""\
            scenario: {ROD}
            trials: 2
            seed: 7
            distributions:
              camera.theta0: !Uniform {{low: -0.5, high: 0.5}}
            variants:
              users: {{controller.name: half_gain, policy.name: alternating}}
              paper: {{controller.name: jacobian, policy.name: paper}}
            """
        )
    )
    done = subprocess.run(
        [*command, "campaign", str(campaign), "--workers", "1", "--out", str(tmp_path / "campaign")],
        env=env,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    rows = (tmp_path / "campaign" / "results.csv").read_text().splitlines()
    header = rows[0].split(",")
    statuses = [dict(zip(header, row.split(",")))["status"] for row in rows[1:]]
    assert len(statuses) == 4 and set(statuses) == {"ok"}

    # Without the plugin the names are unknown: one line, exit 2.
    def cli(*args):
        return subprocess.run(
            [sys.executable, "-m", "partial_servo.cli", *args], env=env, capture_output=True, text=True
        )

    done = cli("simulate", ROD, "--set", "controller.name=half_gain")
    assert done.returncode == 2 and "controller.name must be one of jacobian, estimating;" in done.stderr
    # A plugin that cannot be imported: one line, exit 2.
    done = cli("--plugin", "no_such_plugin", "simulate", ROD)
    assert done.returncode == 2
    assert done.stderr.strip().startswith(
        "partial-servo: error: plugin 'no_such_plugin' could not be imported: "
        "ModuleNotFoundError: No module named 'no_such_plugin' (the module is looked for on sys.path"
    )
    assert "PYTHONPATH=FOLDER partial-servo --plugin no_such_plugin" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    # A path where a module name belongs (issue 35): the hint names the module and its folder.
    done = cli("--plugin", "plugins/mine.py", "simulate", ROD)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "partial-servo: error: plugin 'plugins/mine.py': give a module name, not a file: put its folder "
        "on PYTHONPATH and name the module (PYTHONPATH=plugins partial-servo --plugin mine ...)"
    )


def test_a_plugin_named_by_an_entry_point_is_loaded(tmp_path):
    info = tmp_path / "servo_plugin_dist-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: servo-plugin-dist\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[partial_servo.plugins]\nservo = servo_plugin\n")
    env = _environment()
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env["PYTHONPATH"]])
    code = (
        "from partial_servo.scenario import registry; print(sorted(registry.controllers()), registry.loaded_plugins())"
    )
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "half_gain" in done.stdout and "servo_plugin" in done.stdout


def test_the_package_runs_every_other_task_with_one_tasks_module_left_out():
    code = textwrap.dedent(
        f"""
        import sys
        sys.modules["partial_servo.scenario.tasks.stereo"] = None  # the module is left out
        from partial_servo.pipeline import run
        from partial_servo.scenario import ScenarioError, load_scenario, task_kinds
        assert "StereoRods" not in task_kinds(), task_kinds()
        for name in ("point_2d", "rod_3d", "ibvs_4points"):
            assert run(load_scenario(f"{ROOT}/diagrams/{{name}}.yaml")).converged, name
        try:
            load_scenario("{ROOT}/diagrams/stereo_occluded.yaml")
        except ScenarioError as error:
            print(error)
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "'task' must be a tagged mapping, one of !PointTask, !RodTask, !InsertionCell, !IbvsPoints" in done.stdout


def test_the_guides_controller_and_policy_converge_on_the_default_scenarios(own, monkeypatch):
    from partial_servo.analysis.numpy_loop import run_batch
    from partial_servo.pipeline import run

    for name in ("rod_3d", "point_2d"):
        path = str(ROOT / "diagrams" / f"{name}.yaml")
        record = run(load_scenario(path, ["controller.name=adaptive_gain", "policy.name=largest_hidden"]))
        assert record.converged, name
        assert type(record.built.systems["controller"]).__name__.startswith("AdaptiveGainController")
        # The controller: the paper's first move scaled by lam(|E_0|_inf) / lam.
        paper = run(load_scenario(path, ["stop.max_steps=1"]), stop_at_convergence=False)
        lam = paper.scenario.controller.lam
        gain = own.adaptive_gain(np.max(np.abs(paper.image_error[0])), lam)
        np.testing.assert_allclose(record.move[0], gain / lam * paper.move[0], rtol=1e-12, atol=1e-15)
        assert lam < gain < own.GAIN_AT_GOAL
    # The policy on the point task (one subtask) is the paper's rule, look for look.
    point = str(ROOT / "diagrams" / "point_2d.yaml")
    mine, paper = (run(load_scenario(point, [f"policy.name={p}"])) for p in ("largest_hidden", "paper"))
    np.testing.assert_array_equal(mine.camera_step, paper.camera_step)
    # On the rod with the slope weighed 0 it aims at the endpoint always: the rod's "paper" rule.
    with monkeypatch.context() as patch:
        patch.setitem(own.HIDDEN_WEIGHT, "slope", 0.0)
        mine, paper = (run(load_scenario(ROD, [f"policy.name={p}"])) for p in ("largest_hidden", "paper"))
    np.testing.assert_array_equal(mine.camera_step, paper.camera_step)
    # Vectorised: the numpy twin runs the rule on (N,) batches, step for step as the diagram.
    scenario = load_scenario(ROD, ["policy.name=largest_hidden"])
    diagram = run(scenario, stop_at_convergence=False)
    twin = run_batch(scenario, steps=40, record=True)
    np.testing.assert_allclose(twin.trajectory["pose"][:40, 0], diagram.pose[:40], atol=1e-12)


def test_drake_linearises_a_users_controller_that_converts_to_autodiff(own, plugin):
    from pydrake.systems.framework import LeafSystem

    from partial_servo.analysis.cycle import CycleAnalyser
    from partial_servo.analysis.linearization import FixedCameraLinearizer, LinearizationError, one_period_map
    from partial_servo.maths.jacobians import pinv

    scenario = load_scenario(ROD, ["controller.name=adaptive_gain"])
    linearizer = FixedCameraLinearizer(scenario)
    theta = 0.4
    J = scenario.controller_parameters().jacobian(theta)
    # At the goal: I - lam_goal pinv(J) J (the gain's slope meets E = 0).
    np.testing.assert_allclose(linearizer.A(theta), np.eye(5) - own.GAIN_AT_GOAL * pinv(J) @ J, atol=1e-14)
    np.testing.assert_allclose(linearizer.A_autodiff(theta), linearizer.A(theta), atol=1e-14)
    # Away from it the slope of lam enters; central differences of the one-step map agree.
    error = 0.2 * np.asarray(scenario.task.p0)
    A = linearizer.A(theta, error)
    q, step = scenario.task.goal_pose() + error, 1e-6
    columns = [
        (
            one_period_map(linearizer.diagram, linearizer.context, q + step * e)
            - one_period_map(linearizer.diagram, linearizer.context, q - step * e)
        )
        / (2 * step)
        for e in np.eye(5)
    ]
    np.testing.assert_allclose(A, np.array(columns).T, atol=1e-7)
    assert np.max(np.abs(A - FixedCameraLinearizer(load_scenario(ROD)).A(theta, error))) > 1e-3
    # What Drake's Linearize cannot take is refused with the reason.
    with pytest.raises(LinearizationError, match="'half_gain' .* does not convert to AutoDiffXd"):
        FixedCameraLinearizer(load_scenario(ROD, ["controller.name=half_gain"]))
    with pytest.raises(LinearizationError, match="camera cycle scales the paper's law by lam"):
        CycleAnalyser(scenario)

    class Remembering(LeafSystem):  # a controller with a state of its own
        def __init__(self, params):
            super().__init__()
            for name, size in (("image_error", 3), ("valid", 1), ("theta", 1)):
                self.DeclareVectorInputPort(name, size)
            self.DeclareDiscreteState(1)
            self.DeclareVectorOutputPort("move", 5, lambda context, output: output.SetZero())

    registry.register_controller("remembering", lambda scenario, period, offset: Remembering(None))
    with pytest.raises(LinearizationError, match="'remembering' .* has 1 discrete state groups"):
        FixedCameraLinearizer(load_scenario(ROD, ["controller.name=remembering"]))


def test_the_command_line_runs_the_guides_example(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(NOTEBOOKS), env.get("PYTHONPATH", "")]).strip(os.pathsep)
    out = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-m", "partial_servo.cli", "-q", "--plugin", "my_servo", "simulate", ROD]
        + ["--set", "controller.name=adaptive_gain", "--set", "policy.name=largest_hidden"]
        + ["--out", str(out), "--no-figures"],
        env=env,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["scenario"]["policy"]["name"] == "largest_hidden"
