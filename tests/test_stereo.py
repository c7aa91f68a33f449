"""The second instance of seed sec. 3: a stereo pair whose cameras are occluded in turn."""

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.jacobians import controller_step, weak_jacobian_3d
from partial_servo.outputs import summarise
from partial_servo.scenario import ScenarioError, load_scenario
from partial_servo.simulation import run_scenario
from partial_servo.systems import JacobianController, OcclusionSchedule
from partial_servo.systems.jacobian_controller import ControllerParameters
from partial_servo.systems.occlusion import OcclusionParameters

K = 600.0 / 0.35


@pytest.mark.parametrize("valid, views", [([1, 1], [0, 1]), ([0, 1], [1]), ([1, 0], [0]), ([0, 0], [])])
def test_controller_uses_the_rows_of_the_available_views(valid, views):
    system = JacobianController(ControllerParameters(task="rod_3d", lam=0.5, r=0.35, f=600.0, camera_count=2))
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
    E_views = np.concatenate([E[3 * i:3 * i + 3] for i in views])
    np.testing.assert_allclose(move, controller_step(J, E_views, 0.5), atol=1e-15)


def test_occlusion_schedule_pattern_and_seeded_draws():
    params = OcclusionParameters(camera_count=2, pattern=((1, 0), (0, 1), (1, 1)))
    assert [params.available(j).tolist() for j in range(4)] == [[True, False], [False, True], [True, True], [True, False]]
    random = OcclusionParameters(camera_count=2, probability=0.3, seed=4)
    draws = np.array([random.available(j) for j in range(2000)])
    assert abs(draws.mean() - 0.7) < 0.03
    np.testing.assert_array_equal(draws[:50], [random.available(j) for j in range(50)])
    system = OcclusionSchedule(params)
    context = system.CreateDefaultContext()
    system.GetInputPort("measured_valid").FixValue(context, [1.0, 0.0])
    context.SetDiscreteState([2.0])
    np.testing.assert_array_equal(system.GetOutputPort("valid").Eval(context), [1.0, 0.0])


@pytest.mark.parametrize("overrides", [[], ["occlusion.pattern=[[1, 0], [0, 1]]"], ["occlusion.probability=0.8"],
                                       ["measurement=perspective"]])
def test_converges_where_theorem1_holds(overrides):
    record = run_scenario(load_scenario(scenario_path("stereo_occluded.yaml"), overrides))
    summary = summarise(record)
    assert summary["theorem1"]["holds"] and record.converged
    assert summary["final_position_error_m"] < 1e-3 and summary["final_angle_error_deg"] < 1.0


@pytest.mark.parametrize("pattern", ["[[1, 0]]", "[[0, 1], [0, 0]]"])
def test_a_pattern_that_never_shows_one_camera_does_not_converge(pattern):
    record = run_scenario(load_scenario(scenario_path("stereo_occluded.yaml"),
                                        [f"occlusion.pattern={pattern}", "max_steps=300"]))
    summary = summarise(record)
    assert not record.converged and not summary["theorem1"]["holds"]
    # One fixed view leaves its 2-D null space: the error stalls well above the tolerance.
    assert summary["final_position_error_m"] > 0.01


@pytest.mark.parametrize("overrides, message", [
    (["occlusion.probability=1.0"], "occlusion.probability"),
    (["occlusion.pattern=[[1, 0, 1]]"], "one 0 or 1 per camera"),
    (["occlusion.pattern=[[2, 0]]"], "one 0 or 1 per camera"),
    (["camera_angles=[0.0, 3.2]", "p0=[0, 0, -0.4, 0, 0]", "measurement=perspective"], "not measurable"),
])
def test_bad_stereo_scenarios(overrides, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(scenario_path("stereo_occluded.yaml"), overrides)
