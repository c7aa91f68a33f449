"""Factory of the occluded-stereo diagram: fixed cameras, each seeing the rods or not.

Wiring (one period = one look-and-move step)::

    LookAndMoveRobot.pose --> ImageMeasurement (one per camera, fixed X_WC)
    measurements' valid ----> Multiplexer --> OcclusionSchedule.measured_valid
    measurements' E --------> Multiplexer --> JacobianController.image_error (n views)
    OcclusionSchedule.valid -> JacobianController.valid
    camera angles (constant) -> JacobianController.theta
    JacobianController.move --> LookAndMoveRobot.move

The controller is the same generic one, dP = -lam pinv(J_avail) E_avail, on the rows of the
cameras available at the step: rank 5 with both (a full-rank step), rank 3 with one, no move
with none. Convergence follows Theorem 1 when the availability pattern lets both views in
within every block of steps; a pattern that never shows one camera cannot converge.

The imperfect truth acts as in the kinematic diagram (:mod:`partial_servo.diagrams.kinematic`):
the robot executes the commanded move with ``robot.*``'s errors, and each camera's images may
be outliers or lost (an :class:`partial_servo.systems.ImageCorruption` ``corruption_i`` per
camera, drawing as camera i); a lost image is one more unavailable view. The cameras are fixed:
``camera.step_error`` does not apply.
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer

from partial_servo.diagrams.loop import (
    BuiltDiagram,
    add_loggers,
    add_pixel_noise,
    connect_image_path,
    with_kinematic_hooks,
)
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.systems import ImageMeasurement, JacobianController, LookAndMoveRobot, OcclusionSchedule


def build_stereo_diagram(scenario, log=True):
    """Build the diagram of a StereoRods scenario.

    Returns:
        :class:`partial_servo.diagrams.loop.BuiltDiagram`; loggers pose, image_error
        (all views), valid (per camera, after occlusion), move.
    """
    task, camera = scenario.task, scenario.camera
    angles = scenario.camera_angles
    n = len(angles)
    builder = DiagramBuilder()
    robot = builder.AddNamedSystem(
        "robot", LookAndMoveRobot(task.initial_pose(), camera.period, scenario.robot, camera.seed)
    )
    controller = builder.AddNamedSystem("controller", JacobianController(scenario.controller_parameters()))
    occlusion = builder.AddNamedSystem("occlusion", OcclusionSchedule(task.occlusion, n, camera.period))
    errors = builder.AddNamedSystem("image_errors", Multiplexer([task.maths.error_size] * n))
    valids = builder.AddNamedSystem("measured_valid", Multiplexer([1] * n))
    thetas = builder.AddNamedSystem("camera_angles", ConstantVectorSource(np.array(angles, float)))
    systems = {"robot": robot, "controller": controller, "occlusion": occlusion}
    for i, theta in enumerate(angles):
        measurement = builder.AddNamedSystem(f"measurement_{i}", ImageMeasurement(task, camera))
        pose = builder.AddNamedSystem(f"X_WC_{i}", ConstantVectorSource(camera_pose_in_world(theta, camera.r)))
        noise = add_pixel_noise(builder, f"noise_{i}", scenario, i)
        builder.Connect(robot.GetOutputPort("pose"), measurement.GetInputPort("object_pose"))
        builder.Connect(pose.get_output_port(0), measurement.GetInputPort("X_WC"))
        measured = connect_image_path(builder, f"corruption_{i}", scenario, noise, measurement, i)
        builder.Connect(measured.GetOutputPort("image_error"), errors.get_input_port(i))
        builder.Connect(measured.GetOutputPort("valid"), valids.get_input_port(i))
        systems[f"measurement_{i}"] = measurement
        if measured is not measurement:
            systems[f"corruption_{i}"] = measured
    builder.Connect(valids.get_output_port(0), occlusion.GetInputPort("measured_valid"))
    builder.Connect(errors.get_output_port(0), controller.GetInputPort("image_error"))
    builder.Connect(occlusion.GetOutputPort("valid"), controller.GetInputPort("valid"))
    builder.Connect(thetas.get_output_port(0), controller.GetInputPort("theta"))
    builder.Connect(controller.GetOutputPort("move"), robot.GetInputPort("move"))
    loggers = {}
    if log:
        loggers = add_loggers(
            builder,
            {
                "pose": robot.GetOutputPort("pose"),
                "image_error": errors.get_output_port(0),
                "valid": occlusion.GetOutputPort("valid"),
                "move": controller.GetOutputPort("move"),
            },
        )
    diagram = builder.Build()
    diagram.set_name("stereo_rods")
    return with_kinematic_hooks(BuiltDiagram(diagram=diagram, systems=systems, loggers=loggers), scenario)
