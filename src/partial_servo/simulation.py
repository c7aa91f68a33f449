"""Run a kinematic scenario with Drake's Simulator and collect the per-step record.

The simulator advances at most ``max_steps`` periods; a monitor stops it at the first step
whose true pose satisfies the scenario's tolerance (``converged``). Row j of the record holds
the quantities of look-and-move step j: the pose and camera angle *before* the j-th move, the
image error E_j, the move dP_j and the camera step dtheta_j.
"""

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from partial_servo.kinematic_diagram import build_kinematic_diagram
from partial_servo.projection import rod_direction
from partial_servo.scenario import goal_pose

_logger = logging.getLogger(__name__)


def rod_angle_error_deg(q, alpha_d, beta_d):
    """Angle [deg] between the rod's direction (alpha, 1, beta) and the pipe's, for q (..., 5)."""
    q = np.asarray(q)
    cosine = np.sum(rod_direction(q[..., 3], q[..., 4]) * rod_direction(np.asarray(alpha_d),
                                                                          np.asarray(beta_d)), axis=-1)
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def task_errors(scenario, q):
    """Named true-pose errors of q (..., p): ``distance`` (2-D) or ``position``/``angle_deg``."""
    P = np.asarray(q) - goal_pose(scenario)
    if scenario.task == "point_2d":
        return {"distance": np.linalg.norm(P, axis=-1)}
    return {"position": np.linalg.norm(P[..., :3], axis=-1),
            "angle_deg": rod_angle_error_deg(q, scenario.alpha_d, scenario.beta_d)}


def is_converged(scenario, q):
    """Whether the true pose q (..., p) meets the scenario's tolerance."""
    errors = task_errors(scenario, q)
    if scenario.task == "point_2d":
        return errors["distance"] < scenario.eps
    return (errors["position"] < scenario.position_tolerance) & (
        errors["angle_deg"] < scenario.angle_tolerance_deg)


@dataclass
class RunRecord:
    """The per-step record of one run; arrays have one row per step j = 0..n-1.

    ``pose`` is the absolute pose q_j, ``pose_error`` P_j = q_j - q_d, ``theta`` the camera
    angle, ``image_error`` E_j, ``valid`` whether E_j was measurable, ``move`` dP_j,
    ``camera_step`` dtheta_j. With fixed cameras (stereo) ``theta`` and ``valid`` have one
    column per camera and ``camera_step`` is zero. ``steps`` is the number of moves made before convergence (the
    index of the first converged row) or ``max_steps`` when it did not converge.
    """
    scenario: object
    step: np.ndarray
    pose: np.ndarray
    pose_error: np.ndarray
    theta: np.ndarray
    image_error: np.ndarray
    valid: np.ndarray
    move: np.ndarray
    camera_step: np.ndarray
    converged: bool
    steps: int
    wall_time_s: float
    extra: dict = field(default_factory=dict)

    @property
    def travel(self):
        """Distance travelled by the controlled point until convergence [m] (seed Fig. 4a)."""
        moves = self.move[: self.steps, : (2 if self.scenario.task == "point_2d" else 3)]
        return float(np.sum(np.linalg.norm(moves, axis=1)))

    def errors(self):
        return task_errors(self.scenario, self.pose)


def run_scenario(scenario, stop_at_convergence=True):
    """Simulate the kinematic diagram of ``scenario``.

    Args:
        scenario: a validated :class:`PointScenario` or :class:`RodScenario`.
        stop_at_convergence: stop at the first converged step (else run max_steps).

    Returns:
        :class:`RunRecord`.
    """
    if scenario.task == "stereo_rod_3d":
        from partial_servo.stereo_diagram import build_stereo_diagram
        built = build_stereo_diagram(scenario)
    else:
        built = build_kinematic_diagram(scenario)
    diagram = built.diagram
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    if getattr(scenario, "pixel_noise", 0.0) > 0.0:
        diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    robot = built.systems["robot"]
    robot_context = robot.GetMyContextFromRoot(context)

    if stop_at_convergence:
        def monitor(root_context):
            q = robot_context.get_discrete_state_vector().CopyToVector()
            if bool(is_converged(scenario, q)):
                return EventStatus.ReachedTermination(diagram, "converged")
            return EventStatus.DidNothing()
        simulator.set_monitor(monitor)

    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(scenario.max_steps * scenario.period)
    wall_time = time.perf_counter() - start

    logs = {name: logger.FindLog(context).data().T.copy() for name, logger in built.loggers.items()}
    count = logs["pose"].shape[0]
    pose = logs["pose"]
    converged_rows = np.flatnonzero(is_converged(scenario, pose))
    converged = converged_rows.size > 0
    steps = int(converged_rows[0]) if converged else scenario.max_steps
    if converged and stop_at_convergence:
        count = steps + 1
    if "theta" in logs:
        theta, camera_step = logs["theta"][:count, 0], logs["camera_step"][:count, 0]
        valid = logs["valid"][:count, 0] > 0.5
    else:  # fixed cameras: one angle per camera, per-camera validity
        theta = np.tile(np.asarray(scenario.camera_angles, dtype=float), (count, 1))
        camera_step = np.zeros(count)
        valid = logs["valid"][:count] > 0.5
    record = RunRecord(
        scenario=scenario, step=np.arange(count), pose=pose[:count],
        pose_error=pose[:count] - goal_pose(scenario), theta=theta,
        image_error=logs["image_error"][:count], valid=valid,
        move=logs["move"][:count], camera_step=camera_step,
        converged=bool(converged), steps=steps, wall_time_s=wall_time)
    _logger.debug("%s: %s after %d steps (%.3f s wall)", scenario.task,
                 "converged" if converged else "not converged", steps, wall_time)
    return record


def controller_jacobians(record):
    """The controller's weak-perspective Jacobians J_j of the moves made (steps 0..steps-1);
    a (0, p) array where the image was not measurable. For Theorem 1's spanning check."""
    from partial_servo.scenario import controller_parameters
    from partial_servo.tasks import get_task

    controller = controller_parameters(record.scenario)
    task = get_task(controller.task)
    count = min(record.steps, record.step.size)
    theta = record.theta.reshape(record.step.size, -1)
    valid = record.valid.reshape(record.step.size, -1)
    jacobians = []
    for j in range(count):
        rows = [task.weak_jacobian(theta[j, i], controller.k) for i in range(theta.shape[1]) if valid[j, i]]
        jacobians.append(np.concatenate(rows, axis=0) if rows else np.zeros((0, task.pose_size)))
    return jacobians
