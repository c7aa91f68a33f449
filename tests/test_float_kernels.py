"""The float kernels (the systems' float path) against the general, vectorised functions."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractValue
from pydrake.systems.analysis import Simulator_

from partial_servo.diagrams.kinematic import build_kinematic_diagram
from partial_servo.maths import float_kernels
from partial_servo.maths.camera_policies import POLICIES, PolicyParameters, camera_step
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.maths.ibvs import point_feature_task
from partial_servo.maths.jacobians import controller_step
from partial_servo.maths.projection import point_image_error, rod_image_error
from partial_servo.maths.tasks import POINT_2D, ROD_3D
from partial_servo.maths.unobserved import estimate_unobserved
from partial_servo.scenario import load_scenario

RNG_SEED = 20261215


def close(a, b):
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=1e-12, atol=1e-12)


def test_cross():
    for a, b in np.random.default_rng(RNG_SEED).normal(size=(50, 2, 3)):
        close(float_kernels.cross(a, b), np.cross(a, b))
    close(float_kernels.cross([1, 0, 0], (0.0, 1.0, 0.0)), [0.0, 0.0, 1.0])


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.03, -0.02)])
def test_camera_pose_vector(offset):
    p_WT = (0.1, -0.2, 0.3)
    for theta in np.random.default_rng(RNG_SEED).uniform(-7.0, 7.0, 50):
        close(
            float_kernels.camera_pose_vector(theta, 0.8, offset, p_WT), camera_pose_in_world(theta, 0.8, offset, p_WT)
        )


@pytest.mark.parametrize("model", ["weak", "perspective"])
def test_point_image_error(model):
    rng = np.random.default_rng(RNG_SEED)
    invalid = 0
    for _ in range(300):
        # A radius of 0.5 m and points up to 1 m away: some are behind the camera.
        theta, q, noise = rng.uniform(-4.0, 4.0), rng.uniform(-1.0, 1.0, 2), rng.normal(0.0, 2.0, 1)
        X_WC = camera_pose_in_world(theta, 0.5)
        E, valid = float_kernels.point_image_error(q, X_WC, 800.0, model, noise=noise)
        E_general, valid_general = point_image_error(q, X_WC, 800.0, model, noise=noise)
        assert valid == bool(valid_general)
        close(E, E_general)
        invalid += not valid
    assert 10 < invalid < 290  # both branches exercised


@pytest.mark.parametrize("model", ["weak", "perspective"])
def test_rod_image_error(model):
    rng = np.random.default_rng(RNG_SEED)
    invalid = 0
    for index in range(400):
        theta = rng.uniform(-4.0, 4.0)
        q = np.concatenate([rng.uniform(-0.8, 0.8, 3), rng.uniform(-3.0, 3.0, 2)])
        if index % 7 == 0:  # a rod horizontal in the image: an undefined slope
            q[3:] = [1e12, 0.0]
        X_WC = camera_pose_in_world(theta, 0.9, (0.02, -0.01))
        noise = rng.normal(0.0, 1.0, 4) if index % 2 else None
        args = (X_WC, 700.0, model, 0.2, -0.1, 0.3, 0.25, (0.0, 0.0, 0.0), noise, 40.0 * (index % 3))
        E, valid = float_kernels.rod_image_error(q, *args)
        E_general, valid_general = rod_image_error(q, *args)
        assert valid == bool(valid_general), (index, q, theta)
        close(E, E_general)
        invalid += not valid
    assert 5 < invalid < 380  # both branches exercised


@pytest.mark.parametrize("task", [POINT_2D, ROD_3D], ids=lambda t: t.name)
@pytest.mark.parametrize("k", [900.0, -35.0, 1e-12, 0.0])
def test_weak_move_is_the_svd_pseudo_inverse(task, k):
    """The closed form of J's orthogonal rows, with the rank tolerance of the SVD path: at
    k = 1e-12 the SVD drops the position rows of the rod (sigma = k below 1e-9 * 1)."""
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(50):
        theta, E = rng.uniform(-7.0, 7.0), rng.normal(0.0, 50.0, task.error_size)
        expected = controller_step(task.weak_jacobian(theta, k), E, 0.4, 1e-9)
        close(float_kernels.weak_move(task, E, theta, k, 0.4, 1e-9), expected)


def test_weak_move_refuses_an_unknown_task():
    with pytest.raises(ValueError, match="no closed-form controller"):
        float_kernels.weak_move(point_feature_task(4), [0.0], 0.0, 1.0, 0.5, 1e-9)


def test_estimate_unobserved():
    rng = np.random.default_rng(RNG_SEED)
    for index in range(200):
        theta_prev = rng.uniform(-3.0, 3.0)
        theta_now = theta_prev + (0.0 if index % 5 == 0 else rng.uniform(-0.5, 0.5))
        observed, move = rng.normal(0.0, 0.1, 2), rng.normal(0.0, 0.01, 2)
        cz, valid = float_kernels.estimate_unobserved(*observed, theta_prev, theta_now, *move)
        cz_general, valid_general = estimate_unobserved(*observed, theta_prev, theta_now, move)
        assert valid == bool(valid_general)
        close(cz, cz_general)


@pytest.mark.parametrize("name", POLICIES)
@pytest.mark.parametrize("task", [POINT_2D, ROD_3D], ids=lambda t: t.name)
def test_camera_step(name, task):
    rng = np.random.default_rng(RNG_SEED)
    params = PolicyParameters(name, 0.1, first_direction=-1.0, switch_period=3, first_subtask=1, k=500.0)
    for j in range(120):
        args = (
            j,
            bool(j % 4),
            float(rng.choice([-1.0, 1.0])),
            rng.normal(0.0, 20.0, task.error_size),
            rng.normal(0.0, 20.0, task.error_size),
            rng.uniform(-3.0, 3.0),
            rng.uniform(-3.0, 3.0),
            rng.normal(0.0, 0.01, task.pose_size),
        )
        if j % 9 == 0:  # the camera did not turn: no estimate
            args = args[:6] + (args[5],) + args[7:]
        step, direction = float_kernels.camera_step(params, task, *args)
        step_general, direction_general = camera_step(params, task, *args)
        close(step, step_general)
        close(direction, direction_general)


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["policy.name=paper", "camera.measurement=perspective"],
        ["policy.name=fixed_rotation", "calibration.f_error=0.3", "calibration.r_error=-0.2"],
        ["camera.pixel_noise=2", "camera.seed=3"],
    ],
    ids=["default", "paper-perspective", "fixed-belief", "noisy"],
)
def test_float_diagram_equals_its_autodiff_conversion(overrides):
    """The float diagram (the kernels) and its AutoDiffXd conversion (the general functions)
    simulate the same trajectory: the two paths of every system agree in the loop, the pixel
    noise's draws included."""
    scenario = load_scenario("diagrams/rod_3d.yaml", overrides + ["stop.max_steps=60"])
    built = build_kinematic_diagram(scenario, log=False)
    results = []
    for diagram in (built.diagram, built.diagram.ToAutoDiffXd()):
        simulator = Simulator_[AutoDiffXd if "AutoDiff" in type(diagram).__name__ else float](diagram)
        simulator.Initialize()
        simulator.AdvanceTo(60 * scenario.camera.period)
        robot = diagram.GetSubsystemByName("robot")
        state = robot.GetMyContextFromRoot(simulator.get_context()).get_discrete_state_vector().CopyToVector()
        if state.dtype == object:
            state = ExtractValue(state).reshape(-1)
        results.append(state)
    close(results[0], results[1])
