"""The same look-and-move loop as plain, vectorised numpy: a test oracle and a batch simulator.

It calls the same pure functions as the Drake systems (projection, Jacobian, controller step,
camera policy) but none of the Drake framework, over a batch of N initial poses at once::

    E_j, valid_j = image_error(q_j, X_WC(theta_j))
    dP_j        = -lam pinv(J_weak(theta_j)) E_j    (0 where not valid)
    dtheta_j    = policy(E_j, theta_j, memory_j)
    q_{j+1} = q_j + dP_j,  theta_{j+1} = theta_j + dtheta_j,  memory_{j+1} = (E_j, theta_j, dP_j)

With the imperfect truth (:mod:`partial_servo.maths.imperfect_truth`, the diagram's very draws:
the same functions of the seed and j, the same for every sample of the batch, which is so one
robot and one camera run from N starts): the image j is taken at the true angle theta_j, with
the outlier added to its pixel noise, and lost (not valid, E = 0) where dropped; the
controller, the policy and the estimator get the commanded angle theta_c,j; then

    q_{j+1} = q_j + dP_j (1 + g) + n_j,  theta_{j+1} = theta_j + dtheta_j (1 + g_c),
    theta_c,{j+1} = theta_c,j + dtheta_j,

n_j = 0 where dP_j = 0 (a move not made).

With the multi-view estimator (``scenario.uses_estimator``: ``controller.name: estimating`` or
``policy.name: active``) it is the twin of the fewest-looks diagram
(:mod:`partial_servo.systems.estimating`), one calibration for the whole batch::

    post_j      = estimating.update(model, prior_j, E_j, theta_j, valid_j, noise_j)
    views_{j+1} = views_j + fused_j
    confident_j = estimating.is_confident(model, post_j.sigma, views_{j+1}, post_j.trusted, ...)
    dP_j        = -lam_e P_hat_j if estimating and confident_j, else the paper's law above
    dtheta_j    = estimating.choose_camera_step(model, post_j, dP_j, theta_j, step, direction_j, w, lost_j)
                  (policy active; direction_j the sign of the last non-zero step; lost_j from
                  estimating.is_lost), else the paper's
    prior_{j+1}, noise_{j+1} = estimating.predict(model, post_j, dP_j, post_j.noise)

The paper's loop (no estimator) has a fast path, :mod:`partial_servo.analysis.batch_kernels`: the same
step in closed form on per-sample columns (pinv(J) E = J^T diag(1/|J_i|^2) E, the rows of the
weak-perspective J being orthogonal), the batch processed in cache-sized chunks, the pixel noise
drawn as here. ``run_batch`` takes it whenever it applies (``kernel="auto"``); ``kernel="general"``
runs the loop above, the reference that tests compare the fast path with to round-off.

Tests compare it with the diagram step by step; ``bench/`` times it against the diagram
(``bench/bench_kinematic.py``) and the two paths against each other (``bench/bench_batch.py``).
"""

from dataclasses import dataclass

import numpy as np

from partial_servo.analysis import batch_kernels
from partial_servo.maths import estimating, imperfect_truth
from partial_servo.maths.camera_policies import camera_step, initial_memory, remember
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.scenario import task_kinds
from partial_servo.scenario.registry import controllers as registry_controllers

# The tasks of one turntable camera and the kinematic robot (the loop below).


def twin_tasks():
    """The names of the kinds of task the twin covers (``TaskKind.twin``)."""
    return [name for name, kind in task_kinds().items() if kind.twin]


# The trajectory keys recorded on top of the paper's when the multi-view estimator runs.
ESTIMATOR_KEYS = ("estimate", "law", "consistent", "confident", "covariance_trace", "innovation")
# run_batch's choice of path: the fast kernels where they apply, or the general loop.
KERNELS = ("auto", "fast", "general")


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


