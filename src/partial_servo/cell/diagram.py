"""The robot-cell diagram (paper sec. 5): alignment, then insertion.

Wiring::

    MultibodyPlant + SceneGraph (arm6, turntable, pipe; contact, Meshcat)
    plant.state --> the camera's copy of the cell + its SceneGraph --> RgbdSensor (on the turntable)
    the camera's SceneGraph query --> WindowedColourCamera (the rod's and the pipe's window)
    WindowedColourCamera.color_image (or RgbdSensor.label_image: camera.cell_image)
        --> CrossingPointMeasurement (camera rate)
    measurement E, valid --> JacobianController (believed r, f), CameraPolicy (time sharing)
    TableCommand.theta -----> JacobianController, CameraPolicy, CrossingPointMeasurement
    JacobianController.move -> ArmMotion (task-space IK), CameraPolicy
    CameraPolicy.camera_step -> TableCommand
    ArmMotion.desired_state, TableCommand.desired_state -> the plant's implicit PD
    ArmMotion.feedforward (gravity compensation) -> the plant's actuation
    plant.contact_results -> ContactMonitor (every plant step) -> logged contact force

The controller and the camera policy are the very systems of the kinematic diagrams. The run is
the one pipeline's (:func:`partial_servo.pipeline.run`): loggers sample every camera period
(timing in :mod:`partial_servo.cell.systems`), a monitor stops the simulator once the rod's end
is ``task.insertion_depth`` deep or has jammed (:class:`CellStop`), and the depth, the axis
offset and the angle are computed afterwards from the logged plant state (:func:`cell_rows`).
"""

import math

import numpy as np
from pydrake.geometry import Rgba, Sphere
from pydrake.lcm import DrakeLcm
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from pydrake.visualization import ApplyVisualizationConfig

from partial_servo.cell.arm_kinematics import ArmKinematics, JointLimitAvoidance
from partial_servo.cell.compliance import ForceGuidedInsertion
from partial_servo.cell.estimating import CellEstimatingController, cell_estimator_model
from partial_servo.cell.force_sensing import ContactMonitor, WristForceArrow, WristForceSensor
from partial_servo.cell.model import arm_plant, build_cell, principal_point, table_position
from partial_servo.cell.outcome import CellStop, arm_and_table_indices, cell_rows
from partial_servo.cell.render_window import add_windowed_camera
from partial_servo.cell.systems import (
    ArmMotion,
    CrossingPointMeasurement,
    CrossingPointParameters,
    TableCommand,
)
from partial_servo.diagrams.loop import BuiltDiagram, add_loggers, connect_loop, loop_systems
from partial_servo.maths.frames import camera_pose_in_world, points_in_camera_frame
from partial_servo.scenario import ScenarioError

# The arm's configuration from which the start pose is solved (rod pointing down over the pipe).
NOMINAL_ARM = np.array([0.0, -0.4, 0.5, 0.0, 1.9, 0.0])
# A start is refused unless the rod's end and the pipe's top project this far inside the image [px].
VIEW_MARGIN = 10
# Meshcat's view of the cell (meshcat_view): the sizes of the models [m] (models/turntable.urdf,
# models/arm6.urdf: the base's radius, the shoulder's height plus the upper arm's half width),
# the direction from the target to the viewer's camera and its distance in box diagonals.
PLATTER_RADIUS = 0.42
ARM_BASE_RADIUS = 0.09
ARM_HEIGHT = 0.5
VIEW_DIRECTION = (0.3, -1.0, 0.5)
VIEW_DISTANCE = 0.65
# The contact monitor reads the plant's contact results every this many plant steps (every one:
# a graze or an impact peak between readings would be missed; see bench/bench_insertion.py).
CONTACT_SAMPLE_STEPS = 1


