"""The robot-cell diagram (seed sec. 5) and its run: alignment, then insertion.

Wiring::

    MultibodyPlant + SceneGraph (arm6, turntable, pipe) --> RgbdSensor (on the turntable)
    RgbdSensor.label_image --> CrossingPointMeasurement (camera rate)
    measurement E, valid --> JacobianController (believed r, f), CameraPolicy (time sharing)
    TableCommand.theta -----> JacobianController, CameraPolicy
    JacobianController.move -> ArmMotion (task-space IK), CameraPolicy
    CameraPolicy.camera_step -> TableCommand
    ArmMotion.desired_state, TableCommand.desired_state -> the plant's implicit PD

The controller and the camera policy are the very systems of the kinematic diagrams.
The run advances the simulator one look-and-move period at a time (a Python loop at the camera
rate) and records, just after each image, the true state, E, the move and the camera step; it
stops at the configured insertion depth (checked on the true state) or after max_steps.
"""

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from tqdm import tqdm

from partial_servo.arm_kinematics import ArmKinematics
from partial_servo.camera_policies import PolicyParameters
from partial_servo.crossing_points import INSERTION
from partial_servo.frames import R_WT
from partial_servo.kinematic_diagram import connect_controller_and_policy
from partial_servo.robot_cell import (ARM_JOINTS, ROD_RADIUS, CellParameters, build_cell,
                                      principal_point)
from partial_servo.scenario import ScenarioError
from partial_servo.systems import CameraPolicy, JacobianController
from partial_servo.systems.cell_systems import (ArmMotion, CrossingPointMeasurement,
                                                CrossingPointParameters, TableCommand)
from partial_servo.systems.jacobian_controller import ControllerParameters

_logger = logging.getLogger(__name__)

# The arm's configuration from which the start pose is solved (rod pointing down over the pipe).
NOMINAL_ARM = np.array([0.0, -0.4, 0.5, 0.0, 1.9, 0.0])


def cell_parameters(scenario):
    return CellParameters(r=scenario.r, p_WT=(0.0, 0.0, scenario.pipe_top_height),
                          base_position=(-scenario.base_distance, 0.0, 0.0),
                          alpha_d=scenario.alpha_d, beta_d=scenario.beta_d,
                          pipe_length=scenario.pipe_length, bore_radius=scenario.bore_radius,
                          outer_radius=scenario.outer_radius, width=scenario.width,
                          height=scenario.height, f=scenario.f, time_step=scenario.plant_time_step)


@dataclass
class CellDiagram:
    diagram: object
    cell: object
    systems: dict
    kinematics_true: ArmKinematics
    q0: np.ndarray
    offset: float


def start_configuration(kinematics, scenario):
    """Arm joints that put the rod at the start pose p0 (relative to the pipe top)."""
    goal = np.array([0.0, 0.0, 0.0, scenario.alpha_d, scenario.beta_d])
    result = kinematics.solve(NOMINAL_ARM, goal + np.asarray(scenario.p0), max_iterations=200)
    if not result.success:
        raise ScenarioError(f"the start pose p0 = {list(scenario.p0)} is unreachable for the arm "
                            f"({result.reason}, residual {result.residual:.3g})")
    return result.q


def build_cell_diagram(scenario, meshcat=None):
    """Build the cell's closed loop for an :class:`InsertionScenario`."""
    params = cell_parameters(scenario)
    builder = DiagramBuilder()
    cell = build_cell(builder, params)
    plant = cell.plant
    offset = 0.5 * scenario.plant_time_step
    yaw_error = math.atan2(scenario.calibration.base_to_table_error, scenario.base_distance)
    kinematics_true = ArmKinematics(plant, cell.arm, params.p_WT)
    believed = ArmKinematics(plant, cell.arm, params.p_WT, yaw_error=yaw_error)
    q0 = start_configuration(kinematics_true, scenario)

    measurement = CrossingPointMeasurement(CrossingPointParameters(
        rod_label=cell.rod_label(), pipe_label=cell.pipe_label(), center=principal_point(params),
        focal=params.f, spacing=scenario.line_spacing, goal_offset=scenario.goal_offset_px,
        aligned_px=scenario.aligned_px, aligned_slope=scenario.aligned_slope,
        aligned_steps=scenario.aligned_steps, aligned_span=scenario.aligned_span, period=scenario.period))
    r_hat = scenario.r * (1.0 + scenario.calibration.r_error)
    f_hat = scenario.f * (1.0 + scenario.calibration.f_error)
    controller = JacobianController(ControllerParameters(task="rod_3d", lam=scenario.lam, r=r_hat, f=f_hat,
                                                         rank_tolerance=scenario.rank_tolerance))
    policy = CameraPolicy(PolicyParameters(
        name=scenario.policy, camera_step=scenario.camera_step, first_direction=scenario.first_direction,
        switch_period=scenario.switch_period, first_subtask=("endpoint", "slope").index(scenario.first_subtask),
        k=f_hat / r_hat), "rod_3d", scenario.period, offset)
    arm_motion = ArmMotion(believed, q0, scenario.period, offset, scenario.push_along_rod)
    table = TableCommand(scenario.theta0, scenario.period, offset)
    systems = {"measurement": measurement, "controller": controller, "policy": policy,
               "arm_motion": arm_motion, "table_command": table}
    for name, system in systems.items():
        system.set_name(name)
        builder.AddSystem(system)

    builder.Connect(cell.sensor.label_image_output_port(), measurement.GetInputPort("label_image"))
    builder.Connect(table.GetOutputPort("theta"), measurement.GetInputPort("theta"))
    connect_controller_and_policy(builder, measurement, table.GetOutputPort("theta"), controller, policy,
                                  arm_motion.GetInputPort("move"), table.GetInputPort("camera_step"))
    builder.Connect(measurement.GetOutputPort("stage"), arm_motion.GetInputPort("stage"))
    builder.Connect(arm_motion.GetOutputPort("desired_state"), plant.get_desired_state_input_port(cell.arm))
    builder.Connect(table.GetOutputPort("desired_state"), plant.get_desired_state_input_port(cell.table))
    zero = builder.AddNamedSystem("zero_actuation", ConstantVectorSource(np.zeros(plant.num_actuators())))
    builder.Connect(zero.get_output_port(0), plant.get_actuation_input_port())
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer
        MeshcatVisualizer.AddToBuilder(builder, cell.scene_graph, meshcat)
    diagram = builder.Build()
    diagram.set_name("rod_insertion_cell")
    return CellDiagram(diagram=diagram, cell=cell, systems=systems, kinematics_true=kinematics_true,
                       q0=q0, offset=offset)


