"""The robot cell's controller: the measurement, the estimator, the controller, the camera policy,
the arm's and the table's motion and the force rule, as one Diagram whose inputs are the
station's sensor ports (:mod:`partial_servo.cell.station`) and whose outputs are its commands.
It reads nothing else: it builds its own model of the robot (the station's directives: the
kinematics and the tool's load a real robot's controller knows), so that it could run in
another process (``tests/test_station.py`` walks the connections).

Wiring::

    camera.rgb_image (or camera.label_image: the simulation-only label measurement)
        --> CrossingPointMeasurement (camera rate) --> image_error, valid, stage
    image_error, valid, theta --> the loop's systems (diagrams.loop: controller, policy, estimator)
    controller.move --> ArmMotion (task-space IK on the believed kinematics) --> arm.position, arm.velocity,
                                                 arm.torque (gravity at the target, its own model)
    policy.camera_step (, measurement.sweep) --> TableCommand --> table.position (= theta)
    arm.position_measured --> ArmMotion (its start), ToolContactWrench, ForceGuidedInsertion
    table.position_measured --> TableCommand (its start)
    wrist.wrench, arm.position_measured --> ToolContactWrench --> contact_wrench
        --> ForceGuidedInsertion (task.insertion_control: force) --> arm.position, arm.velocity

Inputs: :data:`SENSOR_INPUTS` (those the scenario uses; with ``cell.interface: lcm`` also
:data:`CAPTURE_INPUT`, the image's capture time, :mod:`partial_servo.cell.lcm_interface`).
Outputs: :data:`COMMAND_OUTPUTS` and, for the loggers, :data:`SIGNAL_OUTPUTS` (with the
estimator's ``estimate``, ``confident``, ``covariance`` and ``law`` where it runs,
``compliance_phase`` with the force rule).
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer

from partial_servo.cell.arm_kinematics import ArmKinematics, JointLimitAvoidance
from partial_servo.cell.cell_models import control_plant
from partial_servo.cell.compliance import ForceGuidedInsertion
from partial_servo.cell.estimating import CellEstimatingController, cell_estimator_model
from partial_servo.cell.force_sensing import ToolContactWrench
from partial_servo.cell.model import CellGeometry, principal_point, table_position
from partial_servo.cell.systems import ArmMotion, CrossingPointMeasurement, CrossingPointParameters, TableCommand
from partial_servo.diagrams.loop import connect_loop, loop_systems

# The controller's inputs: the station's sensor ports (and, for the simulation-only label
# measurement, the renderer's label image, fed from the station's truth.label_image).
SENSOR_INPUTS = ("camera.rgb_image", "arm.position_measured", "table.position_measured", "wrist.wrench")
LABEL_INPUT = "camera.label_image"
# With the LCM interface (cell.interface: lcm), the image's capture time [s], its utime.
CAPTURE_INPUT = "camera.capture_time"
COMMAND_OUTPUTS = ("arm.position", "arm.velocity", "arm.torque", "table.position")
SIGNAL_OUTPUTS = (
    "image_error",
    "valid",
    "stage",
    "renders",
    "move",
    "camera_step",
    "arm_target",
    "arm_counters",
    "contact_wrench",
)


@dataclass
class Controller:
    """Handles of the built controller: its systems by name, the believed kinematics (on the
    controller's own plant) and that plant's resolved names."""

    systems: dict
    kinematics: ArmKinematics
    models: object
    plant: object


def base_distance(plant, models, params):
    """The arm's base (its chain's first body's origin) from the turntable's axis, in the floor's
    plane [m], on the controller's model of the cell (its calibration)."""
    context = plant.CreateDefaultContext()
    p_WB = models.base_body.EvalPoseInWorld(context).translation()
    axis = table_position(params)
    return float(math.hypot(p_WB[0] - axis[0], p_WB[1] - axis[1]))


def believed_kinematics(scenario, plant, models, params):
    """The controller's :class:`ArmKinematics`: its own plant, the believed task frame (turned by
    the base-to-table calibration error's yaw, ``calibration.base_to_table_error``) and the
    joint-limit avoidance where ``task.joint_limits.avoid``."""
    limits = scenario.task.joint_limits
    avoidance = JointLimitAvoidance(limits.activation, limits.gain) if limits.avoid else None
    yaw_error = math.atan2(scenario.calibration.base_to_table_error, base_distance(plant, models, params))
    return ArmKinematics(plant, models, params.p_WT, yaw_error=yaw_error, avoidance=avoidance)


def _cell_estimating_controller(scenario, model, period, offset):
    """The cell's estimating controller: it runs the stages (:mod:`partial_servo.cell.estimating`)."""
    return CellEstimatingController(
        scenario.controller_parameters(), scenario.controller.lam_estimate, model, scenario.task, period, offset
    )


def build_controller(scenario, labels=None, over_lcm=None, model=None):
    """The controller of ``scenario`` (an InsertionCell) as a Diagram (see the module's docstring).

    Args:
        scenario: a validated :class:`partial_servo.scenario.Scenario`.
        labels: (tool, part) render labels, for the simulation-only label-image measurement
            (``camera.cell_image: label``); unused otherwise.
        over_lcm: the controller's sensors come over LCM (:mod:`partial_servo.cell.lcm_interface`):
            the image's capture time is an input (:data:`CAPTURE_INPUT`); None: as
            ``cell.interface`` says.
        model: (plant, CellModels), the robot's own model that the controller knows:
            :func:`partial_servo.cell.cell_models.control_plant` of the scenario, or None to
            build it (the one Diagram passes the one its start was solved on, built once).

    Returns:
        (controller Diagram, :class:`Controller`).
    """
    task, camera, station = scenario.task, scenario.camera, scenario.task.station
    period, offset = camera.period, 0.5 * task.plant.time_step
    params = CellGeometry.of(scenario)
    plant, models = control_plant(scenario) if model is None else model
    believed = believed_kinematics(scenario, plant, models, params)
    home = np.asarray(station.arm.home or np.zeros(believed.size), dtype=float)
    estimating = scenario.uses_estimator
    over_lcm = scenario.cell.interface == "lcm" if over_lcm is None else bool(over_lcm)
    rod_label, pipe_label = labels if labels is not None else (0, 0)
    systems = {
        "measurement": CrossingPointMeasurement(
            CrossingPointParameters(
                rod_label=rod_label,
                pipe_label=pipe_label,
                center=principal_point(params),
                focal=camera.f,
                spacing=task.line_spacing,
                goal_offset=task.goal_offset_px,
                alignment=task.alignment,
                period=period,
                switch=not estimating,
                camera=camera,
                cell_image=camera.cell_image,
                rod_colour=tuple(station.tool.colour),
                pipe_colour=tuple(station.part.colour),
                aspect=params.aspect,
                max_image_age=scenario.cell.max_image_age if over_lcm else None,
            )
        ),
        "arm_motion": ArmMotion(
            believed,
            home,
            period,
            offset,
            task.push_along_rod,
            scenario.robot,
            camera.seed,
            force_guided=task.insertion_control == "force",
            gravity=station.arm.gravity_compensation == "controller",
        ),
        "table_command": TableCommand(
            camera.theta0,
            period,
            offset,
            sweep_step=0.0 if scenario.policy.name == "static" else camera.step,
            first_direction=scenario.policy.first_direction,
        ),
        "tool_wrench": ToolContactWrench(believed),
    }
    model = cell_estimator_model(scenario) if estimating else None
    systems.update(loop_systems(scenario, period, offset, model, _cell_estimating_controller))
    if task.insertion_control == "force":
        systems["force_guided_insertion"] = ForceGuidedInsertion(
            believed,
            task.compliance,
            task.max_force_n,
            task.insertion_depth,
            task.goal_offset_px / scenario.controller_parameters().k,
        )
    builder = DiagramBuilder()
    for name, system in systems.items():
        builder.AddNamedSystem(name, system)
    measurement, arm_motion, table = systems["measurement"], systems["arm_motion"], systems["table_command"]
    wrench = systems["tool_wrench"]

    if camera.cell_image == "colour":
        builder.ExportInput(measurement.GetInputPort("color_image"), "camera.rgb_image")
    else:  # the simulation-only label measurement: the station's truth.label_image
        builder.ExportInput(measurement.GetInputPort("label_image"), LABEL_INPUT)
    if measurement.HasInputPort("capture_time"):
        builder.ExportInput(measurement.GetInputPort("capture_time"), CAPTURE_INPUT)
    builder.ExportInput(table.GetInputPort("table_position"), "table.position_measured")
    arm_position = builder.ExportInput(arm_motion.GetInputPort("arm_position"), "arm.position_measured")
    builder.ConnectInput(arm_position, wrench.GetInputPort("arm_position"))
    builder.ExportInput(wrench.GetInputPort("wrench"), "wrist.wrench")

    theta = table.GetOutputPort("theta")
    builder.Connect(theta, measurement.GetInputPort("theta"))
    extra = connect_loop(
        builder,
        systems,
        measurement,
        theta,
        [arm_motion.GetInputPort("move")],
        table.GetInputPort("camera_step"),
        estimator_logs=("estimate", "confident", "covariance"),
    )
    if estimating:  # the estimating controller runs the stages
        stage = systems["controller"].GetOutputPort("stage")
    else:  # the measurement's rule switches the stage and sweeps the table
        stage = measurement.GetOutputPort("stage")
        builder.Connect(measurement.GetOutputPort("sweep"), table.GetInputPort("sweep"))
    builder.Connect(stage, arm_motion.GetInputPort("stage"))
    command = arm_motion.GetOutputPort("desired_state")
    if "force_guided_insertion" in systems:
        force_rule = systems["force_guided_insertion"]
        builder.Connect(wrench.GetOutputPort("contact_wrench"), force_rule.GetInputPort("contact_wrench"))
        builder.Connect(arm_motion.GetOutputPort("counters"), force_rule.GetInputPort("arm_counters"))
        builder.Connect(command, force_rule.GetInputPort("vision_state"))
        builder.ConnectInput(arm_position, force_rule.GetInputPort("arm_position"))
        command = force_rule.GetOutputPort("desired_state")
        extra["compliance_phase"] = force_rule.GetOutputPort("phase")
    split = builder.AddNamedSystem("arm_command", Demultiplexer([believed.size, believed.size]))
    builder.Connect(command, split.get_input_port())
    builder.ExportOutput(split.get_output_port(0), "arm.position")
    builder.ExportOutput(split.get_output_port(1), "arm.velocity")
    builder.ExportOutput(arm_motion.GetOutputPort("feedforward"), "arm.torque")
    builder.ExportOutput(theta, "table.position")
    for name, port in {
        "image_error": measurement.GetOutputPort("image_error"),
        "valid": measurement.GetOutputPort("valid"),
        "stage": stage,
        "renders": measurement.GetOutputPort("renders"),
        "move": systems["controller"].GetOutputPort("move"),
        "camera_step": systems["policy"].GetOutputPort("camera_step"),
        "arm_target": arm_motion.GetOutputPort("target"),
        "arm_counters": arm_motion.GetOutputPort("counters"),
        "contact_wrench": wrench.GetOutputPort("contact_wrench"),
        **extra,
    }.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("controller")
    return diagram, Controller(systems=systems, kinematics=believed, models=models, plant=plant)
