"""The same look-and-move loop as plain, vectorised numpy: a test oracle and a batch simulator.

It calls the same pure functions as the Drake systems (projection, Jacobian, controller step,
camera policy) but none of the Drake framework, over a batch of N initial poses at once:

    E_j, valid_j = image_error(q_j, X_WC(theta_j))
    dP_j        = -lam pinv(J_weak(theta_j)) E_j    (0 where not valid)
    dtheta_j    = policy(E_j, theta_j, memory_j)
    q_{j+1} = q_j + dP_j,  theta_{j+1} = theta_j + dtheta_j,  memory_{j+1} = (E_j, theta_j, dP_j)

Tests compare it with the diagram step by step; ``bench/`` times it against the diagram.
"""

from dataclasses import dataclass

import numpy as np

from partial_servo.camera_policies import camera_step
from partial_servo.frames import camera_pose_in_world
from partial_servo.scenario import (camera_parameters, controller_parameters, goal_pose,
                                    measurement_parameters, policy_parameters)
from partial_servo.simulation import is_converged
from partial_servo.tasks import get_task


@dataclass
class BatchResult:
    """Per-sample results of :func:`run_batch`; ``trajectory`` only with ``record=True``.

    ``steps``: index of the first converged step (-1 if never), ``travel``: path length of the
    controlled point until then [m], ``final_pose``: (N, p).
    """
    steps: np.ndarray
    travel: np.ndarray
    final_pose: np.ndarray
    steps_simulated: int
    trajectory: dict = None


def run_batch(scenario, p0=None, theta0=None, steps=None, record=False):
    """Run the loop for N initial pose errors at once.

    Args:
        scenario: a validated scenario (its p0/theta0 are used when p0/theta0 are None).
        p0: (N, p) initial pose errors; theta0: (N,) initial camera angles.
        steps: number of look-and-move steps (default ``scenario.max_steps``).
        record: keep the whole trajectory (pose, theta, image_error, valid, move, camera_step),
            each with a leading step axis.

    Returns:
        :class:`BatchResult`.
    """
    if scenario.task not in ("point_2d", "rod_3d"):
        raise ValueError(f"the numpy loop covers the moving-camera tasks point_2d and rod_3d, not {scenario.task}")
    task = get_task(scenario.task)
    p0 = np.atleast_2d(np.asarray(scenario.p0 if p0 is None else p0, dtype=float))
    count = p0.shape[0]
    theta = np.broadcast_to(np.asarray(scenario.theta0 if theta0 is None else theta0, dtype=float),
                            (count,)).copy()
    steps = scenario.max_steps if steps is None else int(steps)
    camera = camera_parameters(scenario)
    measurement = measurement_parameters(scenario)
    controller = controller_parameters(scenario)
    policy = policy_parameters(scenario)
    rng = np.random.default_rng(scenario.seed)
    point_columns = 2 if scenario.task == "point_2d" else 3

    q = goal_pose(scenario) + p0
    E_prev = np.zeros((count, task.error_size))
    theta_prev = np.zeros(count)
    move_since = np.zeros((count, task.pose_size))
    direction = np.full(count, policy.first_direction)
    has_previous = np.zeros(count, dtype=bool)
    first_converged = np.full(count, -1)
    travel = np.zeros(count)
    trajectory = {key: [] for key in ("pose", "theta", "image_error", "valid", "move", "camera_step")}

    for j in range(steps + 1):
        newly = (first_converged < 0) & is_converged(scenario, q)
        first_converged[newly] = j
        if j == steps:
            break
        X_WC = camera_pose_in_world(theta, camera.r, camera.axis_offset, camera.p_WT)
        noise = None
        if scenario.pixel_noise > 0.0:
            noise = scenario.pixel_noise * rng.standard_normal((count, task.noise_size))
        E, valid = measurement.image_error(q, X_WC, noise)
        move = np.where(valid[:, None], controller.move(E, theta), 0.0)
        step, direction = camera_step(policy, task, j, has_previous & valid, direction,
                                      E_prev, E, theta_prev, theta, move_since)
        if record:
            for key, value in (("pose", q), ("theta", theta), ("image_error", E), ("valid", valid),
                               ("move", move), ("camera_step", step)):
                trajectory[key].append(np.array(value, copy=True))
        active = first_converged < 0
        travel += np.where(active, np.linalg.norm(move[:, :point_columns], axis=1), 0.0)
        E_prev = np.where(valid[:, None], E, E_prev)
        theta_prev = np.where(valid, theta, theta_prev)
        move_since = np.where(valid[:, None], move, move_since + move)
        has_previous = has_previous | valid
        q = q + move
        theta = theta + step

    return BatchResult(
        steps=first_converged, travel=travel, final_pose=q, steps_simulated=steps,
        trajectory={key: np.array(value) for key, value in trajectory.items()} if record else None)
