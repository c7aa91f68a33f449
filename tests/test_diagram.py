"""The kinematic diagram: against the numpy loop step by step, and the seed's claims."""

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.numpy_loop import run_batch
from partial_servo.scenario import load_scenario
from partial_servo.simulation import run_scenario

CASES = [
    ("point_2d.yaml", []),
    ("point_2d.yaml", ["lam=0.9", "first_direction=-1", "measurement=perspective", "r=15"]),
    ("point_2d.yaml", ["policy=fixed_rotation", "calibration.r_error=0.2", "axis_offset=[0.5,-0.3]"]),
    ("rod_3d.yaml", []),
    ("rod_3d.yaml", ["measurement=perspective", "calibration.f_error=-0.1", "first_subtask=slope"]),
    ("rod_3d.yaml", ["policy=paper", "switch_period=3", "axis_offset=[0.01,0.02]", "lam=1.2"]),
]


@pytest.mark.parametrize("name, overrides", CASES)
def test_diagram_reproduces_the_numpy_loop_step_by_step(name, overrides):
    scenario = load_scenario(scenario_path(name), overrides + ["max_steps=80"])
    record = run_scenario(scenario, stop_at_convergence=False)
    batch = run_batch(scenario, steps=80, record=True)
    assert record.step.size == 81  # rows 0..80: the state after 80 moves is the last row
    for key in ("pose", "theta", "image_error", "move", "camera_step"):
        np.testing.assert_allclose(np.squeeze(getattr(record, key)[:80]),
                                   np.squeeze(batch.trajectory[key][:, 0]), rtol=1e-12, atol=1e-12,
                                   err_msg=key)
    np.testing.assert_allclose(record.pose[80], batch.final_pose[0], atol=1e-12)


def test_log_rows_hold_the_pose_before_the_move():
    scenario = load_scenario(scenario_path("point_2d.yaml"), ["max_steps=5"])
    record = run_scenario(scenario, stop_at_convergence=False)
    np.testing.assert_allclose(record.pose[0], scenario.p0)
    np.testing.assert_allclose(record.pose[1:], record.pose[:-1] + record.move[:-1], atol=1e-14)
    np.testing.assert_allclose(record.theta[1:], record.theta[:-1] + record.camera_step[:-1], atol=1e-14)


def lam_sweep(values):
    records = [run_scenario(load_scenario(scenario_path("point_2d.yaml"), [f"lam={v}"])) for v in values]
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


def test_static_camera_never_converges():
    scenario = load_scenario(scenario_path("point_2d.yaml"), ["policy=static", "max_steps=500"])
    record = run_scenario(scenario)
    assert not record.converged
    distance = record.errors()["distance"]
    # The null-space component (cZ at theta0) stays: the distance stalls at |cZ| = 7.
    assert distance[-1] == pytest.approx(7.0, rel=1e-6)
    assert np.all(record.theta == scenario.theta0)


@pytest.mark.parametrize("measurement", ["weak", "perspective"])
def test_rod_task_converges_to_1mm_and_1deg(measurement):
    scenario = load_scenario(scenario_path("rod_3d.yaml"), [f"measurement={measurement}"])
    record = run_scenario(scenario)
    assert record.converged
    errors = record.errors()
    assert errors["position"][-1] < 1e-3 and errors["angle_deg"][-1] < 1.0
    P = record.pose_error
    # Every subprocess (seed sec. 4.2.2) decays: (X, Z), Y and the angle pair.
    for columns in ([0, 2], [1], [3, 4]):
        assert np.linalg.norm(P[-1, columns]) < 0.05 * np.linalg.norm(P[0, columns])


def test_rod_static_camera_does_not_converge():
    scenario = load_scenario(scenario_path("rod_3d.yaml"), ["policy=static", "max_steps=300"])
    assert not run_scenario(scenario).converged


def test_pixel_noise_is_seeded():
    overrides = ["pixel_noise=0.5", "max_steps=60"]
    a = run_scenario(load_scenario(scenario_path("rod_3d.yaml"), overrides + ["seed=1"]), False)
    b = run_scenario(load_scenario(scenario_path("rod_3d.yaml"), overrides + ["seed=1"]), False)
    c = run_scenario(load_scenario(scenario_path("rod_3d.yaml"), overrides + ["seed=2"]), False)
    np.testing.assert_array_equal(a.pose, b.pose)
    assert not np.allclose(a.pose, c.pose)
    clean = run_scenario(load_scenario(scenario_path("rod_3d.yaml"), ["max_steps=60"]), False)
    assert not np.allclose(a.image_error, clean.image_error)
    # Half a pixel of noise still brings the endpoint within a few millimetres.
    assert a.errors()["position"][-1] < 5e-3


def test_batch_of_random_starts_converges():
    scenario = load_scenario(scenario_path("rod_3d.yaml"))
    p0 = np.asarray(scenario.p0) * np.random.default_rng(0).uniform(-1, 1, (200, 5))
    result = run_batch(scenario, p0=p0, steps=300)
    assert np.all(result.steps >= 0)
