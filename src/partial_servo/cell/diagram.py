"""The robot-cell diagram (paper sec. 5): the station and its controller, alignment then
insertion.

Wiring::

    station (cell.station: plant, scene, camera on the turntable, wrist sensor, joint drivers)
        camera.rgb_image, arm.position_measured, table.position_measured, wrist.wrench
            --> controller (cell.controller: measurement, estimator, controller, policy, motion,
                force rule)
        arm.position, arm.velocity, arm.torque, table.position <-- controller
    station truth.contact_results, truth.contact_wrench --> ContactMonitor (every plant step)
    loggers: station truth.plant_state; the controller's signals (image_error, move, ...)

The controller reads the station's sensor ports only (:func:`sensor_wiring` lists what feeds
it; the simulation-only label measurement, ``camera.cell_image: label``, is the one input fed
by ground truth, ``truth.label_image``). The ground truth feeds the outcome and the loggers.

The run is the one pipeline's (:func:`partial_servo.pipeline.run`): loggers sample every camera
period (timing in :mod:`partial_servo.cell.systems`), a monitor stops the simulator once the
rod's end is ``task.insertion_depth`` deep or has jammed (:class:`CellStop`), and the depth, the
axis offset and the angle are computed afterwards from the logged plant state (:func:`cell_rows`).
"""

import numpy as np
from pydrake.geometry import Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from partial_servo.cell.arm_kinematics import ArmKinematics, JointLimitAvoidance
from partial_servo.cell.cell_models import control_plant
from partial_servo.cell.controller import LABEL_INPUT, SIGNAL_OUTPUTS, build_controller
from partial_servo.cell.force_sensing import ContactMonitor, WristForceArrow
from partial_servo.cell.model import CellGeometry, principal_point, table_position
from partial_servo.cell.outcome import CellStop, cell_rows
from partial_servo.cell.station import TRUTH_PREFIX, build_station
from partial_servo.diagrams.loop import BuiltDiagram, add_loggers
from partial_servo.maths.frames import camera_pose_in_world, points_in_camera_frame
from partial_servo.scenario import ScenarioError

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
    minimum-norm solve from the arm's home (``task.station.arm.home``); with the joint-limit
    avoidance, then the avoidance's solve from there (the same pose, the spare freedom moved
    away from the limits), so that the avoidance never makes a reachable start unreachable."""
    target = task.initial_pose()
    home = np.asarray(task.station.arm.home or np.zeros(kinematics.size), dtype=float)
    result = kinematics.solve(home, target, max_iterations=200, avoid=False)
    if not result.success:
        given = "task.station.arm.home" if task.station.arm.home else "task.station.arm.home (empty: all zeros)"
        raise ScenarioError(
            f"the start pose task.p0 = {list(task.p0)} is unreachable for the arm from its home {given} = "
            f"{[round(float(v), 4) for v in home]} ({result.reason}, residual {result.residual:.3g}): set the home "
            "to joints that hold the rod over the pipe, pointing down"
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
    Analytic pinhole projection of the true poses (the renderer's model: the cell's camera, its
    focal lengths and principal point)."""
    task, camera = scenario.task, scenario.camera
    params = CellGeometry.of(scenario)
    (cx, cy), fy = principal_point(params), params.focal_y
    tip_W, _ = kinematics.tip_and_axis_W(q0)
    points = {"the rod's lower end": tip_W, "the pipe's upper end": np.array([0.0, 0.0, task.pipe_top_height])}
    X_WC = camera_pose_in_world(camera.theta0, camera.r, camera.axis_offset, (0.0, 0.0, task.pipe_top_height))
    margin = VIEW_MARGIN
    for name, p_W in points.items():
        x, y, z = points_in_camera_frame(p_W[None, :], X_WC)[0]
        u, v = (camera.f * x / z + cx, fy * y / z + cy) if z > 0 else (np.nan, np.nan)
        if not (z > 0 and margin <= u <= task.width - margin and margin <= v <= task.height - margin):
            where = f"projects to ({u:.0f}, {v:.0f}) px" if z > 0 else "is behind the camera"
            raise ScenarioError(
                f"the start pose task.p0 = {list(task.p0)} is not in the camera's view from "
                f"camera.theta0 = {camera.theta0}: {name} {where}, outside the "
                f"{task.width}x{task.height} image less a {margin} px margin"
            )