def start_configuration(kinematics, task):
    """Arm joints that put the rod at the start pose task.p0 (relative to the pipe top): the
    minimum-norm solve from NOMINAL_ARM; with the joint-limit avoidance, then the avoidance's
    solve from there (the same pose, the spare freedom moved away from the limits), so that the
    avoidance never makes a reachable start unreachable."""
    target = task.initial_pose()
    result = kinematics.solve(NOMINAL_ARM, target, max_iterations=200, avoid=False)
    if not result.success:
        raise ScenarioError(
            f"the start pose task.p0 = {list(task.p0)} is unreachable for the arm "
            f"({result.reason}, residual {result.residual:.3g})"
        )
    if kinematics.avoidance is not None:
        avoided = kinematics.solve(result.q, target, max_iterations=200)
        if avoided.success:
            return avoided.q
    return result.q


def check_start_in_view(scenario, kinematics, q0):
    """Refuse (ScenarioError) a start the camera cannot measure from camera.theta0: the rod's
    lower end and the pipe's upper end must project in front of the true camera and at least
    :data:`VIEW_MARGIN` px inside the image.
    Analytic pinhole projection of the true poses (the renderer's model, the cell's camera)."""
    task, camera = scenario.task, scenario.camera
    tip_W, _ = kinematics.tip_and_axis_W(q0)
    points = {"the rod's lower end": tip_W, "the pipe's upper end": np.array([0.0, 0.0, task.pipe_top_height])}
    X_WC = camera_pose_in_world(camera.theta0, camera.r, camera.axis_offset, (0.0, 0.0, task.pipe_top_height))
    margin = VIEW_MARGIN
    for name, p_W in points.items():
        x, y, z = points_in_camera_frame(p_W[None, :], X_WC)[0]
        u, v = (
            (camera.f * x / z + 0.5 * task.width, camera.f * y / z + 0.5 * task.height) if z > 0 else (np.nan, np.nan)
        )
        if not (z > 0 and margin <= u <= task.width - margin and margin <= v <= task.height - margin):
            where = f"projects to ({u:.0f}, {v:.0f}) px" if z > 0 else "is behind the camera"
            raise ScenarioError(
                f"the start pose task.p0 = {list(task.p0)} is not in the camera's view from "
                f"camera.theta0 = {camera.theta0}: {name} {where}, outside the "
                f"{task.width}x{task.height} image less a {margin} px margin"
            )


def check_start_free(scenario, cell, diagram):
    """Refuse (ScenarioError) a start whose rod or arm already penetrates the pipe or the
    table: SceneGraph's point-pair penetration query in the built diagram's default context
    (the arm at the start joints)."""
    plant = cell.plant
    context = diagram.CreateDefaultContext()
    query = plant.get_geometry_query_input_port().Eval(plant.GetMyContextFromRoot(context))
    inspector = query.inspector()
    robot = {plant.GetBodyFrameIdOrThrow(i) for i in plant.GetBodyIndices(cell.arm)}
    for pair in query.ComputePointPairPenetration():
        frames = {inspector.GetFrameId(pair.id_A), inspector.GetFrameId(pair.id_B)}
        if frames & robot:
            names = " and ".join(inspector.GetName(g) for g in (pair.id_A, pair.id_B))
            raise ScenarioError(
                f"the start pose task.p0 = {list(scenario.task.p0)} puts the arm inside another "
                f"body ({names} overlap by {1000 * pair.depth:.1f} mm)"
            )


