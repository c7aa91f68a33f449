"""The imperfect truth (robot.move_error, robot.move_noise, camera.step_error, camera outliers and
dropouts): off by default and then the ideal diagram; each knob does what its key says, drawn from
camera.seed; the numpy twin agrees with the diagram draw for draw; bad values are refused."""

import json
import textwrap

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.analysis.linearization import one_period_jacobian
from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.analysis.study import analyse
from partial_servo.campaign.spec import load_campaign
from partial_servo.cell.crossing_points import CrossingMeasurement
from partial_servo.cell.systems import LOST, corrupted
from partial_servo.cli import main
from partial_servo.maths import imperfect_truth
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.pipeline import build, run
from partial_servo.scenario import ScenarioError, load_scenario
from partial_servo.scenario.blocks import Camera
from partial_servo.scenario.tasks.rod import RodTask
from partial_servo.systems import ImageCorruption, LookAndMoveRobot

POINT, ROD = scenario_path("point_2d.yaml"), scenario_path("rod_3d.yaml")
EVERY_KNOB = [
    "robot.move_error=0.05",
    "robot.move_noise=0.001",
    "camera.step_error=0.1",
    "camera.outlier_probability=0.2",
    "camera.dropout_probability=0.2",
]


def load(path, overrides=(), steps=60):
    return load_scenario(path, list(overrides) + [f"stop.max_steps={steps}"])


def simulate(path, overrides=(), steps=60):
    return run(load(path, overrides, steps), stop_at_convergence=False)


def clean_image_error(scenario, record):
    """E of every row as the ideal camera measures the logged true pose at the logged true angle."""
    camera = scenario.camera
    X_WC = camera_pose_in_world(record.theta[:, 0], camera.r, camera.axis_offset)
    return scenario.task.image_error(record.pose, X_WC, camera)


def test_the_default_scenario_is_the_ideal_truth_and_builds_the_ideal_diagram():
    scenario = load(ROD)
    assert scenario.imperfect_truth == []
    built = build(scenario)
    context = built.diagram.CreateDefaultContext()
    assert "corruption" not in built.systems
    for name, size in (("robot", 5), ("camera", 1)):
        system = built.systems[name]
        assert system.GetMyContextFromRoot(context).get_discrete_state_vector().size() == size
    # An outlier distance without a probability, and another seed without noise, change nothing.
    base = simulate(ROD)
    inert = simulate(ROD, ["camera.outlier_px=77", "camera.seed=9"])
    for key in ("pose", "theta", "image_error", "valid", "move", "camera_step"):
        np.testing.assert_array_equal(getattr(base, key), getattr(inert, key), err_msg=key)
    # The ideal robot and turntable: q_{j+1} = q_j + dP_j and theta_{j+1} = theta_j + dtheta_j, to the bit.
    np.testing.assert_array_equal(base.pose[1:], base.pose[:-1] + base.move[:-1])
    np.testing.assert_array_equal(base.theta[1:, 0], base.theta[:-1, 0] + base.camera_step[:-1])


def test_move_error_is_one_gain_per_component_for_the_whole_run():
    record = simulate(ROD, ["robot.move_error=0.05", "camera.seed=4"])
    gains = record.built.systems["robot"].move_gains
    np.testing.assert_array_equal(gains, imperfect_truth.systematic_gains(0.05, 4, "robot.move_error", 5))
    assert np.all(np.abs(gains - 1.0) <= 0.05) and np.unique(gains).size == 5
    # Every step: the executed move is the commanded one times (1 + g), the same g.
    np.testing.assert_array_equal(record.pose[1:], record.pose[:-1] + record.move[:-1] * gains)
    executed = record.pose[1:] - record.pose[:-1]
    moved = np.abs(record.move[:-1]) > 1e-6
    ratios = executed[moved] / record.move[:-1][moved]
    np.testing.assert_allclose(ratios, np.broadcast_to(gains, executed.shape)[moved], rtol=1e-6)
    # The loop still converges: the gain error keeps each row's effective gain within (0, 2).
    assert record.converged


