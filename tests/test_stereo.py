"""The second instance of paper sec. 3: a stereo pair whose cameras are occluded in turn."""

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.maths.jacobians import ControllerParameters, controller_step, weak_jacobian_3d
from partial_servo.maths.tasks import ROD_3D
from partial_servo.pipeline import run
from partial_servo.report.outputs import summarise, trajectory_columns
from partial_servo.scenario import Occlusion, ScenarioError, load_scenario
from partial_servo.systems import JacobianController, OcclusionSchedule

K = 600.0 / 0.35
STEREO = scenario_path("stereo_occluded.yaml")


@pytest.mark.parametrize("valid, views", [([1, 1], [0, 1]), ([0, 1], [1]), ([1, 0], [0]), ([0, 0], [])])
def test_controller_uses_the_rows_of_the_available_views(valid, views):
    system = JacobianController(ControllerParameters(task=ROD_3D, lam=0.5, k=K, camera_count=2))
    context = system.CreateDefaultContext()
    E = np.array([30.0, -20.0, 0.05, -12.0, -20.0, 0.02])
    thetas = np.array([0.0, 1.2])
    system.GetInputPort("image_error").FixValue(context, E)
    system.GetInputPort("theta").FixValue(context, thetas)
    system.GetInputPort("valid").FixValue(context, np.array(valid, dtype=float))
    move = system.GetOutputPort("move").Eval(context)
    if not views:
        np.testing.assert_array_equal(move, np.zeros(5))
        return
    J = np.concatenate([weak_jacobian_3d(thetas[i], K) for i in views])
    E_views = np.concatenate([E[3 * i : 3 * i + 3] for i in views])
    np.testing.assert_allclose(move, controller_step(J, E_views, 0.5), atol=1e-15)


def test_occlusion_schedule_pattern_and_seeded_draws():
    pattern = Occlusion(pattern=[[1, 0], [0, 1], [1, 1]])
    assert [pattern.available(j, 2).tolist() for j in range(4)] == [
        [True, False],
        [False, True],
        [True, True],
        [True, False],
    ]
    random = Occlusion(probability=0.3, seed=4)
    draws = np.array([random.available(j, 2) for j in range(2000)])
    assert abs(draws.mean() - 0.7) < 0.03
    np.testing.assert_array_equal(draws[:50], [random.available(j, 2) for j in range(50)])
    system = OcclusionSchedule(pattern, 2, 1.0)
    context = system.CreateDefaultContext()
    system.GetInputPort("measured_valid").FixValue(context, [1.0, 0.0])
    context.SetDiscreteState([2.0])
    np.testing.assert_array_equal(system.GetOutputPort("valid").Eval(context), [1.0, 0.0])


def test_the_default_run_and_its_summary():
    record = run(load_scenario(STEREO))
    assert record.converged and record.steps == 16
    assert record.theta.shape == (17, 2) and record.valid.shape == (17, 2)
    np.testing.assert_array_equal(record.theta, np.tile([0.0, 1.2], (17, 1)))
    assert np.all(record.camera_step == 0.0)
    summary = summarise(record)
    fraction = summary["camera_available_fraction"]
    assert len(fraction) == 2 and all(0.0 < f < 1.0 for f in fraction)
    assert fraction == pytest.approx(record.valid.mean(axis=0).tolist())
    columns = trajectory_columns(record.scenario)
    for name in ("theta_1", "theta_2", "E_ix_1", "E_i_alpha_2", "valid_1", "valid_2"):
        assert name in columns


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["task.occlusion.pattern=[[1, 0], [0, 1]]"],
        ["task.occlusion.probability=0.8"],
        ["camera.measurement=perspective"],
    ],
)
def test_converges_where_theorem1_holds(overrides):
    record = run(load_scenario(STEREO, overrides))
    summary = summarise(record)
    assert summary["theorem1"]["holds"] and record.converged
    assert summary["final_position_error_m"] < 1e-3 and summary["final_angle_error_deg"] < 1.0


@pytest.mark.parametrize("pattern", ["[[1, 0]]", "[[0, 1], [0, 0]]"])
def test_a_pattern_that_never_shows_one_camera_does_not_converge(pattern):
    record = run(load_scenario(STEREO, [f"task.occlusion.pattern={pattern}", "stop.max_steps=300"]))
    summary = summarise(record)
    assert not record.converged and not summary["theorem1"]["holds"]
    # One fixed view leaves its 2-D null space: the error stalls well above the tolerance.
    assert summary["final_position_error_m"] > 0.01


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["task.occlusion.probability=1.0"], "task.occlusion.probability"),
        (["task.occlusion.pattern=[[1, 0, 1]]"], "one 0 or 1 per camera"),
        (["task.occlusion.pattern=[[2, 0]]"], "one 0 or 1 per camera"),
        (
            ["task.camera_angles=[0.0, 3.2]", "task.p0=[0, 0, -0.4, 0, 0]", "camera.measurement=perspective"],
            "not measurable",
        ),
    ],
)
def test_bad_stereo_scenarios(overrides, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(STEREO, overrides)