def build_cell_diagram(scenario, meshcat=None, render_window=True):
    """Build the cell's closed loop for an InsertionCell scenario.

    Args:
        scenario: a validated :class:`partial_servo.scenario.Scenario` with an InsertionCell.
        meshcat: a ``Meshcat`` to visualise in (``task.visualization``, Drake's
            VisualizationConfig), or None.
        render_window: the colour image is rendered only in the window of the rod and the pipe
            (:mod:`partial_servo.cell.render_window`); False renders it whole (the
            RgbdSensor's ``color_image``).

    Returns:
        :class:`partial_servo.diagrams.kinematic.BuiltDiagram` with ``cell`` (the plant and
        sensor handles), the loggers of :func:`cell_rows`, and ``extras``: ``kinematics``
        (the true rod kinematics), ``q0`` (the start joints), ``X_WB`` (the arm's base).
    """
    task, camera = scenario.task, scenario.camera
    period, offset = camera.period, 0.5 * task.plant.time_step
    # The start's joints and view first, on the arm alone (the cell plant's kinematic chain: the
    # same joints, to the bit): a refused draw builds no cell.
    limits = task.joint_limits
    avoidance = JointLimitAvoidance(limits.activation, limits.gain) if limits.avoid else None
    arm_alone = ArmKinematics(*arm_plant(scenario), (0.0, 0.0, task.pipe_top_height), avoidance=avoidance)
    q0 = start_configuration(arm_alone, task)
    check_start_in_view(scenario, arm_alone, q0)
    builder = DiagramBuilder()
    cell = build_cell(builder, scenario, illustrated=meshcat is not None)
    plant, params = cell.plant, cell.params
    yaw_error = math.atan2(scenario.calibration.base_to_table_error, task.base_distance)
    kinematics = ArmKinematics(plant, cell.arm, params.p_WT)
    believed = ArmKinematics(plant, cell.arm, params.p_WT, yaw_error=yaw_error, avoidance=avoidance)
    plant.SetDefaultPositions(cell.arm, q0)
    plant.GetJointByName("table_joint", cell.table).set_default_angle(camera.theta0)

    fewest = scenario.uses_estimator
    systems = {
        "measurement": CrossingPointMeasurement(
            CrossingPointParameters(
                rod_label=cell.rod_label(),
                pipe_label=cell.pipe_label(),
                center=principal_point(params),
                focal=camera.f,
                spacing=task.line_spacing,
                goal_offset=task.goal_offset_px,
                alignment=task.alignment,
                period=period,
                switch=not fewest,
                camera=camera,
                cell_image=camera.cell_image,
            )
        ),
        "arm_motion": ArmMotion(
            believed,
            q0,
            period,
            offset,
            task.push_along_rod,
            scenario.robot,
            camera.seed,
            force_guided=task.insertion_control == "force",
        ),
        "table_command": TableCommand(
            camera.theta0,
            period,
            offset,
            sweep_step=0.0 if scenario.policy.name == "static" else camera.step,
            first_direction=scenario.policy.first_direction,
        ),
    }
    model = cell_estimator_model(scenario) if fewest else None
    systems.update(loop_systems(scenario, period, offset, model, _cell_estimating_controller))
    for name, system in systems.items():
        builder.AddNamedSystem(name, system)
    measurement, arm_motion, table = systems["measurement"], systems["arm_motion"], systems["table_command"]
    builder.Connect(cell.sensor.label_image_output_port(), measurement.GetInputPort("label_image"))
    if camera.cell_image == "colour":  # the colour image, rendered in the rod's and the pipe's window
        if render_window:
            colour = add_windowed_camera(builder, cell).GetOutputPort("color_image")
        else:
            colour = cell.sensor.color_image_output_port()
        builder.Connect(colour, measurement.GetInputPort("colour_image"))
    builder.Connect(table.GetOutputPort("theta"), measurement.GetInputPort("theta"))
    extra_ports = connect_loop(
        builder,
        systems,
        measurement,
        table.GetOutputPort("theta"),
        [arm_motion.GetInputPort("move")],
        table.GetInputPort("camera_step"),
        estimator_logs=("estimate", "confident"),
    )
    if fewest:  # the estimating controller runs the stages
        stage = systems["controller"].GetOutputPort("stage")
    else:  # the measurement's rule switches the stage and sweeps the table
        stage = measurement.GetOutputPort("stage")
        builder.Connect(measurement.GetOutputPort("sweep"), table.GetInputPort("sweep"))
    builder.Connect(stage, arm_motion.GetInputPort("stage"))
    wrist = builder.AddNamedSystem(
        "wrist_sensor", WristForceSensor(plant, cell.rod_body, plant.GetJointByName("rod_weld"))
    )
    builder.Connect(plant.get_reaction_forces_output_port(), wrist.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_body_poses_output_port(), wrist.GetInputPort("body_poses"))
    systems["wrist_sensor"] = wrist
    arm_command = arm_motion.GetOutputPort("desired_state")
    if task.insertion_control == "force":
        force_rule = builder.AddNamedSystem(
            "force_guided_insertion",
            ForceGuidedInsertion(
                believed,
                arm_and_table_indices(cell)[0],
                task.compliance,
                task.max_force_n,
                task.insertion_depth,
                task.goal_offset_px / scenario.controller_parameters().k,
                plant.num_multibody_states(),
            ),
        )
        builder.Connect(wrist.GetOutputPort("contact_wrench"), force_rule.GetInputPort("contact_wrench"))
        builder.Connect(arm_motion.GetOutputPort("counters"), force_rule.GetInputPort("arm_counters"))
        builder.Connect(arm_command, force_rule.GetInputPort("vision_state"))
        builder.Connect(plant.get_state_output_port(), force_rule.GetInputPort("plant_state"))
        systems["force_guided_insertion"] = force_rule
        arm_command = force_rule.GetOutputPort("desired_state")
    builder.Connect(arm_command, plant.get_desired_state_input_port(cell.arm))
    builder.Connect(table.GetOutputPort("desired_state"), plant.get_desired_state_input_port(cell.table))
    builder.Connect(arm_motion.GetOutputPort("feedforward"), plant.get_actuation_input_port())
    robot_bodies = [plant.get_body(i) for i in plant.GetBodyIndices(cell.arm)]
    contact = builder.AddNamedSystem(
        "contact_monitor",
        ContactMonitor(
            [body.index() for body in robot_bodies],
            [g for body in robot_bodies for g in plant.GetCollisionGeometriesForBody(body)],
            CONTACT_SAMPLE_STEPS * task.plant.time_step,
            period,
            offset,
        ),
    )
    builder.Connect(plant.get_contact_results_output_port(), contact.GetInputPort("contact_results"))
    builder.Connect(wrist.GetOutputPort("contact_wrench"), contact.GetInputPort("contact_wrench"))
    systems["contact_monitor"] = contact
    loggers = add_loggers(
        builder,
        {
            "plant_state": plant.get_state_output_port(),
            "theta": table.GetOutputPort("theta"),
            "image_error": measurement.GetOutputPort("image_error"),
            "valid": measurement.GetOutputPort("valid"),
            "stage": stage,
            "move": systems["controller"].GetOutputPort("move"),
            "camera_step": systems["policy"].GetOutputPort("camera_step"),
            "desired_state": arm_motion.GetOutputPort("target"),
            "contact_force": contact.GetOutputPort("contact_force"),
            "wrist_force": contact.GetOutputPort("wrist_force"),
            "contact_wrench": wrist.GetOutputPort("contact_wrench"),
            **(
                {"compliance_phase": systems["force_guided_insertion"].GetOutputPort("phase")}
                if "force_guided_insertion" in systems
                else {}
            ),
            **extra_ports,
        },
    )
    # The wrist's reading at every plant step (the force figure; cell_rows keeps it in extras).
    wrist_trace = LogVectorOutput(wrist.GetOutputPort("contact_wrench"), builder, task.plant.time_step)
    wrist_trace.set_name("log_wrist_trace")
    contact_trace = LogVectorOutput(contact.GetOutputPort("contact_force"), builder, task.plant.time_step)
    contact_trace.set_name("log_contact_trace")
    phase_trace = None
    if "force_guided_insertion" in systems:
        phase_trace = LogVectorOutput(
            systems["force_guided_insertion"].GetOutputPort("phase"), builder, task.plant.time_step
        )
        phase_trace.set_name("log_phase_trace")
    if meshcat is not None:
        # Meshcat only: the LCM half of the visualisation goes to an in-memory bus. The
        # publishers hold a bare pointer to it: it is kept beside the diagram, in ``extras``.
        lcm = DrakeLcm("memq://")
        ApplyVisualizationConfig(task.visualization, builder, meshcat=meshcat, lcm=lcm)
        arrow = builder.AddNamedSystem(
            "wrist_force_arrow", WristForceArrow(meshcat, cell.rod_body, task.visualization.publish_period)
        )
        builder.Connect(wrist.GetOutputPort("contact_wrench"), arrow.GetInputPort("contact_wrench"))
        builder.Connect(plant.get_body_poses_output_port(), arrow.GetInputPort("body_poses"))
    diagram = builder.Build()
    diagram.set_name("rod_insertion_cell")
    check_start_free(scenario, cell, diagram)
    X_WB = plant.GetFrameByName("base", cell.arm).CalcPoseInWorld(plant.CreateDefaultContext())
    built = BuiltDiagram(
        diagram=diagram,
        systems=systems,
        loggers=loggers,
        cell=cell,
        sample_offset=offset,
        extras={
            "kinematics": kinematics,
            "q0": q0,
            "X_WB": X_WB,
            "visualization_lcm": lcm if meshcat is not None else None,
            "wrist_trace_logger": wrist_trace,
            "phase_trace_logger": phase_trace,
            "contact_trace_logger": contact_trace,
        },
    )
    built.done = CellStop(built, scenario)
    built.rows = lambda logs, context: cell_rows(built, scenario, logs, context)
    if meshcat is not None:
        built.initialized = lambda context: add_meshcat_markers(meshcat, built, scenario)
    return built