def test_move_noise_has_the_configured_spread_per_component_and_a_held_robot_stays():
    std, steps = 0.002, 600
    record = simulate(POINT, [f"robot.move_noise={std}", "camera.dropout_probability=0.2", "camera.seed=11"], steps)
    residual = record.pose[1:] - record.pose[:-1] - record.move[:-1]
    made = np.any(record.move[:-1] != 0.0, axis=1)
    assert 0.7 < made.mean() < 0.9  # the lost images' moves are zero
    np.testing.assert_array_equal(residual[~made], 0.0)  # a move not made: the robot holds
    np.testing.assert_allclose(residual[made].std(axis=0), std, rtol=0.1)
    assert np.all(np.abs(residual[made].mean(axis=0)) < 4 * std / np.sqrt(made.sum()))
    # Move j's noise is the pure draw of (seed, j).
    expected = np.array([imperfect_truth.move_noise(std, 11, j, 2) for j in range(steps)])
    np.testing.assert_allclose(residual[made], expected[made], atol=1e-12)


def test_step_error_turns_the_true_camera_and_the_controllers_get_the_commanded_angle():
    scenario = load(ROD, ["camera.step_error=0.1", "camera.seed=2"])
    record = run(scenario, stop_at_convergence=False)
    gain = record.built.systems["camera"].step_gain
    assert gain == imperfect_truth.systematic_gains(0.1, 2, "camera.step_error", 1)[0]
    assert 0.0 < abs(gain - 1.0) <= 0.1
    theta, step = record.theta[:, 0], record.camera_step
    np.testing.assert_array_equal(theta[1:], theta[:-1] + step[:-1] * gain)
    commanded = record.extra["theta_commanded"]
    np.testing.assert_allclose(commanded, scenario.camera.theta0 + np.concatenate([[0.0], np.cumsum(step[:-1])]))
    assert np.max(np.abs(commanded - theta)) > 0.01
    # The image is the true angle's; the controller's move is the commanded angle's.
    E, _ = clean_image_error(scenario, record)
    np.testing.assert_allclose(record.image_error, E, atol=1e-9)
    law = scenario.controller_parameters()
    valid = record.valid[:, 0]
    np.testing.assert_allclose(record.move[valid], law.move(record.image_error[valid], commanded[valid]), atol=1e-12)


def test_outliers_move_one_image_point_by_outlier_px_with_the_probability():
    probability, px, steps = 0.3, 40.0, 400
    scenario = load(POINT, [f"camera.outlier_probability={probability}", f"camera.outlier_px={px}"], steps)
    record = run(scenario, stop_at_convergence=False)
    E, _ = clean_image_error(scenario, record)
    offset = record.image_error[:, 0] - E[:, 0]
    outliers = np.abs(offset) > 1e-6
    np.testing.assert_allclose(np.abs(offset[outliers]), px, rtol=1e-9)
    assert abs(outliers.mean() - probability) < 0.07
    assert 0.3 < np.mean(offset[outliers] > 0) < 0.7  # left and right on the image line
    drawn = [imperfect_truth.image_outlier(probability, px, 0, j, 1, 1)[0] for j in range(steps + 1)]
    np.testing.assert_allclose(offset, drawn, atol=1e-9)


def test_a_rod_outlier_is_one_endpoint_off_by_outlier_px_in_a_uniform_direction():
    camera = Camera(outlier_probability=0.5, outlier_px=25.0, seed=3)
    system = ImageCorruption(RodTask(), camera)
    context = system.CreateDefaultContext()
    system.GetInputPort("pixel_noise").FixValue(context, np.zeros(4))
    system.GetInputPort("image_error").FixValue(context, np.ones(3))
    system.GetInputPort("valid").FixValue(context, [1.0])
    offsets = []
    for j in range(600):
        context.SetDiscreteState(np.array([float(j)]))
        offsets.append(system.GetOutputPort("pixel_noise").Eval(context))
    offsets = np.array(offsets).reshape(-1, 2, 2)
    norms = np.linalg.norm(offsets, axis=2)
    hit = norms.max(axis=1) > 0.0
    assert abs(hit.mean() - 0.5) < 0.07
    assert np.all(np.sum(norms[hit] > 0.0, axis=1) == 1)  # one endpoint per outlier
    np.testing.assert_allclose(norms[hit].max(axis=1), 25.0)
    lower = norms[hit, 0] > 0.0
    assert 0.35 < lower.mean() < 0.65  # lower and upper endpoints alike
    angles = np.arctan2(offsets[hit].sum(axis=1)[:, 1], offsets[hit].sum(axis=1)[:, 0])
    assert abs(np.mean(np.cos(angles))) < 0.15 and abs(np.mean(np.sin(angles))) < 0.15