def run_batch(
    scenario,
    p0=None,
    theta0=None,
    steps=None,
    record=False,
    kernel="auto",
    chunk_size=batch_kernels.DEFAULT_CHUNK_SIZE,
    until_converged=False,
):
    """Run the loop for N initial pose errors at once.

    Args:
        scenario: a validated PointTask or RodTask scenario (its task.p0 / camera.theta0 are
            used when p0 / theta0 are None).
        p0: (N, p) initial pose errors; theta0: (N,) initial camera angles.
        steps: number of look-and-move steps (default ``stop.max_steps``).
        record: keep the whole trajectory (pose, theta, image_error, valid, move, camera_step),
            each with a leading step axis (theta (steps, N), valid (steps, N)); with the
            multi-view estimator also ``estimate`` (steps, N, p) the posterior P_hat of each
            image, ``law`` (steps, N) 1 where the move was -lam_e P_hat and 0 for the paper's
            law, ``consistent`` and ``confident`` (steps, N) bool, ``covariance_trace`` and
            ``innovation`` (steps, N), as the diagram logs them.
        kernel: ``"auto"`` (the fast path of :mod:`partial_servo.analysis.batch_kernels` for the paper's
            loop, the general one with the multi-view estimator), ``"fast"`` (the fast path, or
            ValueError) or ``"general"`` (the general loop, the reference).
        chunk_size: samples per chunk of the fast path (the results do not depend on it).
        until_converged: stop once every sample has converged (the fast path: every chunk);
            ``steps`` and ``travel`` are the same, ``final_pose`` is where the loop stopped.

    Returns:
        :class:`BatchResult`.

    Raises:
        ValueError: for the stereo pair or the robot cell (not this loop); for an unknown
            ``kernel``, or ``kernel="fast"`` where the fast path does not apply.
    """
    if not scenario.kind.twin:
        raise ValueError(
            f"the numpy loop covers the one-camera kinematic tasks "
            f"({', '.join(twin_tasks())}), not the {scenario.task.label} "
            f"({scenario.kind.name}); use partial_servo.pipeline.run"
        )
    if registry_controllers()[scenario.controller.name].system is not None:
        raise ValueError(
            f"controller {scenario.controller.name!r} is a user's Drake system: it runs in the diagram "
            "(partial_servo.pipeline.run), not in the numpy twin"
        )
    if kernel not in KERNELS:
        raise ValueError(f"unknown kernel {kernel!r}; expected one of {', '.join(KERNELS)}")
    if kernel != "general":
        reason = batch_kernels.unsupported_reason(scenario)
        if reason is None:
            return _run_fast(scenario, p0, theta0, steps, record, chunk_size, until_converged)
        if kernel == "fast":
            raise ValueError(f"the fast batch kernels do not apply: {reason}; use kernel='general'")
    return _run_general(scenario, p0, theta0, steps, record, until_converged)


def _initial_values(scenario, p0, theta0, steps):
    """(p0 (N, p), theta0 (N,), steps) with the scenario's defaults, as both paths read them."""
    p0 = np.atleast_2d(np.asarray(scenario.task.p0 if p0 is None else p0, dtype=float))
    theta = np.broadcast_to(
        np.asarray(scenario.camera.theta0 if theta0 is None else theta0, dtype=float), (p0.shape[0],)
    ).copy()
    return p0, theta, scenario.stop.max_steps if steps is None else int(steps)


def _run_fast(scenario, p0, theta0, steps, record, chunk_size, until_converged=False):
    """The paper's loop through :func:`partial_servo.analysis.batch_kernels.run_columns`."""
    p0, theta, steps = _initial_values(scenario, p0, theta0, steps)
    constants = batch_kernels.LoopConstants.from_scenario(scenario)
    rng = np.random.default_rng(scenario.camera.seed)
    first_converged, travel, final_pose, trajectory = batch_kernels.run_columns(
        constants, p0, scenario.task.goal_pose(), theta, steps, rng, record, chunk_size, until_converged
    )
    return BatchResult(
        steps=first_converged, travel=travel, final_pose=final_pose, steps_simulated=steps, trajectory=trajectory
    )