def _cell_estimating_controller(scenario, model, period, offset):
    """The cell's estimating controller: it runs the stages (:mod:`partial_servo.cell.estimating`)."""
    return CellEstimatingController(
        scenario.controller_parameters(), scenario.controller.lam_estimate, model, scenario.task, period, offset
    )


def meshcat_view(params):
    """Meshcat's camera for the cell: (p_W of the viewer's camera, p_W of its target), each (3,)
    [m], so that the arm (its base at ``params.base_position``), the pipe (its top at
    ``params.p_WT``) and the turntable's platter fill a browser window: the target is the middle
    of the box around them, the camera :data:`VIEW_DISTANCE` box diagonals away from it along
    :data:`VIEW_DIRECTION` (front right, above)."""
    base = np.asarray(params.base_position, float)
    table = table_position(params)
    arm = np.array([ARM_BASE_RADIUS, ARM_BASE_RADIUS, 0.0])
    platter = np.array([PLATTER_RADIUS, PLATTER_RADIUS, 0.0])
    low = np.minimum(base - arm, table - platter)
    high = np.maximum(base + arm + [0.0, 0.0, ARM_HEIGHT], table + platter)
    high[2] = max(high[2], params.p_WT[2])
    target = 0.5 * (low + high)
    direction = np.asarray(VIEW_DIRECTION) / np.linalg.norm(VIEW_DIRECTION)
    return target + VIEW_DISTANCE * np.linalg.norm(high - low) * direction, target


