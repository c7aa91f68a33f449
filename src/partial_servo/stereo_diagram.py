"""Factory of the occluded-stereo diagram: two fixed cameras, each seeing the rods or not.

Wiring (one period = one look-and-move step)::

    LookAndMoveRobot.pose --> WeakPerspectiveMeasurement (one per camera, fixed X_WC)
    measurements' valid ----> Multiplexer --> OcclusionSchedule.measured_valid
    measurements' E --------> Multiplexer --> JacobianController.image_error (n views)
    OcclusionSchedule.valid -> JacobianController.valid
    camera angles (constant) -> JacobianController.theta
    JacobianController.move --> LookAndMoveRobot.move

The controller is the same generic one, dP = -lam pinv(J_avail) E_avail, on the rows of the
cameras available at the step: rank 5 with both (a full-rank step), rank 3 with one, no move
with none. Convergence follows Theorem 1 when the availability pattern lets both views in
within every block of steps; a pattern that never shows one camera cannot converge.
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Multiplexer

from partial_servo.frames import camera_pose_in_world
from partial_servo.kinematic_diagram import KinematicDiagram
from partial_servo.scenario import (camera_parameters_list, controller_parameters, initial_pose,
                                    measurement_parameters)
from partial_servo.systems import (JacobianController, LookAndMoveRobot, OcclusionSchedule,
                                   WeakPerspectiveMeasurement)
from partial_servo.systems.occlusion import OcclusionParameters
from partial_servo.tasks import ROD_3D


def occlusion_parameters(scenario):
    occlusion = scenario.occlusion
    return OcclusionParameters(camera_count=len(scenario.camera_angles),
                               probability=occlusion.probability,
                               pattern=tuple(tuple(row) for row in occlusion.pattern),
                               seed=occlusion.seed, period=scenario.period)


def build_stereo_diagram(scenario, log=True):
    """Build the diagram of a :class:`partial_servo.scenario.StereoScenario`.

    Returns:
        :class:`partial_servo.kinematic_diagram.KinematicDiagram`; loggers pose, image_error
        (all views), valid (per camera, after occlusion), move.
    """
    cameras = camera_parameters_list(scenario)
    n = len(cameras)
    builder = DiagramBuilder()
    robot = builder.AddNamedSystem("robot", LookAndMoveRobot(initial_pose(scenario), scenario.period))
    controller = builder.AddNamedSystem("controller", JacobianController(controller_parameters(scenario)))
    occlusion = builder.AddNamedSystem("occlusion", OcclusionSchedule(occlusion_parameters(scenario)))
    errors = builder.AddNamedSystem("image_errors", Multiplexer([ROD_3D.error_size] * n))
    valids = builder.AddNamedSystem("measured_valid", Multiplexer([1] * n))
    thetas = builder.AddNamedSystem("camera_angles", ConstantVectorSource(np.array(scenario.camera_angles, float)))
    noise = builder.AddNamedSystem("noise", ConstantVectorSource(np.zeros(ROD_3D.noise_size)))
    systems = {"robot": robot, "controller": controller, "occlusion": occlusion}
    for i, camera in enumerate(cameras):
        measurement = builder.AddNamedSystem(f"measurement_{i}",
                                             WeakPerspectiveMeasurement(measurement_parameters(scenario)))
        pose = builder.AddNamedSystem(f"X_WC_{i}", ConstantVectorSource(
            camera_pose_in_world(camera.theta0, camera.r, camera.axis_offset, camera.p_WT)))
        builder.Connect(robot.GetOutputPort("pose"), measurement.GetInputPort("object_pose"))
        builder.Connect(pose.get_output_port(0), measurement.GetInputPort("X_WC"))
        builder.Connect(noise.get_output_port(0), measurement.GetInputPort("pixel_noise"))
        builder.Connect(measurement.GetOutputPort("image_error"), errors.get_input_port(i))
        builder.Connect(measurement.GetOutputPort("valid"), valids.get_input_port(i))
        systems[f"measurement_{i}"] = measurement
    builder.Connect(valids.get_output_port(0), occlusion.GetInputPort("measured_valid"))
    builder.Connect(errors.get_output_port(0), controller.GetInputPort("image_error"))
    builder.Connect(occlusion.GetOutputPort("valid"), controller.GetInputPort("valid"))
    builder.Connect(thetas.get_output_port(0), controller.GetInputPort("theta"))
    builder.Connect(controller.GetOutputPort("move"), robot.GetInputPort("move"))
    loggers = {}
    if log:
        for name, port in (("pose", robot.GetOutputPort("pose")), ("image_error", errors.get_output_port(0)),
                           ("valid", occlusion.GetOutputPort("valid")), ("move", controller.GetOutputPort("move"))):
            loggers[name] = LogVectorOutput(port, builder, scenario.period)
            loggers[name].set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name("stereo_rod_3d")
    return KinematicDiagram(diagram=diagram, systems=systems, loggers=loggers)
