"""Each LeafSystem in isolation: FixValue the inputs, evaluate outputs and one discrete update."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff

from partial_servo.camera_policies import PolicyParameters, camera_step
from partial_servo.frames import camera_pose_in_world
from partial_servo.jacobians import controller_step, weak_jacobian_3d
from partial_servo.projection import rod_image_error
from partial_servo.systems import (CameraPolicy, JacobianController, LookAndMoveRobot,
                                   TurntableCamera, WeakPerspectiveMeasurement)
from partial_servo.systems.jacobian_controller import ControllerParameters
from partial_servo.systems.measurement import MeasurementParameters
from partial_servo.systems.turntable_camera import TurntableCameraParameters
from partial_servo.tasks import ROD_3D

MEASUREMENT = MeasurementParameters(task="rod_3d", model="weak", f=600.0, alpha_d=0.2, beta_d=-0.1)
CONTROLLER = ControllerParameters(task="rod_3d", lam=0.3, r=0.35, f=600.0)


def one_update(system, context):
    return np.array(system.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value())


def test_turntable_camera_outputs_and_update():
    params = TurntableCameraParameters(r=0.35, theta0=0.4, period=1.0, axis_offset=(0.01, 0.0))
    system = TurntableCamera(params)
    context = system.CreateDefaultContext()
    system.GetInputPort("camera_step").FixValue(context, [0.2])
    assert system.GetOutputPort("theta").Eval(context)[0] == pytest.approx(0.4)
    np.testing.assert_allclose(system.GetOutputPort("X_WC").Eval(context),
                               camera_pose_in_world(0.4, 0.35, (0.01, 0.0)))
    assert one_update(system, context)[0] == pytest.approx(0.6)


def test_look_and_move_robot_adds_the_move_exactly():
    system = LookAndMoveRobot([1.0, 2.0, 3.0, 0.1, 0.2], 1.0)
    context = system.CreateDefaultContext()
    system.GetInputPort("move").FixValue(context, [0.1, -0.2, 0.3, 0.0, 0.05])
    np.testing.assert_allclose(system.GetOutputPort("pose").Eval(context), [1.0, 2.0, 3.0, 0.1, 0.2])
    np.testing.assert_allclose(one_update(system, context), [1.1, 1.8, 3.3, 0.1, 0.25])


def test_measurement_equals_the_projection():
    system = WeakPerspectiveMeasurement(MEASUREMENT)
    context = system.CreateDefaultContext()
    q = np.array([0.02, 0.05, -0.01, 0.4, 0.0])
    X_WC = camera_pose_in_world(0.3, 0.35)
    system.GetInputPort("object_pose").FixValue(context, q)
    system.GetInputPort("X_WC").FixValue(context, X_WC)
    system.GetInputPort("pixel_noise").FixValue(context, np.zeros(4))
    expected, _ = rod_image_error(q, X_WC, 600.0, "weak", 0.2, -0.1, 0.1, 0.1)
    np.testing.assert_allclose(system.GetOutputPort("image_error").Eval(context), expected)
    assert system.GetOutputPort("valid").Eval(context)[0] == 1.0


def test_measurement_reports_an_unmeasurable_pose():
    params = MeasurementParameters(task="rod_3d", model="perspective", f=600.0)
    system = WeakPerspectiveMeasurement(params)
    context = system.CreateDefaultContext()
    system.GetInputPort("object_pose").FixValue(context, [0.0, 0.0, -1.0, 0.0, 0.0])  # behind
    system.GetInputPort("X_WC").FixValue(context, camera_pose_in_world(0.0, 0.35))
    system.GetInputPort("pixel_noise").FixValue(context, np.zeros(4))
    assert system.GetOutputPort("valid").Eval(context)[0] == 0.0
    np.testing.assert_array_equal(system.GetOutputPort("image_error").Eval(context), np.zeros(3))


def test_measurement_rejects_an_unknown_model():
    with pytest.raises(ValueError, match="unknown measurement model"):
        WeakPerspectiveMeasurement(MeasurementParameters(task="rod_3d", model="fisheye", f=600.0))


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
    system = CameraPolicy(params, "rod_3d", 1.0)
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
    system = CameraPolicy(PolicyParameters("paper", 0.2, first_direction=-1.0), "point_2d", 1.0)
    context = system.CreateDefaultContext()
    system.GetInputPort("image_error").FixValue(context, [0.0])
    system.GetInputPort("theta").FixValue(context, [0.5])
    system.GetInputPort("move").FixValue(context, [0.0, 0.0])
    system.GetInputPort("valid").FixValue(context, [0.0])
    assert system.GetOutputPort("camera_step").Eval(context)[0] == pytest.approx(-0.2)
    x = one_update(system, context)
    assert x[-1] == 0.0 and x[-2] == -1.0 and x[-3] == 1.0  # no memory, direction kept, step 1


@pytest.mark.parametrize("make", [
    lambda: TurntableCamera(TurntableCameraParameters(r=0.35, theta0=0.1, period=1.0)),
    lambda: LookAndMoveRobot(np.zeros(5), 1.0),
    lambda: WeakPerspectiveMeasurement(MEASUREMENT),
    lambda: JacobianController(CONTROLLER),
    lambda: CameraPolicy(PolicyParameters("time_sharing", 0.2), "rod_3d", 1.0),
])
def test_every_system_converts_to_autodiff(make):
    system = make().ToAutoDiffXd()
    assert system.CreateDefaultContext() is not None


def test_autodiff_controller_gradient_is_minus_lam_pinv():
    system = JacobianController(CONTROLLER).ToAutoDiffXd()
    context = system.CreateDefaultContext()
    E = InitializeAutoDiff(np.array([30.0, -20.0, 0.05]))[:, 0]
    system.GetInputPort("image_error").FixValue(context, E)
    system.GetInputPort("theta").FixValue(context, np.array([AutoDiffXd(0.7)]))
    system.GetInputPort("valid").FixValue(context, np.array([AutoDiffXd(1.0)]))
    move = system.GetOutputPort("move").Eval(context)
    np.testing.assert_allclose(ExtractGradient(move), -0.3 * np.linalg.pinv(weak_jacobian_3d(0.7, 600 / 0.35)),
                               atol=1e-15)
