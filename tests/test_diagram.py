"""The kinematic diagram: against the numpy loop step by step, and the paper's claims."""

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.campaign.sweep import run_fig5_rows, run_sweep
from partial_servo.pipeline import run
from partial_servo.scenario import ScenarioError, load_scenario

CASES = [
    ("point_2d.yaml", []),
    (
        "point_2d.yaml",
        ["controller.lam=0.9", "policy.first_direction=-1", "camera.measurement=perspective", "camera.r=15"],
    ),
    ("point_2d.yaml", ["policy.name=fixed_rotation", "calibration.r_error=0.2", "camera.axis_offset=[0.5,-0.3]"]),
    ("rod_3d.yaml", []),
    ("rod_3d.yaml", ["camera.measurement=perspective", "calibration.f_error=-0.1", "policy.first_subtask=slope"]),
    (
        "rod_3d.yaml",
        ["policy.name=paper", "policy.switch_period=3", "camera.axis_offset=[0.01,0.02]", "controller.lam=1.2"],
    ),
]


@pytest.mark.parametrize("name, overrides", CASES)
def test_diagram_reproduces_the_numpy_loop_step_by_step(name, overrides):
    scenario = load_scenario(scenario_path(name), overrides + ["stop.max_steps=80"])
    record = run(scenario, stop_at_convergence=False)
    batch = run_batch(scenario, steps=80, record=True)
    assert record.step.size == 81  # rows 0..80: the state after 80 moves is the last row
    assert record.theta.shape == record.valid.shape == (81, 1)  # one column per camera
    # The batch's sample axis 0 against the record's camera column 0 (theta, valid).
    for key in ("pose", "image_error", "move", "camera_step"):
        np.testing.assert_allclose(
            getattr(record, key)[:80], batch.trajectory[key][:, 0], rtol=1e-12, atol=1e-12, err_msg=key
        )
    np.testing.assert_allclose(record.theta[:80, 0], batch.trajectory["theta"][:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(record.valid[:80, 0], batch.trajectory["valid"][:, 0])
    np.testing.assert_allclose(record.pose[80], batch.final_pose[0], atol=1e-12)


def test_log_rows_hold_the_pose_before_the_move():
    scenario = load_scenario(scenario_path("point_2d.yaml"), ["stop.max_steps=5"])
    record = run(scenario, stop_at_convergence=False)
    np.testing.assert_allclose(record.pose[0], scenario.task.initial_pose())
    np.testing.assert_allclose(record.pose[1:], record.pose[:-1] + record.move[:-1], atol=1e-14)
    np.testing.assert_allclose(record.theta[1:, 0], record.theta[:-1, 0] + record.camera_step[:-1], atol=1e-14)


def lam_sweep(values):
    records = [run(load_scenario(scenario_path("point_2d.yaml"), [f"controller.lam={v}"])) for v in values]
    assert all(r.converged for r in records)
    return np.array([r.steps for r in records]), np.array([r.travel for r in records])


def test_seed_fig4_claims():
    """From (7, 7), dtheta 0.2, eps 0.01: fewest steps for lambda in [0.2, 0.4]; lambda 0.95
    needs several times more; travel grows with lambda."""
    values = np.round(np.arange(0.05, 0.951, 0.05), 2)
    steps, travel = lam_sweep(values)
    assert 0.2 <= values[np.argmin(steps)] <= 0.4
    assert steps[-1] > 5 * steps.min()
    assert np.all(np.diff(travel) > 0)


def test_seed_fig4_default_run():
    """The default 2-D run (lam 0.3): 26 steps, 13.6687 m of travel; the rod task: 26 steps."""
    record = run(load_scenario(scenario_path("point_2d.yaml")))
    assert record.converged and record.steps == 26
    assert record.travel == pytest.approx(13.6687, abs=5e-5)
    rod = run(load_scenario(scenario_path("rod_3d.yaml")))
    assert rod.converged and rod.steps == 26


def test_static_camera_never_converges():
    scenario = load_scenario(scenario_path("point_2d.yaml"), ["policy.name=static", "stop.max_steps=500"])
    record = run(scenario)
    assert not record.converged
    distance = record.errors()["distance"]
    # The null-space component (cZ at theta0) stays: the distance stalls at |cZ| = 7.
    assert distance[-1] == pytest.approx(7.0, rel=1e-6)
    assert np.all(record.theta == scenario.camera.theta0)


@pytest.mark.parametrize("measurement", ["weak", "perspective"])
def test_rod_task_converges_to_1mm_and_1deg(measurement):
    scenario = load_scenario(scenario_path("rod_3d.yaml"), [f"camera.measurement={measurement}"])
    record = run(scenario)
    assert record.converged
    errors = record.errors()
    assert errors["position"][-1] < 1e-3 and errors["angle_deg"][-1] < 1.0
    P = record.pose_error
    # Every subprocess (paper sec. 4.2.2) decays: (X, Z), Y and the angle pair.
    for columns in ([0, 2], [1], [3, 4]):
        assert np.linalg.norm(P[-1, columns]) < 0.05 * np.linalg.norm(P[0, columns])


def test_rod_static_camera_does_not_converge():
    scenario = load_scenario(scenario_path("rod_3d.yaml"), ["policy.name=static", "stop.max_steps=300"])
    assert not run(scenario).converged


def test_pixel_noise_is_seeded():
    overrides = ["camera.pixel_noise=0.5", "stop.max_steps=60"]
    a = run(load_scenario(scenario_path("rod_3d.yaml"), overrides + ["camera.seed=1"]), False)
    b = run(load_scenario(scenario_path("rod_3d.yaml"), overrides + ["camera.seed=1"]), False)
    c = run(load_scenario(scenario_path("rod_3d.yaml"), overrides + ["camera.seed=2"]), False)
    np.testing.assert_array_equal(a.pose, b.pose)
    assert not np.allclose(a.pose, c.pose)
    clean = run(load_scenario(scenario_path("rod_3d.yaml"), ["stop.max_steps=60"]), False)
    assert not np.allclose(a.image_error, clean.image_error)
    # Half a pixel of noise still brings the endpoint within a few millimetres.
    assert a.errors()["position"][-1] < 5e-3


def test_batch_of_random_starts_converges():
    scenario = load_scenario(scenario_path("rod_3d.yaml"))
    p0 = np.asarray(scenario.task.p0) * np.random.default_rng(0).uniform(-1, 1, (200, 5))
    result = run_batch(scenario, p0=p0, steps=300)
    assert np.all(result.steps >= 0)


@pytest.mark.parametrize("name", ["stereo_occluded.yaml", "rod_insertion.yaml"])
def test_numpy_loop_refuses_the_stereo_pair_and_the_cell(name):
    with pytest.raises(ValueError, match="numpy loop covers the one-camera kinematic tasks"):
        run_batch(load_scenario(scenario_path(name)), steps=1)


def test_sweep_of_a_dotted_key_and_the_fig5_rows():
    records = run_sweep(scenario_path("point_2d.yaml"), "controller.lam", [0.3, 0.5], progress=False)
    assert [r.scenario.controller.lam for r in records] == [0.3, 0.5]
    assert records[0].steps == 26
    rows = run_fig5_rows(scenario_path("point_2d.yaml"), lambdas=(0.2, 0.95))
    assert [r.scenario.controller.lam for r in rows] == [0.2, 0.95] and all(r.converged for r in rows)


def test_sweep_refuses_the_robot_cell():
    for sweep in (lambda path: run_sweep(path, "controller.lam", [0.3], progress=False), run_fig5_rows):
        with pytest.raises(ScenarioError, match="simulate the robot cell"):
            sweep(scenario_path("rod_insertion.yaml"))
