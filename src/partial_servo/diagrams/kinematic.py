"""Factory of the kinematic look-and-move diagram (the 2-D point task and the 3-D rod task).

Wiring (all discrete, one period = one look-and-move step j, every update at offset 0)::

    LookAndMoveRobot.pose ----> ImageMeasurement.object_pose
    TurntableCamera.X_WC -----> ImageMeasurement.X_WC
    noise source -------------> ImageMeasurement.pixel_noise
    image_error, valid -------> JacobianController, CameraPolicy
    TurntableCamera.theta_commanded -> JacobianController.theta, CameraPolicy.theta
    JacobianController.move --> LookAndMoveRobot.move, CameraPolicy.move
    CameraPolicy.camera_step -> TurntableCamera.camera_step

The imperfect truth (off by default; :mod:`partial_servo.maths.imperfect_truth`): the robot
executes the commanded move with its errors (``robot.*``), the turntable the commanded step
with its gain error (``camera.step_error``: the image is taken at the true angle ``theta``,
the controllers get ``theta_commanded``, the angle the turntable believes it is at), and an
:class:`partial_servo.systems.ImageCorruption` (named ``corruption``) sits around the
measurement where images may be outliers or lost: noise -> corruption -> measurement ->
corruption -> the loop. The loop's ``move`` input of the robot, the estimator and the policy is
the commanded move. With every knob 0 the diagram is the ideal truth's: no corruption, the
robot's and the turntable's states as ever, ``theta_commanded`` = ``theta``.

Where the delays sit: only the robot's pose q and the camera angle theta are sample-and-hold
states. At tick j the measurement, the controller and the policy are feedthrough functions of
(q_j, theta_j, policy memory), so the image of step j is taken of the pose of step j before the
j-th move, and both the move dP_j and the camera step dtheta_j act between images j and j+1::

    q_{j+1} = q_j + dP_j(q_j, theta_j),  theta_{j+1} = theta_j + dtheta_j(E_j, memory_j).

The policy's memory (previous image, angle, move) is a third state: one step of delay by design.
Logs sampled every period read the pre-update context: row j holds step j's quantities.
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from partial_servo.diagrams.loop import (
    BuiltDiagram,
    add_loggers,
    add_pixel_noise,
    connect_image_path,
    connect_inputs,
    connect_loop,
    loop_systems,
    with_kinematic_hooks,
)
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.scenario import registry
from partial_servo.systems import ImageMeasurement, JacobianController, LookAndMoveRobot, TurntableCamera

LOGGED_PORTS = {
    "pose": ("robot", "pose"),
    "theta": ("camera", "theta"),
    "image_error": ("measurement", "image_error"),
    "valid": ("measurement", "valid"),
    "move": ("controller", "move"),
    "camera_step": ("policy", "camera_step"),
}


def build_kinematic_diagram(scenario, log=True):
    """Build the look-and-move diagram of a point or rod scenario (one turntable camera).

    Args:
        scenario: a validated :class:`partial_servo.scenario.Scenario` (PointTask or RodTask).
        log: add ``VectorLogSink``s (``LogVectorOutput``) sampled every period for LOGGED_PORTS.

    Returns:
        :class:`BuiltDiagram`; systems are named robot, camera, measurement, controller,
        policy, noise (and corruption, where images are corrupted); the logged ``image_error``
        and ``valid`` are what the loop reads.
    """
    task, camera = scenario.task, scenario.camera
    builder = DiagramBuilder()
    systems = {
        "robot": LookAndMoveRobot(task.initial_pose(), camera.period, scenario.robot, camera.seed),
        "camera": TurntableCamera(camera),
        "measurement": ImageMeasurement(task, camera),
        **loop_systems(scenario, camera.period),
    }
    for name, system in systems.items():
        builder.AddNamedSystem(name, system)
    robot, turntable, measurement = systems["robot"], systems["camera"], systems["measurement"]
    systems["noise"] = noise = add_pixel_noise(builder, "noise", scenario)

    builder.Connect(robot.GetOutputPort("pose"), measurement.GetInputPort("object_pose"))
    builder.Connect(turntable.GetOutputPort("X_WC"), measurement.GetInputPort("X_WC"))
    measured = connect_image_path(builder, "corruption", scenario, noise, measurement)
    if measured is not measurement:
        systems["corruption"] = measured
    ports = {name: systems[system].GetOutputPort(port) for name, (system, port) in LOGGED_PORTS.items()}
    ports.update({name: measured.GetOutputPort(name) for name in ("image_error", "valid")})
    if camera.step_error > 0.0:  # the angle the controllers got, beside the true one
        ports["theta_commanded"] = turntable.GetOutputPort("theta_commanded")
    ports.update(
        connect_loop(
            builder,
            systems,
            measured,
            turntable.GetOutputPort("theta_commanded"),
            [robot.GetInputPort("move")],
            turntable.GetInputPort("camera_step"),
        )
    )
    loggers = add_loggers(builder, ports) if log else {}
    diagram = builder.Build()
    diagram.set_name(f"kinematic_{task.maths.name}")
    return with_kinematic_hooks(BuiltDiagram(diagram=diagram, systems=systems, loggers=loggers), scenario)


def build_fixed_camera_diagram(scenario, theta):
    """The closed loop at a fixed camera, for linearisation (paper sec. 3: marginal stability).

    Robot, measurement and controller; the camera angle and pose and the pixel noise are
    ``ConstantVectorSource``s (named ``theta_source``, ``X_WC_source``). The robot's pose is
    the only state, so ``IsDifferenceEquationSystem()`` holds and Drake's ``Linearize``
    applies. The diagram exports the robot's ``pose`` as its output; it has no inputs.
    Change theta with :func:`set_fixed_camera_angle`.

    The controller is the paper's :class:`JacobianController` (also for ``controller.name:
    estimating``, whose fallback it is), or a user's registered one
    (:func:`partial_servo.scenario.registry.register_controller`), built by its factory and
    wired by port name (``image_error``, ``valid``, ``theta``; another input is a
    ScenarioError). A user's controller with state of its own adds a discrete group: the
    diagram is then no difference-equation system (the linearizer says so).

    Returns:
        :class:`BuiltDiagram` (no loggers).
    """
    task, camera = scenario.task, scenario.camera
    builder = DiagramBuilder()
    systems = {
        "robot": LookAndMoveRobot(task.initial_pose(), camera.period),
        "measurement": ImageMeasurement(task, camera),
        "controller": fixed_camera_controller(scenario),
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
    sources = {name: measurement.GetOutputPort(name) for name in ("image_error", "valid")}
    connect_inputs(builder, controller, {**sources, "theta": systems["theta_source"].get_output_port(0)})
    builder.Connect(controller.GetOutputPort("move"), robot.GetInputPort("move"))
    builder.ExportOutput(robot.GetOutputPort("pose"), "pose")
    diagram = builder.Build()
    diagram.set_name(f"fixed_camera_{task.maths.name}")
    return BuiltDiagram(diagram=diagram, systems=systems, loggers={})


def fixed_camera_controller(scenario):
    """The controller of :func:`build_fixed_camera_diagram`: a user's registered one by its
    factory ``(scenario, period, offset)``, else the paper's :class:`JacobianController`."""
    system = registry.controllers()[scenario.controller.name].system
    if system is not None:
        return registry.resolve(system)(scenario, scenario.camera.period, 0.0)
    return JacobianController(scenario.controller_parameters())


def set_fixed_camera_angle(built, context, scenario, theta):
    """Set the camera angle (and pose) of a :func:`build_fixed_camera_diagram` context."""
    camera = scenario.camera
    for name, value in (
        ("theta_source", np.array([float(theta)])),
        ("X_WC_source", camera_pose_in_world(float(theta), camera.r, camera.axis_offset)),
    ):
        source = built.systems[name]
        source.get_mutable_source_value(source.GetMyMutableContextFromRoot(context)).set_value(value)
