"""Factory of the kinematic look-and-move diagram (the 2-D point task and the 3-D rod task).

Wiring (all discrete, one period = one look-and-move step j, every update at offset 0)::

    LookAndMoveRobot.pose ----> ImageMeasurement.object_pose
    TurntableCamera.X_WC -----> ImageMeasurement.X_WC
    noise source -------------> ImageMeasurement.pixel_noise
    image_error, valid -------> JacobianController, CameraPolicy
    TurntableCamera.theta ----> JacobianController.theta, CameraPolicy.theta
    JacobianController.move --> LookAndMoveRobot.move, CameraPolicy.move
    CameraPolicy.camera_step -> TurntableCamera.camera_step

Where the delays sit: only the robot's pose q and the camera angle theta are sample-and-hold
states. At tick j the measurement, the controller and the policy are feedthrough functions of
(q_j, theta_j, policy memory), so the image of step j is taken of the pose of step j before the
j-th move, and both the move dP_j and the camera step dtheta_j act between images j and j+1:
    q_{j+1} = q_j + dP_j(q_j, theta_j),  theta_{j+1} = theta_j + dtheta_j(E_j, memory_j).
The policy's memory (previous image, angle, move) is a third state: one step of delay by design.
Logs sampled every period read the pre-update context: row j holds step j's quantities.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import DiagramBuilder, TriggerType
from pydrake.systems.primitives import ConstantVectorSource, Gain, LogVectorOutput, RandomSource

from partial_servo.frames import camera_pose_in_world
from partial_servo.multiview import tolerance_weights
from partial_servo.systems import CameraPolicy, ImageMeasurement, JacobianController, LookAndMoveRobot, TurntableCamera

LOGGED_PORTS = {
    "pose": ("robot", "pose"),
    "theta": ("camera", "theta"),
    "image_error": ("measurement", "image_error"),
    "valid": ("measurement", "valid"),
    "move": ("controller", "move"),
    "camera_step": ("policy", "camera_step"),
}


@dataclass
class BuiltDiagram:
    """A built diagram and its named handles: ``systems[name]``, ``loggers[name]`` (the
    ``VectorLogSink``s sampled once per look-and-move period), for the robot cell the ``cell``
    handles (:class:`partial_servo.cell.model.Cell`) and ``extras``. The loggers are sampled at
    t_j + ``sample_offset`` of every period; ``done`` and ``rows`` are the task's hooks, set by
    :func:`partial_servo.pipeline.build`."""

    diagram: object
    systems: dict
    loggers: dict
    cell: object = None
    extras: dict = field(default_factory=dict)
    sample_offset: float = 0.0
    done: object = None
    rows: object = None


def connect_controller_and_policy(builder, measurement, theta_port, controller, policy, move_sink, camera_step_sink):
    """The loop shared by every moving-camera diagram: the measurement's image_error and valid,
    and the camera angle, into the JacobianController and the CameraPolicy; the move to the
    robot (``move_sink``) and to the policy; the camera step to the camera (``camera_step_sink``)."""
    for consumer in (controller, policy):
        builder.Connect(measurement.GetOutputPort("image_error"), consumer.GetInputPort("image_error"))
        builder.Connect(measurement.GetOutputPort("valid"), consumer.GetInputPort("valid"))
        builder.Connect(theta_port, consumer.GetInputPort("theta"))
    builder.Connect(controller.GetOutputPort("move"), move_sink)
    builder.Connect(controller.GetOutputPort("move"), policy.GetInputPort("move"))
    builder.Connect(policy.GetOutputPort("camera_step"), camera_step_sink)


def add_pixel_noise(builder, name, scenario):
    """Gaussian pixel noise of std camera.pixel_noise [px], one draw per period (a
    ``RandomSource`` seeded by the context's RandomGenerator), or zeros."""
    size = scenario.task.maths.noise_size
    if scenario.camera.pixel_noise > 0.0:
        source = builder.AddNamedSystem(
            f"{name}_source", RandomSource(RandomDistribution.kGaussian, size, scenario.camera.period)
        )
        noise = builder.AddNamedSystem(name, Gain(scenario.camera.pixel_noise, size))
        builder.Connect(source.get_output_port(0), noise.get_input_port(0))
        return noise
    return builder.AddNamedSystem(name, ConstantVectorSource(np.zeros(size)))


def add_loggers(builder, ports):
    """``LogVectorOutput`` of each {name: output port}, sampled once per period by a forced
    publish from the pipeline's monitor (:func:`partial_servo.pipeline.run`), at t_j +
    ``sample_offset``: the one instant of each period at which every signal belongs to step j."""
    loggers = {}
    for name, port in ports.items():
        loggers[name] = LogVectorOutput(port, builder, {TriggerType.kForced})
        loggers[name].set_name(f"log_{name}")
    return loggers


def build_kinematic_diagram(scenario, log=True):
    """Build the look-and-move diagram of a point or rod scenario (one turntable camera).

    Args:
        scenario: a validated :class:`partial_servo.scenario.Scenario` (PointTask or RodTask).
        log: add ``VectorLogSink``s (``LogVectorOutput``) sampled every period for LOGGED_PORTS.

    Returns:
        :class:`BuiltDiagram`; systems are named robot, camera, measurement, controller,
        policy, noise.
    """
    task, camera = scenario.task, scenario.camera
    builder = DiagramBuilder()
    systems = {
        "robot": LookAndMoveRobot(task.initial_pose(), camera.period),
        "camera": TurntableCamera(camera),
        "measurement": ImageMeasurement(task, camera),
    }
    if scenario.uses_estimator:
        systems.update(_fewest_looks_systems(scenario))
    else:
        systems["controller"] = JacobianController(scenario.controller_parameters())
        systems["policy"] = CameraPolicy(scenario.policy_parameters(), task.maths, camera.period)
    for name, system in systems.items():
        builder.AddNamedSystem(name, system)
    robot, turntable, measurement = systems["robot"], systems["camera"], systems["measurement"]
    controller, policy = systems["controller"], systems["policy"]
    systems["noise"] = noise = add_pixel_noise(builder, "noise", scenario)

    builder.Connect(robot.GetOutputPort("pose"), measurement.GetInputPort("object_pose"))
    builder.Connect(turntable.GetOutputPort("X_WC"), measurement.GetInputPort("X_WC"))
    builder.Connect(noise.get_output_port(0), measurement.GetInputPort("pixel_noise"))
    ports = {name: systems[system].GetOutputPort(port) for name, (system, port) in LOGGED_PORTS.items()}
    if scenario.uses_estimator:
        ports.update(_connect_fewest_looks(builder, systems))
    else:
        connect_controller_and_policy(
            builder,
            measurement,
            turntable.GetOutputPort("theta"),
            controller,
            policy,
            robot.GetInputPort("move"),
            turntable.GetInputPort("camera_step"),
        )
    loggers = add_loggers(builder, ports) if log else {}
    diagram = builder.Build()
    diagram.set_name(f"kinematic_{task.maths.name}")
    return BuiltDiagram(diagram=diagram, systems=systems, loggers=loggers)


def _fewest_looks_systems(scenario):
    """The estimator, and the estimating or seed controller and the active or seed policy."""
    from partial_servo.systems.multiview import ActiveCameraPolicy, EstimatingController, MultiViewEstimator

    task, camera = scenario.task, scenario.camera
    model = scenario.estimator_model()
    weights = tolerance_weights(model, scenario.stop)
    systems = {"estimator": MultiViewEstimator(model, scenario.estimator.confident_std, weights, camera.period)}
    if scenario.controller.name == "estimating":
        systems["controller"] = EstimatingController(scenario.controller_parameters(), scenario.controller.lam_estimate)
    else:
        systems["controller"] = JacobianController(scenario.controller_parameters())
    if scenario.policy.name == "active":
        systems["policy"] = ActiveCameraPolicy(
            model, camera.step, weights, scenario.policy.first_direction, camera.period
        )
    else:
        systems["policy"] = CameraPolicy(scenario.policy_parameters(), task.maths, camera.period)
    return systems


def connect_policy_inputs(builder, policy, estimator, measurement):
    """The camera policy's view of the loop: the estimate and its covariance for the active
    policy, the image error and its validity for the seed's policies."""
    from partial_servo.systems.multiview import ActiveCameraPolicy

    if isinstance(policy, ActiveCameraPolicy):
        builder.Connect(estimator.GetOutputPort("state_estimate"), policy.GetInputPort("state_estimate"))
        builder.Connect(estimator.GetOutputPort("covariance"), policy.GetInputPort("covariance"))
    else:
        for name in ("image_error", "valid"):
            builder.Connect(measurement.GetOutputPort(name), policy.GetInputPort(name))


def _connect_fewest_looks(builder, systems):
    """Wire the estimator between the measurement and the controller and policy; return the
    extra ports to log (the estimate, its spread, the innovation test, the law)."""
    from partial_servo.systems.multiview import EstimatingController

    measurement, estimator = systems["measurement"], systems["estimator"]
    controller, policy, robot, turntable = (systems[k] for k in ("controller", "policy", "robot", "camera"))
    theta = turntable.GetOutputPort("theta")
    for name in ("image_error", "valid"):
        builder.Connect(measurement.GetOutputPort(name), estimator.GetInputPort(name))
        builder.Connect(measurement.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(theta, estimator.GetInputPort("theta"))
    builder.Connect(theta, controller.GetInputPort("theta"))
    builder.Connect(controller.GetOutputPort("move"), estimator.GetInputPort("move"))
    builder.Connect(controller.GetOutputPort("move"), robot.GetInputPort("move"))
    builder.Connect(controller.GetOutputPort("move"), policy.GetInputPort("move"))
    if isinstance(controller, EstimatingController):
        builder.Connect(estimator.GetOutputPort("estimate"), controller.GetInputPort("estimate"))
        builder.Connect(estimator.GetOutputPort("confident"), controller.GetInputPort("confident"))
    builder.Connect(theta, policy.GetInputPort("theta"))
    connect_policy_inputs(builder, policy, estimator, measurement)
    builder.Connect(policy.GetOutputPort("camera_step"), turntable.GetInputPort("camera_step"))
    ports = {
        name: estimator.GetOutputPort(name)
        for name in ("estimate", "covariance_trace", "innovation", "consistent", "confident")
    }
    if isinstance(controller, EstimatingController):
        ports["law"] = controller.GetOutputPort("law")
    return ports


def build_fixed_camera_diagram(scenario, theta):
    """The closed loop at a fixed camera, for linearisation (seed sec. 3: marginal stability).

    Robot, measurement and controller; the camera angle and pose and the pixel noise are
    ``ConstantVectorSource``s (named ``theta_source``, ``X_WC_source``). The robot's pose is
    the only state, so ``IsDifferenceEquationSystem()`` holds and Drake's ``Linearize``
    applies. The diagram exports the robot's ``pose`` as its output; it has no inputs.
    Change theta with :func:`set_fixed_camera_angle`.

    Returns:
        :class:`BuiltDiagram` (no loggers).
    """
    task, camera = scenario.task, scenario.camera
    builder = DiagramBuilder()
    systems = {
        "robot": LookAndMoveRobot(task.initial_pose(), camera.period),
        "measurement": ImageMeasurement(task, camera),
        "controller": JacobianController(scenario.controller_parameters()),
        "theta_source": ConstantVectorSource(np.array([float(theta)])),
        "X_WC_source": ConstantVectorSource(camera_pose_in_world(float(theta), camera.r, camera.axis_offset)),
        "noise": ConstantVectorSource(np.zeros(task.maths.noise_size)),
    }
    for name, system in systems.items():
        builder.AddNamedSystem(name, system)
    robot, measurement, controller = systems["robot"], systems["measurement"], systems["controller"]
    builder.Connect(robot.GetOutputPort("pose"), measurement.GetInputPort("object_pose"))
    builder.Connect(systems["X_WC_source"].get_output_port(0), measurement.GetInputPort("X_WC"))
    builder.Connect(systems["noise"].get_output_port(0), measurement.GetInputPort("pixel_noise"))
    builder.Connect(measurement.GetOutputPort("image_error"), controller.GetInputPort("image_error"))
    builder.Connect(measurement.GetOutputPort("valid"), controller.GetInputPort("valid"))
    builder.Connect(systems["theta_source"].get_output_port(0), controller.GetInputPort("theta"))
    builder.Connect(controller.GetOutputPort("move"), robot.GetInputPort("move"))
    builder.ExportOutput(robot.GetOutputPort("pose"), "pose")
    diagram = builder.Build()
    diagram.set_name(f"fixed_camera_{task.maths.name}")
    return BuiltDiagram(diagram=diagram, systems=systems, loggers={})


def set_fixed_camera_angle(built, context, scenario, theta):
    """Set the camera angle (and pose) of a :func:`build_fixed_camera_diagram` context."""
    camera = scenario.camera
    for name, value in (
        ("theta_source", np.array([float(theta)])),
        ("X_WC_source", camera_pose_in_world(float(theta), camera.r, camera.axis_offset)),
    ):
        source = built.systems[name]
        source.get_mutable_source_value(source.GetMyMutableContextFromRoot(context)).set_value(value)