def test_dropouts_lose_images_with_the_probability_and_hold_the_robot():
    probability, steps = 0.25, 300
    record = simulate(ROD, [f"camera.dropout_probability={probability}", "camera.seed=5"], steps)
    lost = ~record.valid[:, 0]
    assert abs(lost.mean() - probability) < 0.07
    np.testing.assert_array_equal(lost, [imperfect_truth.image_dropped(probability, 5, j) for j in range(steps + 1)])
    assert np.all(record.image_error[lost] == 0.0) and np.all(record.move[lost] == 0.0)
    assert record.converged  # the lost looks only slow it down


def test_the_same_seed_gives_the_same_run_and_another_seed_other_draws():
    a = simulate(ROD, EVERY_KNOB + ["camera.seed=3"], 40)
    b = simulate(ROD, EVERY_KNOB + ["camera.seed=3"], 40)
    c = simulate(ROD, EVERY_KNOB + ["camera.seed=4"], 40)
    for key in ("pose", "theta", "image_error", "valid", "move"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert not np.array_equal(a.valid, c.valid) and not np.allclose(a.pose, c.pose)
    assert not np.array_equal(a.built.systems["robot"].move_gains, c.built.systems["robot"].move_gains)


def test_one_knob_does_not_change_another_knobs_draws():
    with_noise = LookAndMoveRobot(np.zeros(5), 1.0, load(ROD, ["robot.move_error=0.1", "robot.move_noise=0.01"]).robot)
    without = LookAndMoveRobot(np.zeros(5), 1.0, load(ROD, ["robot.move_error=0.1"]).robot)
    np.testing.assert_array_equal(with_noise.move_gains, without.move_gains)
    outputs = []
    for dropout in (0.0, 0.5):
        camera = Camera(outlier_probability=0.4, dropout_probability=dropout, seed=8)
        system = ImageCorruption(RodTask(), camera)
        context = system.CreateDefaultContext()
        system.GetInputPort("pixel_noise").FixValue(context, np.zeros(4))
        system.GetInputPort("image_error").FixValue(context, np.ones(3))
        system.GetInputPort("valid").FixValue(context, [1.0])
        rows = []
        for j in range(50):
            context.SetDiscreteState(np.array([float(j)]))
            rows.append(system.GetOutputPort("pixel_noise").Eval(context))
        outputs.append(np.array(rows))
    np.testing.assert_array_equal(outputs[0], outputs[1])
    assert np.any(outputs[0] != 0.0)


@pytest.mark.parametrize("name", ["point_2d.yaml", "rod_3d.yaml", "rod_3d_fewest_looks.yaml"])
def test_the_twin_reproduces_the_diagram_with_every_knob(name):
    steps = 40
    scenario = load(scenario_path(name), EVERY_KNOB, steps)
    record = run(scenario, stop_at_convergence=False)
    batch = run_batch(scenario, steps=steps, record=True)
    trajectory = batch.trajectory
    # The estimator's automatic differentiation amplifies the last bit (test_numpy_twin_estimating).
    tolerance = 1e-5 if scenario.uses_estimator else 1e-9
    for key in ("pose", "move", "image_error"):
        np.testing.assert_allclose(
            getattr(record, key)[:steps], trajectory[key][:, 0], rtol=tolerance, atol=tolerance, err_msg=key
        )
    np.testing.assert_allclose(record.theta[:steps, 0], trajectory["theta"][:, 0], atol=1e-12)
    np.testing.assert_array_equal(record.valid[:steps, 0], trajectory["valid"][:, 0])
    assert not np.all(record.valid)


def test_the_fast_batch_path_and_the_stability_study_refuse_the_imperfect_truth():
    scenario = load(ROD, ["camera.outlier_probability=0.1"], 10)
    with pytest.raises(ValueError, match="camera.outlier_probability"):
        run_batch(scenario, kernel="fast")
    assert run_batch(scenario, steps=10).steps_simulated == 10  # auto: the general path
    with pytest.raises(ScenarioError, match="robot.move_error"):
        analyse(load(ROD, ["robot.move_error=0.1"]), quick=True, progress=False)


def test_the_diagram_with_every_knob_still_converts_to_autodiff():
    built = build(load(ROD, EVERY_KNOB))
    context = built.diagram.CreateDefaultContext()
    jacobian, _, blocks = one_period_jacobian(built.diagram, context)
    assert np.all(np.isfinite(jacobian))
    assert {name for name, _ in blocks} >= {"robot", "camera", "corruption"}


def test_the_stereo_pair_loses_each_cameras_images_by_its_own_draws():
    scenario = load(scenario_path("stereo_occluded.yaml"), ["camera.dropout_probability=0.3", "robot.move_error=0.05"])
    scenario.task.occlusion.probability = 0.0  # every camera available: only the dropouts remain
    record = run(scenario, stop_at_convergence=False)
    expected = np.array(
        [[not imperfect_truth.image_dropped(0.3, 0, j, camera) for camera in (0, 1)] for j in range(61)]
    )
    np.testing.assert_array_equal(record.valid, expected)
    gains = record.built.systems["robot"].move_gains
    np.testing.assert_allclose(record.pose[1:], record.pose[:-1] + record.move[:-1] * gains, atol=1e-15)


def test_the_cell_loses_images_and_corrupts_its_measured_rod_point():
    scenario = load_scenario(
        scenario_path("rod_insertion.yaml"), ["stop.max_steps=6", "camera.dropout_probability=0.4", "camera.seed=5"]
    )
    record = run(scenario)
    lost = [imperfect_truth.image_dropped(0.4, 5, j) for j in range(record.step.size)]
    assert any(lost)
    np.testing.assert_array_equal(~record.valid[:, 0], lost)
    assert np.all(record.image_error[np.array(lost)] == 0.0)
    # The pure rule: an outlier moves E's (ix, iy), the measured rod point, by outlier_px.
    measured = CrossingMeasurement(np.array([3.0, -2.0, 0.1]), True)
    camera = Camera(outlier_probability=1.0, outlier_px=30.0, seed=1)
    moved = corrupted(measured, camera, 7)
    assert moved.valid and moved.E[2] == 0.1
    assert np.linalg.norm(moved.E[:2] - measured.E[:2]) == pytest.approx(30.0)
    lost = corrupted(measured, Camera(dropout_probability=0.999, seed=1), 7)
    assert not lost.valid and lost.reason == LOST and not lost.E.any()
    assert corrupted(measured, None, 7) is measured


def test_the_cells_arm_executes_the_move_with_the_robot_errors():
    scenario = load_scenario(
        scenario_path("rod_insertion.yaml"), ["stop.max_steps=4", "robot.move_error=0.1", "camera.seed=2"]
    )
    record = run(scenario)
    arm = record.built.systems["arm_motion"]
    np.testing.assert_array_equal(arm.move_gains, imperfect_truth.systematic_gains(0.1, 2, "robot.move_error", 5))
    move = np.array([0.01, -0.02, 0.003, 0.1, -0.05])
    np.testing.assert_array_equal(arm.executed(move, 3), move * arm.move_gains)
    assert record.step.size == 5


@pytest.mark.parametrize(
    "override, message",
    [
        ("robot.move_error=1.0", "robot.move_error must lie in [0, 1)"),
        ("robot.move_error=-0.1", "robot.move_error must lie in [0, 1)"),
        ("robot.move_noise=-0.001", "robot.move_noise must lie in [0, 10]"),
        ("camera.step_error=1.5", "camera.step_error must lie in [0, 1)"),
        ("camera.outlier_probability=1.01", "camera.outlier_probability must lie in [0, 1]"),
        ("camera.outlier_px=-1", "camera.outlier_px must lie in [0, 1e5]"),
        ("camera.dropout_probability=1.0", "camera.dropout_probability must lie in [0, 1)"),
        ("robot.move_noise=.nan", "robot.move_noise must be a finite number"),
    ],
)
def test_out_of_range_knobs_are_refused_by_the_loader_and_the_cli(override, message, capsys):
    with pytest.raises(ScenarioError) as error:
        load_scenario(POINT, [override])
    assert message in str(error.value)
    assert main(["simulate", POINT, "--set", override]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("partial-servo: error:") and message in err[0]


@pytest.mark.parametrize(
    "path, override, named, task",
    [
        ("stereo_occluded.yaml", "camera.step_error=0.1", "camera.step_error", "StereoRods"),
        ("ibvs_4points.yaml", "robot.move_error=0.1", "robot", "IbvsPoints"),
        ("ibvs_4points.yaml", "camera.dropout_probability=0.1", "camera.dropout_probability", "IbvsPoints"),
        ("rod_insertion.yaml", "camera.step_error=0.1", "camera.step_error", "InsertionCell"),
    ],
)
def test_a_task_without_the_knob_names_it(path, override, named, task):
    with pytest.raises(ScenarioError, match=rf"override: {named} does not apply to an? {task} scenario: "):
        load_scenario(scenario_path(path), [override])


def test_set_robot_move_error_from_the_cli(tmp_path):
    out = tmp_path / "run"
    assert (
        main(["simulate", POINT, "--set", "robot.move_error=0.05", "--set", "stop.max_steps=30", "--out", str(out)])
        == 0
    )
    scenario = json.loads((out / "summary.json").read_text())["scenario"]
    assert scenario["robot"] == {"move_error": 0.05, "move_noise": 0.0}


def test_a_campaign_draws_the_knobs(tmp_path):
    path = tmp_path / "truth.yaml"
    path.write_text(
        textwrap.dedent(
            f"""\
            scenario: {ROD}
            trials: 4
            seed: 1
            distributions:
              robot.move_error: !Uniform {{low: 0.0, high: 0.1}}
              camera.dropout_probability: !Fixed {{value: 0.2}}
              camera.seed: !Seed {{}}
            variants:
              paper: {{policy.name: paper}}
            """
        ),
        encoding="utf-8",
    )
    campaign = load_campaign(str(path))
    draws = [campaign.overrides(trial, "paper") for trial in range(4)]
    assert all(0.0 <= d["robot.move_error"] <= 0.1 for d in draws)
    assert len({d["robot.move_error"] for d in draws}) == 4
    scenario = load_scenario(ROD, [f"{key}={value}" for key, value in draws[0].items()])
    assert scenario.imperfect_truth == ["robot.move_error", "camera.dropout_probability"]


@pytest.mark.parametrize("name", ["rod_3d.yaml", "rod_3d_fewest_looks.yaml", "stereo_occluded.yaml"])
def test_the_logged_look_is_the_one_the_move_was_made_from(name):
    """With pixel noise, the move the robot executed (q_{j+1} - q_j) is the logged move dP_j, and
    the pixel noise of look j is imperfect_truth.pixel_noise(seed, j): one draw per image, read
    alike by the pipeline's log and by every update at t_j. (A RandomSource redrew between the
    two, and the executed moves were up to 12 mm off the logged ones.)"""
    record = simulate(scenario_path(name), ["camera.pixel_noise=2", "camera.seed=5"], 25)
    count = record.pose.shape[0] - 1
    np.testing.assert_allclose(np.diff(record.pose, axis=0), record.move[:count], rtol=0, atol=1e-12)
    scenario = record.scenario
    system = record.built.diagram.GetSubsystemByName("noise" if "noise" in record.built.systems else "noise_0")
    for j in (0, 7):
        draw = imperfect_truth.pixel_noise(2.0, 5, j, scenario.task.maths.noise_size)
        np.testing.assert_array_equal(system.noise(j), draw)
    if not name.startswith("stereo"):
        # The logged image j is the true pose and angle of row j seen with draw j (not j +- 1).
        camera = scenario.camera
        X_WC = camera_pose_in_world(record.theta[:, 0], camera.r, camera.axis_offset)
        for j in (0, 5, 12):
            for k, close in ((j, True), (j + 1, False)):
                noise = imperfect_truth.pixel_noise(2.0, 5, k, scenario.task.maths.noise_size)
                E, _ = scenario.task.image_error(record.pose[j : j + 1], X_WC[j : j + 1], camera, noise[None])
                assert np.allclose(E[0], record.image_error[j], atol=1e-9) == close, (j, k)
    if name.startswith("stereo"):
        other = record.built.diagram.GetSubsystemByName("noise_1")
        assert not np.array_equal(other.noise(3), system.noise(3))  # the cameras draw apart


def test_the_estimating_run_keeps_the_commanded_angle_and_the_jacobians_read_it():
    """Issue 35's defect: with the estimator on, the estimator's columns replaced the extra
    columns and ``theta_commanded`` was lost, so ``controller_jacobians`` used the true angle."""
    from partial_servo.pipeline import controller_jacobians

    scenario = load(scenario_path("rod_3d_fewest_looks.yaml"), ["camera.step_error=0.05", "camera.seed=3"], steps=12)
    record = run(scenario, stop_at_convergence=False)
    assert "theta_commanded" in record.extra and "covariance_trace" in record.extra
    commanded = record.extra["theta_commanded"]
    assert np.max(np.abs(commanded - record.theta[:, 0])) > 1e-3
    law = scenario.controller_parameters()
    jacobians = controller_jacobians(record)
    valid = record.valid[:, 0]
    for j in np.flatnonzero(valid[: len(jacobians)])[:5]:
        np.testing.assert_array_equal(jacobians[j], law.task.weak_jacobian(commanded[j], law.k))
