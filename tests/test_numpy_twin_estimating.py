"""The numpy twin of the fewest-looks diagram (multi-view estimator, estimating controller, active
policy): against the Drake diagram step by step without noise, and as a batch simulator."""

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.pipeline import run
from partial_servo.scenario import load_scenario

STEPS = 12
FILES = ("rod_3d_fewest_looks.yaml", "point_2d_fewest_looks.yaml")
COMBINATIONS = (("estimating", "active"), ("estimating", "fixed_rotation"), ("jacobian", "active"))
# The paper's law differs between the diagram (one sample) and the twin (a batch of one) in the last
# bit; the estimator's automatic differentiation (step 1e-6) amplify that to about 1e-12 relative in the
# estimate and more in the covariance of its least-known directions: hence tolerances, not equality.
TOL = 1e-9


def scenario(name, controller, policy):
    return load_scenario(
        scenario_path(name), [f"controller.name={controller}", f"policy.name={policy}", f"stop.max_steps={STEPS}"]
    )


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize("controller, policy", COMBINATIONS)
def test_twin_reproduces_the_estimating_diagram_step_by_step(name, controller, policy):
    chosen = scenario(name, controller, policy)
    assert chosen.uses_estimator and chosen.camera.pixel_noise == 0.0
    record = run(chosen, stop_at_convergence=False)
    batch = run_batch(chosen, steps=STEPS, record=True)
    trajectory = batch.trajectory
    assert record.step.size == STEPS + 1
    for key in ("pose", "move", "image_error"):
        np.testing.assert_allclose(getattr(record, key)[:STEPS], trajectory[key][:, 0], rtol=TOL, atol=TOL, err_msg=key)
    np.testing.assert_allclose(record.theta[:STEPS, 0], trajectory["theta"][:, 0], rtol=TOL, atol=TOL)
    np.testing.assert_allclose(record.camera_step[:STEPS], trajectory["camera_step"][:, 0], rtol=TOL, atol=TOL)
    np.testing.assert_array_equal(record.valid[:STEPS, 0], trajectory["valid"][:, 0])
    np.testing.assert_allclose(record.pose[STEPS], batch.final_pose[0], rtol=TOL, atol=TOL)

    labels = chosen.task.maths.pose_labels
    estimate = np.stack([record.extra[f"Phat_{label}"] for label in labels], axis=1)
    np.testing.assert_allclose(estimate[:STEPS], trajectory["estimate"][:, 0], rtol=TOL, atol=TOL)
    for key in ("consistent", "confident"):
        np.testing.assert_array_equal(record.extra[key][:STEPS], trajectory[key][:, 0], err_msg=key)
    # The weighted covariance trace reaches 1e6 (prior 10 m over a 1 cm tolerance): relative.
    np.testing.assert_allclose(
        record.extra["covariance_trace"][:STEPS], trajectory["covariance_trace"][:, 0], rtol=1e-6
    )
    np.testing.assert_allclose(record.extra["innovation"][:STEPS], trajectory["innovation"][:, 0], rtol=1e-6, atol=1e-9)
    if controller == "estimating":
        np.testing.assert_array_equal(record.extra["law"][:STEPS], trajectory["law"][:, 0].astype(int))
        assert trajectory["law"][:, 0].any()  # the estimate did move the robot
    else:
        assert "law" not in record.extra
        assert not trajectory["law"].any()  # the paper's law throughout
    # The twin's convergence index is the diagram's.
    converged = np.flatnonzero(chosen.task.converged(record.pose, chosen.stop))
    assert batch.steps[0] == (converged[0] if converged.size else -1)


def test_twin_batch_converges_within_12_steps_from_random_rod_starts():
    chosen = scenario("rod_3d_fewest_looks.yaml", "estimating", "active")
    rng = np.random.default_rng(7)
    count = 20
    p0 = np.concatenate([rng.uniform(-0.1, 0.1, (count, 3)), rng.uniform(-0.3, 0.3, (count, 2))], axis=1)
    batch = run_batch(chosen, p0=p0, steps=STEPS, record=True)
    assert batch.trajectory["estimate"].shape == (STEPS, count, 5)
    assert np.all((batch.steps >= 0) & (batch.steps <= STEPS)), batch.steps
    assert np.all(chosen.task.converged(batch.final_pose, chosen.stop))
    assert np.all(batch.trajectory["law"].sum(axis=0) > 0)
    # One calibration for the whole batch: each sample runs as it would alone.
    for i in (0, count - 1):
        alone = run_batch(chosen, p0=p0[i : i + 1], steps=STEPS, record=True)
        for key in ("pose", "camera_step", "estimate"):
            np.testing.assert_allclose(
                alone.trajectory[key][:, 0], batch.trajectory[key][:, i], rtol=1e-12, atol=1e-12, err_msg=key
            )