def check_start_free(scenario, cell, start=None):
    """Refuse (ScenarioError) a start whose rod or arm already penetrates the pipe or the
    table: SceneGraph's point-pair penetration query at the plant's default positions (the arm
    at the start joints), or at ``start`` = (q0 (n,), theta0) where given, in contexts of the
    station's plant and its scene graph alone, fed the plant's geometry poses. (Not in a
    context of the whole diagram: that would clone the camera's renderer and allocate its
    images, about 16 ms a trial; docs/PERFORMANCE.md.)"""
    plant, scene_graph = cell.plant, cell.scene_graph
    plant_context = plant.CreateDefaultContext()
    if start is not None:
        q = plant.GetPositions(plant_context)
        q[cell.arm_position_indices()] = start[0]
        q[cell.table_position_index()] = start[1]
        plant.SetPositions(plant_context, q)
    scene_context = scene_graph.CreateDefaultContext()
    poses = plant.get_geometry_pose_output_port().Eval(plant_context)
    scene_graph.get_source_pose_port(plant.get_source_id()).FixValue(scene_context, poses)
    query = scene_graph.get_query_output_port().Eval(scene_context)
    inspector = query.inspector()
    robot = {plant.GetBodyFrameIdOrThrow(body.index()) for body in cell.models.robot_bodies}
    for pair in query.ComputePointPairPenetration():
        frames = {inspector.GetFrameId(pair.id_A), inspector.GetFrameId(pair.id_B)}
        if frames & robot:
            names = " and ".join(inspector.GetName(g) for g in (pair.id_A, pair.id_B))
            raise ScenarioError(
                f"the start pose task.p0 = {list(scenario.task.p0)} puts the arm inside another "
                f"body ({names} overlap by {1000 * pair.depth:.1f} mm)"
            )


def start_joints(scenario):
    """(q0, (plant, CellModels)): the arm's joints at the start (:func:`start_configuration`),
    solved on a plant of the cell's models alone before anything is built (a refused draw builds
    no station), the start's view checked (:func:`check_start_in_view`); and that plant, which
    the station uses as its reference (its mount and part checks, its default gains)."""
    plant, models = control_plant(scenario)
    kinematics = start_kinematics(scenario, plant, models)
    q0 = start_configuration(kinematics, scenario.task)
    check_start_in_view(scenario, kinematics, q0)
    return q0, (plant, models)


def start_kinematics(scenario, plant, models):
    """The :class:`ArmKinematics` the start is solved with: on the cell's models alone (``plant``,
    ``models``: :func:`partial_servo.cell.cell_models.control_plant`), the true task frame, the
    joint-limit avoidance where ``task.joint_limits.avoid``."""
    limits = scenario.task.joint_limits
    avoidance = JointLimitAvoidance(limits.activation, limits.gain) if limits.avoid else None
    return ArmKinematics(plant, models, (0.0, 0.0, scenario.task.pipe_top_height), avoidance=avoidance)


def sensor_wiring(diagram, station, controller):
    """What feeds the controller in a built cell diagram: [(controller input name, source
    system name, source output name)], from Drake's ``connection_map`` of ``diagram`` (the
    controller must read the station's sensor ports only: ``tests/test_station.py``)."""
    wiring = []
    for (sink, sink_port), (source, source_port) in diagram.connection_map().items():
        if sink is controller:
            wiring.append(
                (
                    controller.get_input_port(sink_port).get_name(),
                    source.get_name(),
                    source.get_output_port(source_port).get_name(),
                )
            )
    return sorted(wiring)


def truth_fed(wiring, allowed=((LABEL_INPUT, "truth.label_image"),)):
    """The entries of :func:`sensor_wiring` through which ground truth reaches the controller
    (a ``truth.*`` port), less the ``allowed`` (input, truth port) pairs: the simulation-only
    label-image measurement."""
    return [entry for entry in wiring if entry[2].startswith(TRUTH_PREFIX) and (entry[0], entry[2]) not in allowed]