def pipe_axis_W(scenario):
    d_T = np.array([scenario.alpha_d, 1.0, scenario.beta_d])
    return R_WT @ (d_T / np.linalg.norm(d_T))


def insertion_geometry(scenario, tip_W, axis_W):
    """(depth of the rod's end below the pipe top along the pipe axis [m], largest distance of
    the rod's axis from the pipe's axis over the part inside [m], rod-pipe angle [deg])."""
    top = np.array([0.0, 0.0, scenario.pipe_top_height])
    a = pipe_axis_W(scenario)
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


@dataclass
class InsertionRecord:
    scenario: object
    step: np.ndarray
    theta: np.ndarray
    image_error: np.ndarray
    valid: np.ndarray
    stage: np.ndarray
    move: np.ndarray
    camera_step: np.ndarray
    q_arm: np.ndarray
    table_angle: np.ndarray
    tip_W: np.ndarray
    tip_B: np.ndarray
    pose_error: np.ndarray
    depth: np.ndarray
    axis_offset: np.ndarray
    angle_deg: np.ndarray
    summary: dict


def run_insertion(scenario, meshcat=None, record_html=None, progress=True, realtime=False):
    """Simulate the cell; returns (:class:`InsertionRecord`, :class:`CellDiagram`); the
    record's ``summary`` is summary.json. ``realtime`` paces the simulation for live viewing."""
    start_wall = time.perf_counter()
    built = build_cell_diagram(scenario, meshcat)
    diagram, cell = built.diagram, built.cell
    plant = cell.plant
    simulator = Simulator(diagram)
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q = plant.GetPositions(plant_context)
    arm_joints = [plant.GetJointByName(name, cell.arm) for name in ARM_JOINTS]
    arm_index = np.array([j.position_start() for j in arm_joints])
    table_index = plant.GetJointByName("table_joint", cell.table).position_start()
    q[arm_index] = built.q0
    q[table_index] = scenario.theta0
    plant.SetPositions(plant_context, q)
    if meshcat is not None and record_html:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    _add_meshcat_markers(meshcat, scenario, cell.params)

    measurement, controller, policy = (built.systems[k] for k in ("measurement", "controller", "policy"))
    arm_motion, table = built.systems["arm_motion"], built.systems["table_command"]
    contexts = {name: system.GetMyContextFromRoot(context) for name, system in built.systems.items()}
    X_WB = plant.GetFrameByName("base", cell.arm).CalcPoseInWorld(plant_context)
    rows = {key: [] for key in ("theta", "image_error", "valid", "stage", "move", "camera_step", "q_arm",
                                "table_angle", "tip_W", "tip_B", "pose_error", "depth", "axis_offset", "angle_deg")}
    simulator.Initialize()
    inserted, insertion_step, max_offset_inside = False, None, 0.0
    max_settling_error = 0.0
    steps = 0
    sim_start = time.perf_counter()
    bar = tqdm(range(scenario.max_steps), desc="look-and-move", disable=not progress)
    for j in bar:
        simulator.AdvanceTo(j * scenario.period + 0.5 * built.offset)
        x = contexts["measurement"].get_discrete_state_vector().value()
        stage = int(x[4])
        q_now = plant.GetPositions(plant_context)
        # The arm should have reached the previous step's target before this image.
        desired = contexts["arm_motion"].get_discrete_state(0).value()[:6]
        max_settling_error = max(max_settling_error, float(np.max(np.abs(q_now[arm_index] - desired))))
        tip_W, axis_W = built.kinematics_true.tip_and_axis_W(q_now[arm_index])
        depth, offset, angle = insertion_geometry(scenario, tip_W, axis_W)
        true_task = built.kinematics_true.task(q_now[arm_index])
        move = controller.GetOutputPort("move").Eval(contexts["controller"])
        rows["theta"].append(table.GetOutputPort("theta").Eval(contexts["table_command"])[0])
        rows["image_error"].append(np.array(x[:3]))
        rows["valid"].append(x[3] > 0.5)
        rows["stage"].append(stage)
        rows["move"].append(np.array(move))
        rows["camera_step"].append(policy.GetOutputPort("camera_step").Eval(contexts["policy"])[0])
        rows["q_arm"].append(q_now[arm_index])
        rows["table_angle"].append(q_now[table_index])
        rows["tip_W"].append(tip_W)
        rows["tip_B"].append(X_WB.inverse() @ tip_W)
        rows["pose_error"].append(true_task - np.array([0, 0, 0, scenario.alpha_d, scenario.beta_d]))
        rows["depth"].append(depth)
        rows["axis_offset"].append(offset)
        rows["angle_deg"].append(angle)
        if meshcat is not None:
            _update_frustum(meshcat, plant, plant_context, cell, context.get_time() if record_html else None)
        if stage == INSERTION and insertion_step is None:
            insertion_step = j
        if depth > 0.0:
            max_offset_inside = max(max_offset_inside, offset)
        steps = j
        bar.set_postfix(stage="insert" if stage else "align", depth_mm=f"{1000 * depth:.1f}")
        if depth >= scenario.insertion_depth:
            inserted = True
            break
    sim_wall = time.perf_counter() - sim_start
    if meshcat is not None and record_html:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        with open(record_html, "w", encoding="utf-8") as stream:
            stream.write(meshcat.StaticHtml())
    arrays = {key: np.array(value) for key, value in rows.items()}
    counters = arm_motion.GetMyContextFromRoot(context).get_discrete_state(1).value()
    renders = int(contexts["measurement"].get_discrete_state_vector().value()[7])
    wall = time.perf_counter() - start_wall
    n = max(len(rows["theta"]), 1)
    ik_time = arm_motion.timers["arm_motion_ik"]
    summary = {
        "converged": bool(inserted and arrays["angle_deg"][-1] < 1.0),
        "inserted": bool(inserted),
        "steps": int(steps),
        "insertion_step": insertion_step,
        "final_angle_error_deg": float(arrays["angle_deg"][-1]),
        "max_axis_offset_mm": 1000.0 * max_offset_inside,
        "clearance_mm": 1000.0 * (scenario.bore_radius - ROD_RADIUS),
        "insertion_depth_mm": 1000.0 * float(arrays["depth"][-1]),
        "renders": renders,
        "unmeasurable_steps": int(np.sum(~arrays["valid"])),
        "max_settling_error_rad": max_settling_error,
        "ik_failures": int(counters[0]),
        "joint_limit_failures": int(counters[1]),
        "wall_time_s": wall,
        "simulated_time_s": float(context.get_time()),
        "real_time_factor": float(context.get_time()) / sim_wall,
        "time_per_step_s": {
            "render": measurement.timers["render"] / n,
            "image_measurement": measurement.timers["measurement"] / n,
            "arm_motion_ik": ik_time / n,
            "plant_simulation_and_framework": (sim_wall - measurement.timers["render"]
                                               - measurement.timers["measurement"] - ik_time) / n,
            "total": sim_wall / n,
        },
    }
    record = InsertionRecord(scenario=scenario, step=np.arange(len(rows["theta"])), summary=summary, **arrays)
    return record, built


