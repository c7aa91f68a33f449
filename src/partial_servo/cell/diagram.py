"""The robot-cell diagram (paper sec. 5): alignment, then insertion.

Wiring::

    MultibodyPlant + SceneGraph (arm6, turntable, pipe; contact, Meshcat)
    plant.state --> the camera's copy of the cell + its SceneGraph --> RgbdSensor (on the turntable)
    RgbdSensor.color_image (or label_image: camera.cell_image) --> CrossingPointMeasurement (camera rate)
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

import logging
import math

import numpy as np
from pydrake.geometry import Rgba, Sphere
from pydrake.lcm import DrakeLcm
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder
from pydrake.visualization import ApplyVisualizationConfig

from partial_servo.cell.arm_kinematics import ArmKinematics
from partial_servo.cell.crossing_points import INSERTION
from partial_servo.cell.estimating import CellEstimatingController, cell_estimator_model
from partial_servo.cell.model import ARM_JOINTS, build_cell, principal_point, table_position
from partial_servo.cell.systems import (
    ArmCounters,
    ArmMotion,
    ContactMonitor,
    CrossingPointMeasurement,
    CrossingPointParameters,
    TableCommand,
)
from partial_servo.diagrams.loop import BuiltDiagram, add_loggers, connect_loop, loop_systems
from partial_servo.maths.frames import R_WT, camera_pose_in_world, points_in_camera_frame
from partial_servo.scenario import ScenarioError

_logger = logging.getLogger(__name__)

# The arm's configuration from which the start pose is solved (rod pointing down over the pipe).
NOMINAL_ARM = np.array([0.0, -0.4, 0.5, 0.0, 1.9, 0.0])
# A start is refused unless the rod's end and the pipe's top project this far inside the image [px].
VIEW_MARGIN = 10
# Inserted: the rod's end at the depth and the rod's axis within the clearance of the pipe's,
# plus this [m] (the bore is a 16-gon: its corners are 0.14 mm further out; contact compliance).
BORE_TOLERANCE = 0.0003
# Meshcat's view of the cell (meshcat_view): the sizes of the models [m] (models/turntable.urdf,
# models/arm6.urdf: the base's radius, the shoulder's height plus the upper arm's half width),
# the direction from the target to the viewer's camera and its distance in box diagonals.
PLATTER_RADIUS = 0.42
ARM_BASE_RADIUS = 0.09
ARM_HEIGHT = 0.5
VIEW_DIRECTION = (0.3, -1.0, 0.5)
VIEW_DISTANCE = 0.65
# An image is taken settled when every arm and table joint is this close to its command [rad].
SETTLED = 1e-3
# Jammed: in the insertion stage, JAM_LOOKS consecutive looks whose moves each pressed the robot
# with more than task.jam_force_n and together took the rod's end less than JAM_PROGRESS deeper.
JAM_LOOKS = 4
JAM_PROGRESS = 0.0005  # [m]
# The contact monitor reads the plant's contact results every this many plant steps (every one:
# a graze or an impact peak between readings would be missed; see bench/bench_insertion.py).
CONTACT_SAMPLE_STEPS = 1


def start_configuration(kinematics, task):
    """Arm joints that put the rod at the start pose task.p0 (relative to the pipe top)."""
    result = kinematics.solve(NOMINAL_ARM, task.initial_pose(), max_iterations=200)
    if not result.success:
        raise ScenarioError(
            f"the start pose task.p0 = {list(task.p0)} is unreachable for the arm "
            f"({result.reason}, residual {result.residual:.3g})"
        )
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


def build_cell_diagram(scenario, meshcat=None):
    """Build the cell's closed loop for an InsertionCell scenario.

    Args:
        scenario: a validated :class:`partial_servo.scenario.Scenario` with an InsertionCell.
        meshcat: a ``Meshcat`` to visualise in (``task.visualization``, Drake's
            VisualizationConfig), or None.

    Returns:
        :class:`partial_servo.diagrams.kinematic.BuiltDiagram` with ``cell`` (the plant and
        sensor handles), the loggers of :func:`cell_rows`, and ``extras``: ``kinematics``
        (the true rod kinematics), ``q0`` (the start joints), ``X_WB`` (the arm's base).
    """
    task, camera = scenario.task, scenario.camera
    period, offset = camera.period, 0.5 * task.plant.time_step
    builder = DiagramBuilder()
    cell = build_cell(builder, scenario)
    plant, params = cell.plant, cell.params
    yaw_error = math.atan2(scenario.calibration.base_to_table_error, task.base_distance)
    kinematics = ArmKinematics(plant, cell.arm, params.p_WT)
    believed = ArmKinematics(plant, cell.arm, params.p_WT, yaw_error=yaw_error)
    q0 = start_configuration(kinematics, task)
    check_start_in_view(scenario, kinematics, q0)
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
        "arm_motion": ArmMotion(believed, q0, period, offset, task.push_along_rod, scenario.robot, camera.seed),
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
    builder.Connect(cell.sensor.color_image_output_port(), measurement.GetInputPort("colour_image"))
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
    builder.Connect(arm_motion.GetOutputPort("desired_state"), plant.get_desired_state_input_port(cell.arm))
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
    builder.Connect(plant.get_contact_results_output_port(), contact.get_input_port(0))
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
            **extra_ports,
        },
    )
    if meshcat is not None:
        # Meshcat only: the LCM half of the visualisation goes to an in-memory bus. The
        # publishers hold a bare pointer to it: it is kept beside the diagram, in ``extras``.
        lcm = DrakeLcm("memq://")
        ApplyVisualizationConfig(task.visualization, builder, meshcat=meshcat, lcm=lcm)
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


def pipe_axis_W(task):
    """The pipe's upward unit axis in W."""
    d_T = np.array([task.alpha_d, 1.0, task.beta_d])
    return R_WT @ (d_T / np.linalg.norm(d_T))


def insertion_goal_W(task):
    """The insertion's goal in W [m]: the point on the pipe's axis ``task.insertion_depth`` below
    its upper end (where the rod's end stops the run, :func:`inserted_rows`)."""
    return np.array([0.0, 0.0, task.pipe_top_height]) - task.insertion_depth * pipe_axis_W(task)


def insertion_geometry(task, tip_W, axis_W):
    """(depth of the rod's end below the pipe top along the pipe axis [m], largest distance of
    the rod's axis from the pipe's axis over the part inside [m], rod-pipe angle [deg])."""
    top = np.array([0.0, 0.0, task.pipe_top_height])
    a = pipe_axis_W(task)
    depth = float(-(tip_W - top) @ a)
    rod_up = -axis_W
    angle = math.degrees(math.acos(np.clip(rod_up @ a, -1.0, 1.0)))

    def off_axis(point):
        v = point - top
        return float(np.linalg.norm(v - (v @ a) * a))

    offset = 0.0
    if depth > 0.0:
        # The rod's axis where it crosses the pipe top's plane, and at its end.
        s = depth / max(rod_up @ a, 1e-9)
        offset = max(off_axis(tip_W), off_axis(tip_W + s * rod_up))
    return depth, offset, angle


def _arm_and_table_indices(cell):
    plant = cell.plant
    arm = np.array([plant.GetJointByName(name, cell.arm).position_start() for name in ARM_JOINTS])
    return arm, plant.GetJointByName("table_joint", cell.table).position_start()


def jammed_rows(depth, force, stage, jam_force):
    """Rows j at which the rod has jammed: the last :data:`JAM_LOOKS` moves (rows j - JAM_LOOKS
    + 1 .. j) were all in the insertion stage and each pressed the robot with more than
    ``jam_force`` [N] (the window's largest contact force), and together took the rod's end
    less than :data:`JAM_PROGRESS` deeper (depth[j] - depth[j - JAM_LOOKS]). Arrays (n,)."""
    depth, force, stage = np.asarray(depth, float), np.asarray(force, float), np.asarray(stage)
    rows = np.zeros(depth.size, dtype=bool)
    for j in range(JAM_LOOKS, depth.size):
        window = slice(j - JAM_LOOKS + 1, j + 1)
        rows[j] = bool(
            np.all(stage[window] == INSERTION)
            and np.all(force[window] > jam_force)
            and depth[j] - depth[j - JAM_LOOKS] < JAM_PROGRESS
        )
    return rows


def inserted_rows(task, depth, axis_offset):
    """Rows at which the rod is inserted: its end ``task.insertion_depth`` deep along the pipe's
    axis and its axis within the clearance (+ :data:`BORE_TOLERANCE`) of the pipe's over the
    part below the top, i.e. in the bore, not beside the pipe. Arrays (n,) [m]."""
    return (np.asarray(depth) >= task.insertion_depth) & (np.asarray(axis_offset) <= task.clearance + BORE_TOLERANCE)


class CellStop:
    """The monitor's rule for the cell (``built.done``): the sample's rod end is
    ``task.insertion_depth`` deep, or the rod has jammed (:func:`jammed_rows` on the samples so
    far). Called once per sample, in order."""

    def __init__(self, built, scenario):
        self.built, self.task = built, scenario.task
        self.arm = _arm_and_table_indices(built.cell)[0]
        self.depth, self.force, self.stage = [], [], []

    def __call__(self, sample):
        tip_W, axis_W = self.built.extras["kinematics"].tip_and_axis_W(sample["plant_state"][self.arm])
        depth = insertion_geometry(self.task, tip_W, axis_W)[0]
        self.depth.append(depth)
        self.force.append(sample["contact_force"][0])
        self.stage.append(sample["stage"][0])
        if depth >= self.task.insertion_depth:
            return True
        if len(self.depth) <= JAM_LOOKS:
            return False
        recent = slice(-JAM_LOOKS - 1, None)
        return bool(jammed_rows(self.depth[recent], self.force[recent], self.stage[recent], self.task.jam_force_n)[-1])


def cell_rows(built, scenario, logs, root_context):
    """The record's rows from the logs: the true rod pose and its errors from the logged plant
    state (with the true kinematics), and the cell's own columns and summary entries.

    Returns:
        (rows: pose (n, 5), theta (n, 1), image_error, valid (n, 1), move, camera_step; extra:
        stage, q_arm, table_angle, tip_W, tip_B, depth, axis_offset, angle_deg; summary dict).
    """
    task, cell = scenario.task, built.cell
    kinematics = built.extras["kinematics"]
    arm, table = _arm_and_table_indices(cell)
    positions = logs["plant_state"][:, : cell.plant.num_positions()]
    q_arm = positions[:, arm]
    geometry = []
    for q in q_arm:
        tip_W, axis_W = kinematics.tip_and_axis_W(q)
        geometry.append((tip_W, *insertion_geometry(task, tip_W, axis_W)))
    tip_W = np.array([g[0] for g in geometry])
    depth, axis_offset, angle_deg = (np.array([g[i] for g in geometry]) for i in (1, 2, 3))
    stage = logs["stage"][:, 0].astype(int)
    force = logs["contact_force"][:, 0]
    # Settling at the images: the rod's end against where the commanded joints put it.
    target_tip_W = np.array([kinematics.tip_and_axis_W(q)[0] for q in logs["desired_state"][:, :6]])
    X_BW = built.extras["X_WB"].inverse()
    rows = {
        "pose": np.array([kinematics.task(q) for q in q_arm]),
        "theta": logs["theta"][:, :1],
        "image_error": logs["image_error"],
        "valid": logs["valid"] > 0.5,
        "move": logs["move"],
        "camera_step": logs["camera_step"][:, 0],
    }
    extra = {
        "stage": stage,
        "q_arm": q_arm,
        "table_angle": positions[:, table],
        "tip_W": tip_W,
        "tip_B": np.array([X_BW @ p for p in tip_W]),
        "depth": depth,
        "axis_offset": axis_offset,
        "angle_deg": angle_deg,
        "contact_force_n": force,
    }
    if "estimate" in logs:  # the fewest-looks loop's estimate (P from the pipe's top) and law
        labels = task.maths.pose_labels
        extra.update({f"Phat_{label}": logs["estimate"][:, i] for i, label in enumerate(labels)})
        extra["confident"] = logs["confident"][:, 0] > 0.5
        extra["law"] = logs["law"][:, 0].astype(int)
    arm_motion, measurement = built.systems["arm_motion"], built.systems["measurement"]
    counters = ArmCounters(arm_motion.GetOutputPort("counters").Eval(arm_motion.GetMyContextFromRoot(root_context)))
    renders = measurement.GetOutputPort("renders").Eval(measurement.GetMyContextFromRoot(root_context))[0]
    at_depth = depth >= task.insertion_depth
    reached = inserted_rows(task, depth, axis_offset)
    jammed = jammed_rows(depth, force, stage, task.jam_force_n) & ~np.logical_or.accumulate(at_depth)
    # Inserted only if it got there inside the bore and before any jam.
    before_jam = ~np.logical_or.accumulate(jammed)
    inserted = bool(np.any(reached & before_jam))
    converged = inserted and float(angle_deg[-1]) < scenario.stop.angle_tolerance_deg
    starts = np.flatnonzero(stage == INSERTION)
    inside = depth > 0.0
    touched = np.flatnonzero(force > 0.0)
    summary = {
        "converged": converged,
        "inserted": inserted,
        "jammed": bool(np.any(jammed)),
        "first_contact_step": int(touched[0]) if touched.size else None,
        "max_contact_force_n": float(logs["contact_force"][-1, 2]),
        "contact_steps": int(touched.size),
        "insertion_step": int(starts[0]) if starts.size else None,
        "final_angle_error_deg": float(angle_deg[-1]),
        # The run's goal is the insertion: the rod's end task.insertion_depth down the pipe's axis.
        "final_position_error_m": float(np.linalg.norm(tip_W[-1] - insertion_goal_W(task))),
        "final_pipe_top_distance_m": float(np.linalg.norm(tip_W[-1] - np.array([0.0, 0.0, task.pipe_top_height]))),
        "max_axis_offset_mm": 1000.0 * float(np.max(axis_offset[inside], initial=0.0)),
        "clearance_mm": 1000.0 * task.clearance,
        "insertion_depth_mm": 1000.0 * float(depth[-1]),
        "renders": int(renders),
        "max_settling_error_rad": float(np.max(np.abs(q_arm - logs["desired_state"][:, :6]))),
        "max_settling_error_mm": 1000.0 * float(np.max(np.linalg.norm(tip_W - target_tip_W, axis=1))),
        "max_table_settling_error_rad": float(np.max(np.abs(positions[:, table] - logs["theta"][:, 0]))),
        "unsettled_images": int(
            np.sum(
                (np.max(np.abs(q_arm - logs["desired_state"][:, :6]), axis=1) > SETTLED)
                | (np.abs(positions[:, table] - logs["theta"][:, 0]) > SETTLED)
            )
        ),
        "ik_failures": int(counters.ik_failures),
        "joint_limit_failures": int(counters.joint_limit_failures),
    }
    if summary["unsettled_images"]:
        _logger.warning(
            "%d images were taken before the arm and the table had settled (a joint more than %g rad "
            "from its command): lengthen camera.period",
            summary["unsettled_images"],
            SETTLED,
        )
    return rows, extra, summary, at_depth | jammed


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
