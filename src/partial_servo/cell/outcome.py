"""The cell run's outcome from its logs: how deep the rod went, whether it is inside the bore,
whether it jammed, and the record's rows and summary (:func:`cell_rows`), and the monitor's
stop rule (:class:`CellStop`)."""

import logging
import math

import numpy as np

from partial_servo.cell.compliance import GAVE_UP, IDLE
from partial_servo.cell.crossing_points import INSERTION
from partial_servo.cell.systems import ArmCounters
from partial_servo.maths.frames import R_WT
from partial_servo.maths.redundancy import joint_limit_margins

_logger = logging.getLogger(__name__)

# Inserted: the rod's end at the depth and the rod's axis within the clearance of the pipe's,
# plus this [m] (the bore is a 16-gon: its corners are 0.14 mm further out; contact compliance).
BORE_TOLERANCE = 0.0003
# An image is taken settled when every arm and table joint is this close to its command [rad].
SETTLED = 1e-3
# Jammed: in the insertion stage, JAM_LOOKS consecutive looks whose moves each pressed the rod
# with more than task.jam_force_n (the wrist's sensed force) and together took the rod's end
# less than JAM_PROGRESS deeper; with the force-guided insertion, its rule giving up instead.
JAM_LOOKS = 4
JAM_PROGRESS = 0.0005  # [m]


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


def arm_and_table_indices(cell):
    """((n,) the arm's joints' indices in the station plant's positions, the table joint's)."""
    return cell.arm_position_indices(), cell.table_position_index()


def jammed_rows(depth, force, stage, jam_force):
    """Rows j at which the rod has jammed: the last :data:`JAM_LOOKS` moves (rows j - JAM_LOOKS
    + 1 .. j) were all in the insertion stage and each pressed the rod with more than
    ``jam_force`` [N] (the window's largest sensed wrist force), and together took the rod's end
    less than :data:`JAM_PROGRESS` deeper (depth[j] - depth[j - JAM_LOOKS]). Arrays (n,). (The
    force-guided insertion presses on purpose while it searches: its jam is its rule giving up,
    :func:`partial_servo.cell.compliance.compliance_step`.)"""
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
        self.arm = arm_and_table_indices(built.cell)[0]
        self.depth, self.force, self.stage = [], [], []

    def __call__(self, sample):
        tip_W, axis_W = self.built.extras["kinematics"].tip_and_axis_W(sample["plant_state"][self.arm])
        depth = insertion_geometry(self.task, tip_W, axis_W)[0]
        self.depth.append(depth)
        self.force.append(sample["wrist_force"][0])
        self.stage.append(sample["stage"][0])
        if depth >= self.task.insertion_depth:
            return True
        if "compliance_phase" in sample:  # force-guided: jammed once its rule gave up
            return bool(sample["compliance_phase"][0] == GAVE_UP)
        if len(self.depth) <= JAM_LOOKS:
            return False
        recent = slice(-JAM_LOOKS - 1, None)
        return bool(jammed_rows(self.depth[recent], self.force[recent], self.stage[recent], self.task.jam_force_n)[-1])