def _add_meshcat_markers(meshcat, scenario, params):
    """The goal point and the camera's viewing frustum (line segments in the camera frame)."""
    if meshcat is None:
        return
    from pydrake.geometry import Rgba, Sphere
    meshcat.SetObject("goal", Sphere(0.01), Rgba(1.0, 0.8, 0.0, 1.0))
    meshcat.SetTransform("goal", RigidTransform([0.0, 0.0, scenario.pipe_top_height]))
    depth = 0.45
    half_w, half_h = 0.5 * params.width / params.f * depth, 0.5 * params.height / params.f * depth
    corners = np.array([[-half_w, -half_h, depth], [half_w, -half_h, depth], [half_w, half_h, depth],
                        [-half_w, half_h, depth]]).T
    starts = np.concatenate([np.zeros((3, 4)), corners], axis=1)
    ends = np.concatenate([corners, np.roll(corners, -1, axis=1)], axis=1)
    meshcat.SetLineSegments("camera_frustum", starts, ends, 2.0, Rgba(0.1, 0.1, 0.1, 1.0))


def _update_frustum(meshcat, plant, plant_context, cell, time_in_recording):
    """Place the frustum at the camera's pose (and key it into the recording)."""
    X_WC = plant.EvalBodyPoseInWorld(plant_context, cell.camera_body)
    if time_in_recording is None:
        meshcat.SetTransform("camera_frustum", X_WC)
    else:
        meshcat.SetTransform("camera_frustum", X_WC, time_in_recording)