def connect_by_name(builder, source, sink):
    """Connect each input port of ``sink`` to the output port of ``source`` of the same name
    (the station's and the controller's ports share their names); returns the names."""
    names = []
    for index in range(sink.num_input_ports()):
        port = sink.get_input_port(index)
        name = port.get_name()
        if name == LABEL_INPUT:  # the simulation-only label measurement (see truth_fed)
            builder.Connect(source.GetOutputPort("truth.label_image"), port)
        else:
            builder.Connect(source.GetOutputPort(name), port)
        names.append(name)
    return names


def build_cell_diagram(scenario, meshcat=None, render_window=True):
    """Build the cell's closed loop for an InsertionCell scenario: the station
    (:func:`partial_servo.cell.station.build_station`) and its controller
    (:func:`partial_servo.cell.controller.build_controller`), wired by port name.

    Args:
        scenario: a validated :class:`partial_servo.scenario.Scenario` with an InsertionCell.
        meshcat: a ``Meshcat`` to visualise in (``task.visualization``, Drake's
            VisualizationConfig), or None.
        render_window: the colour image is rendered only in the window of the rod and the pipe
            (:mod:`partial_servo.cell.render_window`); False renders it whole (the
            RgbdSensor's ``color_image``).

    Returns:
        :class:`partial_servo.diagrams.loop.BuiltDiagram` with ``cell`` (the station's
        handles), ``systems`` (the controller's systems by name, and ``station``, ``controller``:
        the two diagrams), the loggers of :func:`cell_rows`, and ``extras``: ``kinematics`` (the
        true rod kinematics on the station's plant), ``q0`` (the start joints), ``X_WB`` (the
        arm's base), the controller's handles (``controller``).
    """
    q0, reference = start_joints(scenario)
    builder = DiagramBuilder()
    station_diagram, cell = build_station(
        scenario, q0, meshcat=meshcat, render_window=render_window, reference=reference
    )
    labels = (cell.rod_label(), cell.pipe_label())
    controller_diagram, controller = build_controller(scenario, labels=labels, over_lcm=False, model=reference)
    station = builder.AddNamedSystem("station", station_diagram)
    control = builder.AddNamedSystem("controller", controller_diagram)
    connect_by_name(builder, station, control)
    connect_by_name(builder, control, station)
    kinematics = ArmKinematics(cell.plant, cell.models, cell.params.p_WT)
    station_loggers, traces = add_station_observers(builder, scenario, station, cell, kinematics, meshcat)
    controller_loggers, phase_trace = add_controller_loggers(builder, scenario, control)
    diagram = builder.Build()
    diagram.set_name("rod_insertion_cell")
    check_start_free(scenario, cell)
    systems = {
        **controller.systems,
        "station": station,
        "controller": control,
        "contact_monitor": traces.pop("contact"),
    }
    return cell_built(
        scenario,
        diagram,
        systems,
        {**station_loggers, **controller_loggers},
        cell,
        kinematics,
        q0,
        controller,
        {**traces, "phase_trace_logger": phase_trace},
        meshcat,
    )


def cell_built(scenario, diagram, systems, loggers, cell, kinematics, q0, controller, traces, meshcat):
    """The cell's :class:`BuiltDiagram` (for the two Diagrams of the LCM seam, ``diagram`` is the
    station's, and the rows read a tuple of the two root contexts:
    :func:`partial_servo.cell.outcome.context_of`), with the outcome's hooks (:class:`CellStop`,
    :func:`cell_rows`) and the Meshcat markers."""
    # A copy: the pose a body returns keeps the body, its plant and the diagram alive.
    X_WB = RigidTransform(cell.models.base_body.EvalPoseInWorld(cell.plant.CreateDefaultContext()))
    built = BuiltDiagram(
        diagram=diagram,
        systems=systems,
        loggers=loggers,
        cell=cell,
        sample_offset=0.5 * scenario.task.plant.time_step,
        extras={
            "kinematics": kinematics,
            "q0": q0,
            "X_WB": X_WB,
            "controller": controller,
            "visualization_lcm": getattr(cell, "visualization_lcm", None),
            **traces,
        },
    )
    built.done = CellStop(built, scenario)
    built.rows = lambda logs, context: cell_rows(built, scenario, logs, context)
    built.restart = cell.fresh_renderer  # every run renders with an engine of its own
    if meshcat is not None:
        built.initialized = lambda context: add_meshcat_markers(meshcat, built, scenario)
    return built


