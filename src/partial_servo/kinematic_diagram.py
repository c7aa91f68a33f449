"""Factory of the kinematic look-and-move diagram (the 2-D point task and the 3-D rod task).

Wiring (all discrete, one period = one look-and-move step j, every update at offset 0)::

    LookAndMoveRobot.pose ----> WeakPerspectiveMeasurement.object_pose
    TurntableCamera.X_WC -----> WeakPerspectiveMeasurement.X_WC
    noise source -------------> WeakPerspectiveMeasurement.pixel_noise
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

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Gain, LogVectorOutput, RandomSource

from partial_servo.frames import camera_pose_in_world
from partial_servo.scenario import (camera_parameters, controller_parameters, initial_pose,
                                    measurement_parameters, policy_parameters)
from partial_servo.systems import (CameraPolicy, JacobianController, LookAndMoveRobot,
                                   TurntableCamera, WeakPerspectiveMeasurement)
from partial_servo.tasks import get_task

LOGGED_PORTS = {
    "pose": ("robot", "pose"),
    "theta": ("camera", "theta"),
    "image_error": ("measurement", "image_error"),
    "valid": ("measurement", "valid"),
    "move": ("controller", "move"),
    "camera_step": ("policy", "camera_step"),
}


@dataclass
class KinematicDiagram:
    """The built diagram and named handles: ``systems[name]``, ``loggers[name]``."""
    diagram: object
    systems: dict
    loggers: dict


def connect_controller_and_policy(builder, measurement, theta_port, controller, policy, move_sink,
                                  camera_step_sink):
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


def build_kinematic_diagram(scenario, log=True):
    """Build the look-and-move diagram of a :class:`PointScenario` or :class:`RodScenario`.

    Args:
        scenario: a validated scenario.
        log: add ``VectorLogSink``s (``LogVectorOutput``) sampled every period for LOGGED_PORTS.

    Returns:
        :class:`KinematicDiagram`; systems are named robot, camera, measurement, controller,
        policy, noise.
    """
    task = get_task(scenario.task)
    builder = DiagramBuilder()
    systems = {
        "robot": LookAndMoveRobot(initial_pose(scenario), scenario.period),
        "camera": TurntableCamera(camera_parameters(scenario)),
        "measurement": WeakPerspectiveMeasurement(measurement_parameters(scenario)),
        "controller": JacobianController(controller_parameters(scenario)),
        "policy": CameraPolicy(policy_parameters(scenario), scenario.task, scenario.period),
    }
    for name, system in systems.items():
        system.set_name(name)
        builder.AddSystem(system)
    robot, camera, measurement = systems["robot"], systems["camera"], systems["measurement"]
    controller, policy = systems["controller"], systems["policy"]

    if scenario.pixel_noise > 0.0:
        source = builder.AddNamedSystem(
            "noise_source", RandomSource(RandomDistribution.kGaussian, task.noise_size, scenario.period))
        noise = builder.AddNamedSystem("noise", Gain(scenario.pixel_noise, task.noise_size))
        builder.Connect(source.get_output_port(0), noise.get_input_port(0))
    else:
        noise = builder.AddNamedSystem("noise", ConstantVectorSource(np.zeros(task.noise_size)))
    systems["noise"] = noise

    builder.Connect(robot.GetOutputPort("pose"), measurement.GetInputPort("object_pose"))
    builder.Connect(camera.GetOutputPort("X_WC"), measurement.GetInputPort("X_WC"))
    builder.Connect(noise.get_output_port(0), measurement.GetInputPort("pixel_noise"))
    connect_controller_and_policy(builder, measurement, camera.GetOutputPort("theta"), controller, policy,
                                  robot.GetInputPort("move"), camera.GetInputPort("camera_step"))

    loggers = {}
    if log:
        for name, (system_name, port_name) in LOGGED_PORTS.items():
            logger = LogVectorOutput(systems[system_name].GetOutputPort(port_name), builder,
                                     scenario.period)
            logger.set_name(f"log_{name}")
            loggers[name] = logger
    diagram = builder.Build()
    diagram.set_name(f"kinematic_{scenario.task}")
    return KinematicDiagram(diagram=diagram, systems=systems, loggers=loggers)


def build_fixed_camera_diagram(scenario, theta):
    """The closed loop at a fixed camera, for linearisation (seed sec. 3: marginal stability).

    Robot, measurement and controller; the camera angle and pose and the pixel noise are
    ``ConstantVectorSource``s (named ``theta_source``, ``X_WC_source``). The robot's pose is
    the only state, so ``IsDifferenceEquationSystem()`` holds and Drake's ``Linearize``
    applies. The diagram exports the robot's ``pose`` as its output; it has no inputs.
    Change theta with :func:`set_fixed_camera_angle`.

    Returns:
        :class:`KinematicDiagram` (no loggers).
    """
    task = get_task(scenario.task)
    builder = DiagramBuilder()
    camera = camera_parameters(scenario)
    systems = {
        "robot": LookAndMoveRobot(initial_pose(scenario), scenario.period),
        "measurement": WeakPerspectiveMeasurement(measurement_parameters(scenario)),
        "controller": JacobianController(controller_parameters(scenario)),
        "theta_source": ConstantVectorSource(np.array([float(theta)])),
        "X_WC_source": ConstantVectorSource(
            camera_pose_in_world(float(theta), camera.r, camera.axis_offset, camera.p_WT)),
        "noise": ConstantVectorSource(np.zeros(task.noise_size)),
    }
    for name, system in systems.items():
        system.set_name(name)
        builder.AddSystem(system)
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
    diagram.set_name(f"fixed_camera_{scenario.task}")
    return KinematicDiagram(diagram=diagram, systems=systems, loggers={})


def set_fixed_camera_angle(built, context, scenario, theta):
    """Set the camera angle (and pose) of a :func:`build_fixed_camera_diagram` context."""
    camera = camera_parameters(scenario)
    for name, value in (("theta_source", np.array([float(theta)])),
                        ("X_WC_source", camera_pose_in_world(float(theta), camera.r,
                                                             camera.axis_offset, camera.p_WT))):
        source = built.systems[name]
        source.get_mutable_source_value(source.GetMyMutableContextFromRoot(context)).set_value(value)