def _run_general(scenario, p0, theta0, steps, record, until_converged=False):
    """The loop of the module docstring on the shared pure functions (the reference path)."""
    task_block, camera = scenario.task, scenario.camera
    task = task_block.maths
    p0, theta, steps = _initial_values(scenario, p0, theta0, steps)
    count = p0.shape[0]
    controller = scenario.controller_parameters()
    policy = scenario.policy_parameters()
    rng = np.random.default_rng(camera.seed)
    point_columns = task.position_size

    q = task_block.goal_pose() + p0
    truth = _Truth(scenario)
    believed = theta  # the commanded angle, which the controller, policy and estimator get
    memory = initial_memory(policy, task, (count,))
    first_converged = np.full(count, -1)
    travel = np.zeros(count)
    keys = ("pose", "theta", "image_error", "valid", "move", "camera_step")
    estimating_law = active_policy = False
    if scenario.uses_estimator:
        model = scenario.estimator_model()
        weights = estimating.tolerance_weights(model, scenario.stop)
        confident_std = scenario.estimator.confident_std
        estimating_law = registry_controllers()[scenario.controller.name].estimating
        active_policy = scenario.policy.name == "active"
        lam_estimate = scenario.controller.lam_estimate
        pose_size = task.pose_size
        x_prior, sigma_prior = estimating.initial_belief(model, count)
        noise_belief = estimating.initial_noise(model, count)
        views = np.zeros(count)
        active_direction = np.full(count, float(scenario.policy.first_direction))
        active_run = np.zeros(count)  # the looks in a row the estimate was not confident
        keys = keys + ESTIMATOR_KEYS
    trajectory = {key: [] for key in keys}

    for j in range(steps + 1):
        newly = (first_converged < 0) & task_block.converged(q, scenario.stop)
        first_converged[newly] = j
        if j == steps or (until_converged and np.all(first_converged >= 0)):
            break
        X_WC = camera_pose_in_world(theta, camera.r, camera.axis_offset)
        noise = None
        if camera.pixel_noise > 0.0:
            noise = camera.pixel_noise * rng.standard_normal((count, task.noise_size))
        noise = truth.noise(j, noise, count)
        E, valid = truth.image(j, *task_block.image_error(q, X_WC, camera, noise))
        true_theta, theta = theta, believed
        move = np.where(valid[:, None], controller.move(E, theta), 0.0)
        if scenario.uses_estimator:  # MultiViewEstimator: fuse image j into its prior
            post = estimating.update(model, x_prior, sigma_prior, E, theta, valid, noise_belief)
            views = views + post["fused"]
            confident = estimating.is_confident(model, post["sigma"], views, post["trusted"], confident_std, weights)
            law = np.zeros(count)
            if estimating_law:  # EstimatingController: the estimate once confident, the paper's law before
                move = np.where(confident[:, None], -lam_estimate * post["x"][:, :pose_size], move)
                law = np.where(confident, 1.0, 0.0)
        if active_policy:  # ActiveCameraPolicy: the most informative next view
            lost, active_run = estimating.is_lost(model, post["sigma"], weights, confident_std, active_run)
            step, _ = estimating.choose_camera_step(
                model, post["x"], post["sigma"], move, theta, camera.step, active_direction, weights, lost
            )
            active_direction = np.where(step != 0.0, np.sign(step), active_direction)
        else:
            step, _ = camera_step(
                policy,
                task,
                j,
                memory.has_previous & valid,
                memory.direction,
                memory.E_prev,
                E,
                memory.theta_prev,
                theta,
                memory.move_since,
            )
        if record:
            values = [
                ("pose", q),
                ("theta", true_theta),
                ("image_error", E),
                ("valid", valid),
                ("move", move),
                ("camera_step", step),
            ]
            if scenario.uses_estimator:
                block = post["sigma"][:, :pose_size, :pose_size] * np.outer(weights, weights)
                values += [
                    ("estimate", post["x"][:, :pose_size]),
                    ("law", law),
                    ("consistent", post["consistent"]),
                    ("confident", confident),
                    ("covariance_trace", np.trace(block, axis1=1, axis2=2)),
                    ("innovation", post["d2"]),
                ]
            for key, value in values:
                trajectory[key].append(np.array(value, copy=True))
        if scenario.uses_estimator:  # the estimator's update: the prior of image j + 1
            x_prior, sigma_prior, noise_belief = estimating.predict(
                model, post["x"], post["sigma"], move, post["noise"]
            )
        active = first_converged < 0
        travel += np.where(active, np.linalg.norm(move[:, :point_columns], axis=1), 0.0)
        memory = remember(memory, E, theta, move, valid, step)
        q = truth.moved(j, q, move)
        theta, believed = truth.turned(true_theta, step), theta + step

    return BatchResult(
        steps=first_converged,
        travel=travel,
        final_pose=q,
        steps_simulated=steps,
        trajectory={key: np.array(value) for key, value in trajectory.items()} if record else None,
    )


class _Truth:
    """The imperfect truth of one scenario for the general loop: the same draws as the diagram's
    systems (:mod:`partial_servo.maths.imperfect_truth`), every knob at 0 leaving the ideal loop's
    arithmetic as it is."""

    def __init__(self, scenario):
        camera, robot, maths = scenario.camera, scenario.robot, scenario.task.maths
        self.camera, self.robot, self.maths = camera, robot, maths
        size = maths.pose_size
        self.move_gains = None
        if robot.move_error > 0.0:
            self.move_gains = imperfect_truth.systematic_gains(robot.move_error, camera.seed, "robot.move_error", size)
        self.step_gain = None
        if camera.step_error > 0.0:
            self.step_gain = imperfect_truth.systematic_gains(camera.step_error, camera.seed, "camera.step_error", 1)[0]
        self.outlier_probability = camera.outlier_probability if camera.outlier_px > 0.0 else 0.0

    def noise(self, j, noise, count):
        """The pixel noise of image j with its outlier added (ImageCorruption's)."""
        if self.outlier_probability == 0.0:
            return noise
        maths = self.maths
        outlier = imperfect_truth.image_outlier(
            self.outlier_probability, self.camera.outlier_px, self.camera.seed, j, maths.noise_size, maths.point_size
        )
        return np.tile(outlier, (count, 1)) if noise is None else noise + outlier

    def image(self, j, E, valid):
        """(E, valid) of image j, lost where dropped (E = 0, not valid)."""
        if not imperfect_truth.image_dropped(self.camera.dropout_probability, self.camera.seed, j):
            return E, valid
        return 0.0 * E, np.zeros_like(valid)

    def moved(self, j, q, move):
        """The pose after the executed move j (LookAndMoveRobot's update)."""
        if self.move_gains is not None:
            move = move * self.move_gains
        if self.robot.move_noise == 0.0:
            return q + move
        noise = imperfect_truth.move_noise(self.robot.move_noise, self.camera.seed, j, self.maths.pose_size)
        made = np.any(move != 0.0, axis=1)  # a zero move is not made: no noise
        return q + move + np.where(made[:, None], noise, 0.0)

    def turned(self, theta, step):
        """The true angle after the executed camera step (TurntableCamera's update)."""
        return theta + step if self.step_gain is None else theta + step * self.step_gain