def add_station_observers(builder, scenario, station, cell, kinematics, meshcat=None):
    """The station's side of the cell's observers in ``builder``: the contact monitor (every
    plant step), the loggers of the ground truth (plant state, contact and wrist forces) and the
    wrist's arrow in Meshcat. Returns ({name: logger}, {"contact": the monitor,
    "wrist_trace_logger", "contact_trace_logger", "net_trace_logger": the per-plant-step traces})."""
    task, plant = scenario.task, cell.plant
    period, offset = scenario.camera.period, 0.5 * task.plant.time_step
    contact = builder.AddNamedSystem(
        "contact_monitor",
        ContactMonitor(
            [body.index() for body in cell.models.robot_bodies],
            [g for body in cell.models.robot_bodies for g in plant.GetCollisionGeometriesForBody(body)],
            CONTACT_SAMPLE_STEPS * task.plant.time_step,
            period,
            offset,
        ),
    )
    builder.Connect(station.GetOutputPort("truth.contact_results"), contact.GetInputPort("contact_results"))
    truth_wrench = station.GetOutputPort("truth.contact_wrench")  # read at every plant step
    builder.Connect(truth_wrench, contact.GetInputPort("contact_wrench"))
    loggers = add_loggers(
        builder,
        {
            "plant_state": station.GetOutputPort("truth.plant_state"),
            "contact_force": contact.GetOutputPort("contact_force"),
            "wrist_force": contact.GetOutputPort("wrist_force"),
            "net_contact_force": contact.GetOutputPort("net_contact_force"),
            "contact_wrench": truth_wrench,
        },
    )
    # The wrist's reading at every plant step (the force figure; cell_rows keeps it in extras).
    wrist_trace = LogVectorOutput(truth_wrench, builder, task.plant.time_step)
    wrist_trace.set_name("log_wrist_trace")
    contact_trace = LogVectorOutput(contact.GetOutputPort("contact_force"), builder, task.plant.time_step)
    contact_trace.set_name("log_contact_trace")
    net_trace = LogVectorOutput(contact.GetOutputPort("net_contact_force"), builder, task.plant.time_step)
    net_trace.set_name("log_net_contact_trace")
    if meshcat is not None:
        arrow = builder.AddNamedSystem(
            "wrist_force_arrow",
            WristForceArrow(meshcat, cell.rod_body, kinematics.tip_R, task.visualization.publish_period),
        )
        builder.Connect(truth_wrench, arrow.GetInputPort("contact_wrench"))
        builder.Connect(station.GetOutputPort("truth.body_poses"), arrow.GetInputPort("body_poses"))
    traces = {"wrist_trace_logger": wrist_trace, "contact_trace_logger": contact_trace, "net_trace_logger": net_trace}
    return loggers, {"contact": contact, **traces}


def add_controller_loggers(builder, scenario, control):
    """The controller's loggers in ``builder`` (its commands and signals, sampled at the looks)
    and the force rule's phase at every plant step (None without one): ({name: logger}, trace)."""
    signals = {name: control.GetOutputPort(name) for name in SIGNAL_OUTPUTS if name not in ("renders", "arm_counters")}
    optional = [name for name in ("estimate", "confident", "law", "compliance_phase") if control.HasOutputPort(name)]
    loggers = add_loggers(
        builder,
        {
            "theta": control.GetOutputPort("table.position"),
            "image_error": signals["image_error"],
            "valid": signals["valid"],
            "stage": signals["stage"],
            "move": signals["move"],
            "camera_step": signals["camera_step"],
            "desired_state": signals["arm_target"],
            **{name: control.GetOutputPort(name) for name in optional},
        },
    )
    phase_trace = None
    if control.HasOutputPort("compliance_phase"):
        phase_trace = LogVectorOutput(control.GetOutputPort("compliance_phase"), builder, scenario.task.plant.time_step)
        phase_trace.set_name("log_phase_trace")
    return loggers, phase_trace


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