def add_meshcat_markers(meshcat, built, scenario):
    """The goal point and the camera's viewing frustum; the frustum hangs under the camera
    body's own Meshcat path, so the visualizer (and its recording) move it with the table. Sets
    Meshcat's camera to :func:`meshcat_view`."""
    task, camera = scenario.task, scenario.camera
    meshcat.SetCameraPose(*meshcat_view(built.cell.params))
    meshcat.SetObject("goal", Sphere(0.01), Rgba(1.0, 0.8, 0.0, 1.0))
    meshcat.SetTransform("goal", RigidTransform([0.0, 0.0, task.pipe_top_height]))
    depth = 0.45
    half_w, half_h = 0.5 * task.width / camera.f * depth, 0.5 * task.height / camera.f * depth
    corners = np.array(
        [[-half_w, -half_h, depth], [half_w, -half_h, depth], [half_w, half_h, depth], [-half_w, half_h, depth]]
    ).T
    starts = np.concatenate([np.zeros((3, 4)), corners], axis=1)
    ends = np.concatenate([corners, np.roll(corners, -1, axis=1)], axis=1)
    meshcat.SetLineSegments(f"{camera_body_path(built)}/frustum", starts, ends, 2.0, Rgba(0.1, 0.1, 0.1, 1.0))


def camera_body_path(built):
    """The Meshcat path of the camera body's frame under the illustration visualizer."""
    cell = built.cell
    inspector = cell.scene_graph.model_inspector()
    frame = cell.plant.GetBodyFrameIdOrThrow(cell.camera_body.index())
    return "/drake/illustration/" + inspector.GetName(frame).replace("::", "/")
