"""Each LeafSystem in isolation: FixValue the inputs, evaluate outputs and one discrete update;
each scalar-converted (AutoDiffXd) system evaluated against its float original."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.systems.framework import PortDataType

from partial_servo.maths.camera_policies import PolicyParameters, camera_step
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.maths.jacobians import ControllerParameters, controller_step, weak_jacobian_3d
from partial_servo.maths.projection import point_image_error, rod_image_error
from partial_servo.maths.tasks import POINT_2D, ROD_3D
from partial_servo.scenario import Camera, Occlusion, PointTask, RodTask, ScenarioError
from partial_servo.systems import (
    CameraPolicy,
    ImageMeasurement,
    JacobianController,
    LookAndMoveRobot,
    OcclusionSchedule,
    TurntableCamera,
)

ROD = RodTask(alpha_d=0.2, beta_d=-0.1)
CAMERA = Camera(r=0.35, f=600.0, measurement="weak")
PERSPECTIVE = Camera(r=0.35, f=600.0, measurement="perspective")
CONTROLLER = ControllerParameters(task=ROD_3D, lam=0.3, k=600.0 / 0.35)


def one_update(system, context):
    return np.array(system.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value())


def test_turntable_camera_outputs_and_update():
    system = TurntableCamera(Camera(r=0.35, theta0=0.4, period=1.0, axis_offset=[0.01, 0.0]))
    context = system.CreateDefaultContext()
    system.GetInputPort("camera_step").FixValue(context, [0.2])
    assert system.GetOutputPort("theta").Eval(context)[0] == pytest.approx(0.4)
    np.testing.assert_allclose(system.GetOutputPort("X_WC").Eval(context), camera_pose_in_world(0.4, 0.35, (0.01, 0.0)))
    assert one_update(system, context)[0] == pytest.approx(0.6)


def test_look_and_move_robot_adds_the_move_exactly():
    system = LookAndMoveRobot([1.0, 2.0, 3.0, 0.1, 0.2], 1.0)
    context = system.CreateDefaultContext()
    system.GetInputPort("move").FixValue(context, [0.1, -0.2, 0.3, 0.0, 0.05])
    np.testing.assert_allclose(system.GetOutputPort("pose").Eval(context), [1.0, 2.0, 3.0, 0.1, 0.2])
    np.testing.assert_allclose(one_update(system, context), [1.1, 1.8, 3.3, 0.1, 0.25])


def measurement_context(system, q, X_WC, noise_size):
    context = system.CreateDefaultContext()
    system.GetInputPort("object_pose").FixValue(context, q)
    system.GetInputPort("X_WC").FixValue(context, X_WC)
    system.GetInputPort("pixel_noise").FixValue(context, np.zeros(noise_size))
    return context


@pytest.mark.parametrize("camera", [CAMERA, PERSPECTIVE], ids=lambda c: c.measurement)
def test_measurement_equals_the_projection(camera):
    system = ImageMeasurement(ROD, camera)
    q = np.array([0.02, 0.05, -0.01, 0.4, 0.0])
    X_WC = camera_pose_in_world(0.3, 0.35)
    context = measurement_context(system, q, X_WC, 4)
    expected, _ = rod_image_error(q, X_WC, 600.0, camera.measurement, 0.2, -0.1, 0.1, 0.1)
    np.testing.assert_allclose(system.GetOutputPort("image_error").Eval(context), expected)
    assert system.GetOutputPort("valid").Eval(context)[0] == 1.0


def test_point_measurement_equals_the_projection():
    system = ImageMeasurement(PointTask(), Camera(r=20.0, f=800.0))
    X_WC = camera_pose_in_world(0.3, 20.0)
    context = measurement_context(system, [3.0, -2.0], X_WC, 1)
    expected, _ = point_image_error(np.array([3.0, -2.0]), X_WC, 800.0, "weak")
    np.testing.assert_allclose(system.GetOutputPort("image_error").Eval(context), expected)


def test_measurement_reports_an_unmeasurable_pose():
    system = ImageMeasurement(ROD, PERSPECTIVE)
    context = measurement_context(system, [0.0, 0.0, -1.0, 0.0, 0.0], camera_pose_in_world(0.0, 0.35), 4)  # behind
    assert system.GetOutputPort("valid").Eval(context)[0] == 0.0
    np.testing.assert_array_equal(system.GetOutputPort("image_error").Eval(context), np.zeros(3))


def test_an_unknown_measurement_model_is_rejected_by_the_camera_block():
    # The systems take validated blocks; the camera block names the models it accepts.
    with pytest.raises(ScenarioError, match="camera.measurement must be one of weak, perspective"):
        Camera(r=0.35, f=600.0, measurement="fisheye").validate()


@pytest.mark.parametrize("valid", [1.0, 0.0])
def test_controller_step_and_hold(valid):
    system = JacobianController(CONTROLLER)
    context = system.CreateDefaultContext()
    E = np.array([30.0, -20.0, 0.05])
    system.GetInputPort("image_error").FixValue(context, E)
    system.GetInputPort("theta").FixValue(context, [0.7])
    system.GetInputPort("valid").FixValue(context, [valid])
    expected = controller_step(weak_jacobian_3d(0.7, 600.0 / 0.35), E, 0.3) * valid
    np.testing.assert_allclose(system.GetOutputPort("move").Eval(context), expected)


def test_camera_policy_output_and_memory_update():
    params = PolicyParameters("time_sharing", 0.2, switch_period=10, k=600.0 / 0.35)
    system = CameraPolicy(params, ROD_3D, 1.0)
    context = system.CreateDefaultContext()
    E, move = np.array([30.0, -20.0, 0.05]), np.array([0.01, 0.0, 0.02, 0.1, -0.1])
    system.GetInputPort("image_error").FixValue(context, E)
    system.GetInputPort("theta").FixValue(context, [0.7])
    system.GetInputPort("move").FixValue(context, move)
    system.GetInputPort("valid").FixValue(context, [1.0])
    # First image: no memory, the first direction.
    assert system.GetOutputPort("camera_step").Eval(context)[0] == pytest.approx(0.2)
    x = one_update(system, context)
    np.testing.assert_allclose(x[:3], E)
    assert x[3] == pytest.approx(0.7)
    np.testing.assert_allclose(x[4:9], move)
    np.testing.assert_allclose(x[9:], [1.0, 1.0, 1.0])  # step index, direction, has_previous
    # Second image: the policy's decision equals the pure function.
    context.SetDiscreteState(x)
    E2 = np.array([20.0, -14.0, -0.03])
    system.GetInputPort("image_error").FixValue(context, E2)
    system.GetInputPort("theta").FixValue(context, [0.9])
    expected, _ = camera_step(params, ROD_3D, 1, True, 1.0, E, E2, 0.7, 0.9, move)
    assert system.GetOutputPort("camera_step").Eval(context)[0] == pytest.approx(float(expected))


def test_camera_policy_keeps_memory_on_an_unmeasurable_image():
    system = CameraPolicy(PolicyParameters("paper", 0.2, first_direction=-1.0), POINT_2D, 1.0)
    context = system.CreateDefaultContext()
    system.GetInputPort("image_error").FixValue(context, [0.0])
    system.GetInputPort("theta").FixValue(context, [0.5])
    system.GetInputPort("move").FixValue(context, [0.0, 0.0])
    system.GetInputPort("valid").FixValue(context, [0.0])
    assert system.GetOutputPort("camera_step").Eval(context)[0] == pytest.approx(-0.2)
    x = one_update(system, context)
    assert x[-1] == 0.0 and x[-2] == -1.0 and x[-3] == 1.0  # no memory, direction kept, step 1


# Each system with inputs (and a discrete state) at which every branch of interest is live: the
# policy with a stored previous image (its estimate of the unobserved component), the stereo
# controller with one view occluded, the occlusion schedule mid-pattern.
POLICY_STATE = np.concatenate([[30.0, -20.0, 0.05], [0.7], [0.01, 0.0, 0.02, 0.1, -0.1], [1.0, 1.0, 1.0]])
CASES = {
    "turntable_camera": (
        lambda: TurntableCamera(Camera(r=0.35, theta0=0.1, period=1.0, axis_offset=[0.02, -0.01])),
        {"camera_step": [0.2]},
        [0.3],
    ),
    "robot": (
        lambda: LookAndMoveRobot(np.zeros(5), 1.0),
        {"move": [0.1, -0.2, 0.3, 0.0, 0.05]},
        [0.01, 0.02, 0.03, 0.2, -0.1],
    ),
    "measurement_weak": (
        lambda: ImageMeasurement(ROD, CAMERA),
        {
            "object_pose": [0.02, 0.05, -0.01, 0.4, 0.0],
            "X_WC": camera_pose_in_world(0.3, 0.35),
            "pixel_noise": [0.1, -0.2, 0.3, 0.0],
        },
        None,
    ),
    "measurement_perspective": (
        lambda: ImageMeasurement(ROD, PERSPECTIVE),
        {
            "object_pose": [0.02, 0.05, -0.01, 0.4, 0.0],
            "X_WC": camera_pose_in_world(-0.8, 0.35),
            "pixel_noise": [0.0, 0.5, -0.5, 0.2],
        },
        None,
    ),
    "measurement_point": (
        lambda: ImageMeasurement(PointTask(), Camera(r=20.0, f=800.0, measurement="perspective")),
        {"object_pose": [3.0, -2.0], "X_WC": camera_pose_in_world(0.5, 20.0), "pixel_noise": [0.7]},
        None,
    ),
    "controller": (
        lambda: JacobianController(CONTROLLER),
        {"image_error": [30.0, -20.0, 0.05], "theta": [0.7], "valid": [1.0]},
        None,
    ),
    "controller_stereo": (
        lambda: JacobianController(ControllerParameters(task=ROD_3D, lam=0.5, k=600.0 / 0.35, camera_count=2)),
        {"image_error": [30.0, -20.0, 0.05, -12.0, -20.0, 0.02], "theta": [0.0, 1.2], "valid": [0.0, 1.0]},
        None,
    ),
    "policy_time_sharing": (
        lambda: CameraPolicy(PolicyParameters("time_sharing", 0.2, k=600.0 / 0.35), ROD_3D, 1.0),
        {"image_error": [20.0, -14.0, -0.03], "theta": [0.9], "move": [0.01, 0.0, -0.02, 0.05, 0.1], "valid": [1.0]},
        POLICY_STATE,
    ),
    "policy_paper": (
        lambda: CameraPolicy(PolicyParameters("paper", 0.2, first_direction=-1.0, k=40.0), POINT_2D, 1.0),
        {"image_error": [120.0], "theta": [0.5], "move": [-0.5, 0.2], "valid": [1.0]},
        [150.0, 0.3, -1.0, 0.5, 1.0, -1.0, 1.0],
    ),
    "occlusion": (
        lambda: OcclusionSchedule(Occlusion(pattern=[[1, 0], [0, 1], [1, 1]]), 2, 1.0),
        {"measured_valid": [1.0, 1.0]},
        [1.0],
    ),
    "occlusion_random": (
        lambda: OcclusionSchedule(Occlusion(probability=0.5, seed=3), 2, 1.0),
        {"measured_valid": [1.0, 1.0]},
        [7.0],
    ),
}


def _autodiff(values):
    return np.array([AutoDiffXd(float(v)) for v in np.ravel(values)])


def _values(vector):
    return np.array([v.value() if isinstance(v, AutoDiffXd) else float(v) for v in np.ravel(vector)])


@pytest.mark.parametrize("name", list(CASES))
def test_the_autodiff_system_computes_what_the_float_one_does(name):
    make, inputs, state = CASES[name]
    system = make()
    converted = system.ToAutoDiffXd()
    context, ad_context = system.CreateDefaultContext(), converted.CreateDefaultContext()
    for port, value in inputs.items():
        system.GetInputPort(port).FixValue(context, np.asarray(value, dtype=float))
        converted.GetInputPort(port).FixValue(ad_context, _autodiff(value))
    if state is not None:
        context.SetDiscreteState(np.asarray(state, dtype=float))
        ad_context.SetDiscreteState(_autodiff(state))
    assert system.num_output_ports() == converted.num_output_ports() > 0
    checked = 0
    for index in range(system.num_output_ports()):
        if system.get_output_port(index).get_data_type() != PortDataType.kVectorValued:
            continue  # ImageMeasurement's measurement: the (E, valid) its vector outputs read
        expected = np.asarray(system.get_output_port(index).Eval(context), dtype=float)
        actual = _values(converted.get_output_port(index).Eval(ad_context))
        np.testing.assert_allclose(
            actual, expected, rtol=1e-12, atol=1e-12, err_msg=f"output {system.get_output_port(index).get_name()}"
        )
        checked += expected.size
    assert checked > 0
    if system.num_discrete_state_groups():
        expected = one_update(system, context)
        actual = _values(converted.EvalUniquePeriodicDiscreteUpdate(ad_context).get_vector(0).CopyToVector())
        np.testing.assert_allclose(actual, expected, rtol=1e-12, atol=1e-12, err_msg="discrete update")
        if state is not None:
            assert not np.allclose(expected, state)  # the update did something


def test_autodiff_controller_gradient_is_minus_lam_pinv():
    system = JacobianController(CONTROLLER).ToAutoDiffXd()
    context = system.CreateDefaultContext()
    E = InitializeAutoDiff(np.array([30.0, -20.0, 0.05]))[:, 0]
    system.GetInputPort("image_error").FixValue(context, E)
    system.GetInputPort("theta").FixValue(context, np.array([AutoDiffXd(0.7)]))
    system.GetInputPort("valid").FixValue(context, np.array([AutoDiffXd(1.0)]))
    move = system.GetOutputPort("move").Eval(context)
    np.testing.assert_allclose(
        ExtractGradient(move), -0.3 * np.linalg.pinv(weak_jacobian_3d(0.7, 600 / 0.35)), atol=1e-15
    )