def cell_rows(built, scenario, logs, root_context):
    """The record's rows from the logs: the true rod pose and its errors from the logged plant
    state (with the true kinematics), and the cell's own columns and summary entries.

    Returns:
        (rows: pose (n, 5), theta (n, 1), image_error, valid (n, 1), move, camera_step; extra:
        stage, q_arm, table_angle, tip_W, tip_B, depth, axis_offset, angle_deg, contact_force_n
        (the sum of magnitudes), net_contact_force_n, largest_contact_force_n, wrist_force_n,
        wrist_torque_nm (each look's largest), compliance_phase (force-guided),
        the estimate's columns; summary dict; done rows). Also keeps the wrist's reading at every
        plant step in ``built.extras["wrist_trace"]`` (:func:`force_trace`).
    """
    task, cell = scenario.task, built.cell
    kinematics = built.extras["kinematics"]
    arm, table = arm_and_table_indices(cell)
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
    wrist = logs["wrist_force"]
    phase = logs["compliance_phase"][:, 0].astype(int) if "compliance_phase" in logs else np.zeros(stage.size, int)
    # Settling at the images: the rod's end against where the commanded joints put it.
    n = kinematics.size
    target_tip_W = np.array([kinematics.tip_and_axis_W(q)[0] for q in logs["desired_state"][:, :n]])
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
        "net_contact_force_n": logs["net_contact_force"][:, 0],
        "largest_contact_force_n": logs["net_contact_force"][:, 3],
        "wrist_force_n": wrist[:, 0],
        "wrist_torque_nm": wrist[:, 3],
    }
    if "compliance_phase" in logs:
        extra["compliance_phase"] = phase
    built.extras["wrist_trace"] = force_trace(built, root_context)
    if "estimate" in logs:  # the fewest-looks loop's estimate (P from the pipe's top) and law
        labels = task.maths.pose_labels
        extra.update({f"Phat_{label}": logs["estimate"][:, i] for i, label in enumerate(labels)})
        extra["confident"] = logs["confident"][:, 0] > 0.5
        extra["law"] = logs["law"][:, 0].astype(int)
    arm_motion, measurement = built.systems["arm_motion"], built.systems["measurement"]
    counters = ArmCounters(arm_motion.GetOutputPort("counters").Eval(context_of(arm_motion, root_context)))
    renders = measurement.GetOutputPort("renders").Eval(context_of(measurement, root_context))[0]
    # The arm's settling to vision's commands: every row but those the force rule commanded.
    vision = phase == IDLE
    arm_settling = np.max(np.abs(q_arm - logs["desired_state"][:, :n]), axis=1)[vision]
    at_depth = depth >= task.insertion_depth
    reached = inserted_rows(task, depth, axis_offset)
    if "compliance_phase" in logs:  # force-guided: its rule giving up, in terms of the sensed force
        jammed = phase == GAVE_UP
    else:
        jammed = jammed_rows(depth, wrist[:, 0], stage, task.jam_force_n)
    jammed = jammed & ~np.logical_or.accumulate(at_depth)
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
        "max_net_contact_force_n": float(logs["net_contact_force"][-1, 2]),
        "max_single_contact_force_n": float(logs["net_contact_force"][-1, 4]),
        "max_wrist_net_difference_n": float(logs["net_contact_force"][-1, 5]),
        "max_wrist_force_n": float(wrist[-1, 2]),
        "max_wrist_torque_nm": float(wrist[-1, 4]),
        "max_force_n": task.max_force_n,
        "force_limit_exceeded": bool(wrist[-1, 2] > task.max_force_n),
        "insertion_control": task.insertion_control,
        "contact_steps": int(touched.size),
        "insertion_step": int(starts[0]) if starts.size else None,
        "final_angle_error_deg": float(angle_deg[-1]),
        # The run's goal is the insertion: the rod's end task.insertion_depth down the pipe's axis.
        "final_position_error_m": float(np.linalg.norm(tip_W[-1] - insertion_goal_W(task))),
        "final_pipe_top_distance_m": float(np.linalg.norm(tip_W[-1] - np.array([0.0, 0.0, task.pipe_top_height]))),
        "max_axis_offset_mm": 1000.0 * float(np.max(axis_offset[inside], initial=0.0)),
        "clearance_mm": 1000.0 * task.clearance,
        "inserted_axis_offset_limit_mm": 1000.0 * (task.clearance + BORE_TOLERANCE),
        "insertion_depth_mm": 1000.0 * float(depth[-1]),
        "renders": int(renders),
        "max_settling_error_rad": float(np.max(arm_settling, initial=0.0)),
        "max_settling_error_mm": 1000.0
        * float(np.max(np.linalg.norm(tip_W - target_tip_W, axis=1)[vision], initial=0.0)),
        "max_table_settling_error_rad": float(np.max(np.abs(positions[:, table] - logs["theta"][:, 0]))),
        "unsettled_images": int(
            np.sum(
                (np.max(np.abs(q_arm - logs["desired_state"][:, :n]), axis=1) * vision > SETTLED)
                | (np.abs(positions[:, table] - logs["theta"][:, 0]) > SETTLED)
            )
        ),
        "ik_failures": int(counters.ik_failures),
        "joint_limit_failures": int(counters.joint_limit_failures),
        **joint_limit_summary(kinematics, np.concatenate([q_arm, logs["desired_state"][:, :n]])),
    }
    if summary["unsettled_images"]:
        _logger.warning(
            "%d images were taken before the arm and the table had settled (a joint more than %g rad "
            "from its command): lengthen camera.period",
            summary["unsettled_images"],
            SETTLED,
        )
    return rows, extra, summary, at_depth | jammed


def joint_limit_summary(kinematics, joints):
    """The run's nearest approach to a joint limit, over the arm's joints ``joints`` (k, n) (at
    every image, measured and commanded): ``min_joint_limit_margin_rad``, the smallest distance
    of any joint to its nearer limit, and ``nearest_limit_joint``, that joint's name."""
    margins = joint_limit_margins(joints, kinematics.lower, kinematics.upper)
    row, joint = np.unravel_index(int(np.argmin(margins)), margins.shape)
    return {
        "min_joint_limit_margin_rad": float(margins[row, joint]),
        "nearest_limit_joint": kinematics.joint_names[joint],
    }


def force_trace(built, root_context):
    """The wrist's reading at every plant step: {"t" (k,) [s], "moment" (k, 3) [N m] about the
    rod's end, "force" (k, 3) [N], in W, "contact" (k,) the sum of the simulation's contact forces'
    magnitudes on the robot [N], "net" (k,) the magnitude of their net force [N], "phase" (k,)
    the force rule's phase (0 without one)}."""
    log = find_log(built.extras["wrist_trace_logger"], root_context)
    trace = {"t": log.sample_times().copy(), "moment": log.data()[:3].T.copy(), "force": log.data()[3:].T.copy()}
    # The simulation's contact force on the robot: the sum of magnitudes and |net force| (ContactMonitor's latest).
    trace["contact"] = find_log(built.extras["contact_trace_logger"], root_context).data()[1].copy()
    trace["net"] = find_log(built.extras["net_trace_logger"], root_context).data()[1].copy()
    phases = built.extras.get("phase_trace_logger")
    trace["phase"] = (
        find_log(phases, root_context).data()[0].copy() if phases is not None else np.zeros(trace["t"].size)
    )
    return trace


def context_of(system, root_context):
    """``system``'s context in ``root_context``: a root Context, or a tuple of them (the two
    Diagrams of the LCM seam, :mod:`partial_servo.cell.lockstep`), whichever holds it."""
    if not isinstance(root_context, tuple):
        return system.GetMyContextFromRoot(root_context)
    for context in root_context:
        try:
            return system.GetMyContextFromRoot(context)
        except RuntimeError:
            continue
    raise ValueError(f"{system.get_name()} is in none of the root contexts")


def find_log(logger, root_context):
    """A VectorLogSink's log in ``root_context`` (a root Context or a tuple: :func:`context_of`)."""
    return logger.GetLog(context_of(logger, root_context))
