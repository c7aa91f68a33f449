"""The paper's look-and-move step in closed form on per-column arrays: the numpy twin's fast path.

:func:`partial_servo.analysis.numpy_loop.run_batch` runs the loop of the paper (one turntable camera, the
Jacobian controller, a camera policy of :mod:`partial_servo.maths.camera_policies`) for N initial
poses. Its general path calls the shared pure functions on (N, n, 3) point stacks, (N, 12)
camera poses and a batched pseudo-inverse of (N, m, p) Jacobians. This module computes the same
step with every quantity a column of N numbers: one array per coordinate, no small matrices,
no stacking. The batch runs in chunks of at most ``DEFAULT_CHUNK_SIZE`` samples, each chunk all
its steps at once while its state (:class:`ChunkState`) and the preallocated scratch columns
(:class:`Workspace`) stay in the CPU cache, so the time per trial-step does not grow with N and
the memory is the outputs plus one chunk's (:func:`run_columns`).

The formulas, one array per coordinate, are :mod:`partial_servo.analysis.batch_columns`'; each of
the paper's two tasks has its closed form there (:data:`CLOSED_FORMS`, keyed by the task's
mathematics: nothing compares task names).
"""

from dataclasses import dataclass
from typing import Callable

import numpy as np

from partial_servo.analysis.batch_columns import (
    Workspace,
    _point_converged,
    _rod_converged,
    _scratch,
    camera_step_columns,
    controller_move_columns,
    point_image_error_columns,
    rod_direction_columns,
    rod_image_error_columns,
)
from partial_servo.maths.camera_policies import POLICIES, active_subtask
from partial_servo.maths.jacobians import pinv
from partial_servo.maths.projection import pipe_points, rod_direction
from partial_servo.maths.tasks import POINT_2D, ROD_3D

# The most samples per chunk: its state and scratch, ~60 columns of 8 bytes (2.4 MB), stay in the L2
# cache; on a 2 MiB-L2 machine the time per trial-step is flat from 4,000 to 16,000 samples.
DEFAULT_CHUNK_SIZE = 5000
# until_converged: a chunk drops its converged samples every this many steps once they are half.
COMPACT_EVERY = 16
# The most bytes of pixel noise drawn ahead of a block of steps (run_columns).
NOISE_BLOCK_BYTES = 64 * 2**20


@dataclass(frozen=True)
class ClosedForm:
    """One task's step in closed form on columns.

    ``gains(lam, k)``: the rows' gains g_i (:func:`row_gains`); ``direction(q, w)``: what the
    test and the image share (the rod's direction columns; None for the point);
    ``converged(q, direction, constants, w)`` and ``image_error(c, s, q, direction, constants,
    noise, w) -> (*E, valid)`` (:mod:`partial_servo.analysis.batch_columns`); ``geometry(task
    block) -> {LoopConstants field: value}``."""

    gains: Callable
    direction: Callable
    converged: Callable
    image_error: Callable
    geometry: Callable


def _rod_geometry(block):
    return {
        "pipe": pipe_points(block.alpha_d, block.beta_d, block.pipe_length),
        "goal_direction": rod_direction(np.asarray(block.alpha_d), np.asarray(block.beta_d)),
        "rod_length": float(block.rod_length),
    }


# The paper's two tasks, by their mathematics (the only tasks with a closed form here).
CLOSED_FORMS = {
    POINT_2D: ClosedForm(
        gains=lambda lam, k: (-lam / k,),
        direction=lambda q, w: None,
        converged=lambda q, direction, constants, w: _point_converged(q, constants, w),
        image_error=lambda c, s, q, direction, constants, noise, w: point_image_error_columns(
            c, s, q, constants, noise, w
        ),
        geometry=lambda block: {},
    ),
    ROD_3D: ClosedForm(
        gains=lambda lam, k: (-lam / k, -lam / k, -lam),
        direction=rod_direction_columns,
        converged=_rod_converged,
        image_error=rod_image_error_columns,
        geometry=_rod_geometry,
    ),
}


def unsupported_reason(scenario):
    """Why the fast path cannot run ``scenario`` (a validated Scenario), or None when it can."""
    task = scenario.task
    if not scenario.kind.twin or task.maths not in CLOSED_FORMS:
        return f"the task is a {scenario.kind.name}, not one of the paper's point and rod tasks"
    if scenario.uses_estimator:
        return "the multi-view estimator (controller.name: estimating or policy.name: active) runs"
    if scenario.controller.gain != "constant":
        return "the adaptive gain (controller.gain: adaptive) runs on the general path only"
    if scenario.controller.name != "jacobian":
        return f"controller {scenario.controller.name!r} is not the paper's Jacobian controller"
    if scenario.policy.name not in POLICIES:
        return f"policy {scenario.policy.name!r} is not one of {', '.join(POLICIES)}"
    if scenario.controller_parameters().camera_count != 1:
        return "more than one camera"
    if not 0.0 < scenario.stop.angle_tolerance_deg < 180.0:
        return "stop.angle_tolerance_deg outside (0, 180)"
    if scenario.imperfect_truth:
        return f"the imperfect truth ({', '.join(scenario.imperfect_truth)}) runs on the general path only"
    return None


def row_gains(controller):
    """The gains g_i of the closed-form controller step dP = sum_i g_i E_i u_i (module
    docstring): -lam J_i^T / |J_i|^2 is (-lam / k) u_i for a row of norm k (u_i = (c, s) on
    (X, Z), or 1 on Y) and -lam u_i for the slope row of norm 1 (u_i = (c, s) on (alpha, beta));
    g_i = 0 for a row that the general pseudo-inverse drops.

    Args:
        controller: :class:`partial_servo.maths.jacobians.ControllerParameters` (one camera).

    Returns:
        (g0,) for the point task, (g0, g1, g2) = (-lam / k, -lam / k, -lam) for the rod.
    """
    task, lam, k = controller.task, controller.lam, controller.k
    gains = CLOSED_FORMS[task].gains(lam, k)
    # The rank decision of the general path's batched pseudo-inverse (the rows' norms do not
    # depend on theta): a column of pinv(J) that is zero belongs to a row it dropped.
    J = task.weak_jacobian(np.zeros(1), k)
    kept = np.any(pinv(J, controller.rank_tolerance)[0] != 0.0, axis=0)
    return tuple(float(g) if keep else 0.0 for g, keep in zip(gains, kept))


@dataclass(frozen=True)
class LoopConstants:
    """Everything the kernels read, taken once from the scenario (:meth:`from_scenario`).

    ``task``: the :class:`partial_servo.maths.tasks.Task`; ``f`` [px], ``r`` [m], ``axis_offset``
    (ox, oz) [m], ``measurement`` and ``pixel_noise`` [px]: the true camera; ``gains``:
    :func:`row_gains`; ``policy``: :class:`partial_servo.maths.camera_policies.PolicyParameters`;
    ``eps`` [m] and ``cos_angle_tolerance``: the convergence test; the rod's ``pipe`` (2, 3)
    (:func:`partial_servo.maths.projection.pipe_points`), ``goal_direction`` (3,) and
    ``rod_length`` [m].
    """

    task: object
    f: float
    r: float
    axis_offset: tuple
    measurement: str
    pixel_noise: float
    gains: tuple
    policy: object
    eps: float
    cos_angle_tolerance: float = 1.0
    pipe: np.ndarray = None
    goal_direction: np.ndarray = None
    rod_length: float = 0.0

    @staticmethod
    def from_scenario(scenario):
        camera, task_block, task = scenario.camera, scenario.task, scenario.task.maths
        return LoopConstants(
            task=task,
            f=float(camera.f),
            r=float(camera.r),
            axis_offset=(float(camera.axis_offset[0]), float(camera.axis_offset[1])),
            measurement=camera.measurement,
            pixel_noise=float(camera.pixel_noise),
            gains=row_gains(scenario.controller_parameters()),
            policy=scenario.policy_parameters(),
            eps=float(scenario.stop.eps),
            cos_angle_tolerance=float(np.cos(np.radians(scenario.stop.angle_tolerance_deg))),
            **CLOSED_FORMS[task].geometry(task_block),
        )


def policy_subtasks(policy, task):
    """The subtasks whose estimate the camera policy may read: none for ``static`` and
    ``fixed_rotation``, the one fixed target of ``paper``, every subtask for ``time_sharing``."""
    if policy.name in ("static", "fixed_rotation"):
        return ()
    if policy.name == "paper":
        return (task.subtasks[int(active_subtask(policy, 0, len(task.subtasks)))],)
    return tuple(task.subtasks)


class ChunkState:
    """The loop's state of the samples start..stop-1 as columns: one contiguous (n,) array per
    quantity, small enough to stay in the cache while the chunk runs.

    ``q``: p columns of the absolute pose; ``theta`` (n,) [rad]; the policy's memory of the last
    valid image, kept for the subtasks it reads (:func:`policy_subtasks`): ``E_prev`` {row: (n,)}
    their error rows, ``cos_prev`` and ``sin_prev`` (n,) of its camera angle, ``move_since``
    {pose column: (n,)} the move since it, summed; ``direction`` (n,) the last camera direction;
    ``has_previous`` (n,) bool;
    ``first_converged`` (n,) int (-1: not yet); ``travel`` (n,) [m]; ``active`` (n,) bool
    (first_converged < 0) with ``all_active`` and ``any_active``, updated when one converges.

    Args:
        constants: :class:`LoopConstants`; start, stop: the samples' indices in the batch.
        q0: (n, p) absolute initial poses; theta0: (n,) initial camera angles [rad].
    """

    def __init__(self, constants, start, stop, q0, theta0):
        count = stop - start
        subtasks = policy_subtasks(constants.policy, constants.task)
        self.start, self.stop = start, stop
        self.q = list(np.array(q0.T, dtype=float))
        self.theta = np.array(theta0, dtype=float)
        self.E_prev = {row: np.zeros(count) for row in sorted({subtask.error_row for subtask in subtasks})}
        self.cos_prev, self.sin_prev = np.ones(count), np.zeros(count)
        self.move_since = {
            column: np.zeros(count) for column in sorted({i for subtask in subtasks for i in subtask.pose_indices})
        }
        self.direction = np.full(count, float(constants.policy.first_direction))
        self.has_previous = np.zeros(count, dtype=bool)
        self.first_converged = np.full(count, -1)
        self.travel = np.zeros(count)
        self.active = np.ones(count, dtype=bool)
        self.all_active = True
        self.any_active = count > 0
        self.index = np.arange(count)  # each column's sample, counted from start

    def write(self, first_converged, travel, final_pose, which=None):
        """Write the results of the columns ``which`` (a bool mask; all when None) into the
        batch's outputs."""
        which = slice(None) if which is None else which
        rows = self.start + self.index[which]
        first_converged[rows] = self.first_converged[which]
        travel[rows] = self.travel[which]
        final_pose[rows] = np.column_stack([column[which] for column in self.q])

    def retire(self, first_converged, travel, final_pose):
        """Write the converged samples' results and drop their columns (``until_converged``):
        the chunk's later steps compute only the samples still running."""
        self.write(first_converged, travel, final_pose, ~self.active)
        keep = self.active.copy()
        self.index = self.index[keep]
        self.q = [column[keep] for column in self.q]
        self.E_prev = {row: column[keep] for row, column in self.E_prev.items()}
        self.move_since = {row: column[keep] for row, column in self.move_since.items()}
        for name in ("theta", "cos_prev", "sin_prev", "direction", "has_previous", "first_converged", "travel"):
            setattr(self, name, getattr(self, name)[keep])
        self.active = np.ones(keep.sum(), dtype=bool)
        self.all_active = True
        self.any_active = bool(self.active.size)


def _mark_converged(view, converged, j):
    """first_converged = j where a running sample has converged (``converged``, a scratch
    bool column, is overwritten); updates the view's masks."""
    newly = np.logical_and(converged, view.active, out=converged)
    if newly.any():
        view.first_converged[newly] = j
        np.less(view.first_converged, 0, out=view.active)
        view.all_active = False
        view.any_active = bool(view.active.any())


def _remember(view, E, valid, move, step, c, s):
    """The policy's memory and the state after the move (the general loop's last lines)."""
    if not view.E_prev:  # a policy that reads no memory
        pass
    elif valid.all():  # the usual case: plain copies instead of masked ones
        for row, E_prev in view.E_prev.items():
            E_prev[...] = E[row]
        view.cos_prev[...], view.sin_prev[...] = c, s
        for column, move_since in view.move_since.items():
            move_since[...] = move[column]
        view.has_previous[...] = True
    else:
        for row, E_prev in view.E_prev.items():
            np.copyto(E_prev, E[row], where=valid)
        np.copyto(view.cos_prev, c, where=valid)
        np.copyto(view.sin_prev, s, where=valid)
        for column, move_since in view.move_since.items():
            move_since += move[column]
            np.copyto(move_since, move[column], where=valid)
        view.has_previous |= valid
    for q, dq in zip(view.q, move):
        q += dq
    if not (isinstance(step, float) and step == 0.0):
        view.theta += step


def look_and_move(constants, view, j, noise=None, record=None, work=None):
    """One look-and-move step j of the chunk ``view``, in place: the convergence test at the
    pose before the step, the image, the move, the camera step, the memory.

    Args:
        constants: :class:`LoopConstants`; view: :class:`ChunkState`; j: step index.
        noise: None or (n, noise_size) pixel noise [px] of this image.
        record: None, or the trajectory dict of (steps, N, ...) arrays to write row j of.
        work: the scratch namespace (:meth:`Workspace.columns`); a new one when None.
    """
    q = view.q
    w = _scratch(len(view.theta), work)
    c, s = np.cos(view.theta, out=w.c), np.sin(view.theta, out=w.s)
    # Samples that have converged keep running; only the test and the travel skip them.
    form = CLOSED_FORMS[constants.task]
    direction = form.direction(q, w)
    if view.any_active:
        _mark_converged(view, form.converged(q, direction, constants, w), j)
    *E, valid = form.image_error(c, s, q, direction, constants, noise, w)
    move = controller_move_columns(constants.gains, E, c, s, w)
    step = camera_step_columns(constants, j, view, E, valid, c, s, w)
    if record is not None:
        part = slice(view.start, view.stop)
        for i, column in enumerate(q):
            record["pose"][j, part, i] = column
        record["theta"][j, part] = view.theta
        for i, column in enumerate(E):
            record["image_error"][j, part, i] = column
        record["valid"][j, part] = valid
        for i, column in enumerate(move):
            record["move"][j, part, i] = column
        record["camera_step"][j, part] = step
    if view.any_active:
        # |dP| of the controlled point (the pose's position columns), summed until converged.
        squares = np.multiply(move[0], move[0], out=w.a)
        for column in move[1 : constants.task.position_size]:
            squares += np.multiply(column, column, out=w.b)
        length = np.sqrt(squares, out=squares)
        if view.all_active:
            view.travel += length
        else:
            np.add(view.travel, length, out=view.travel, where=view.active)
    _remember(view, E, valid, move, step, c, s)


def mark_converged(constants, view, j, work=None):
    """The convergence test alone (after the last step)."""
    if not view.any_active:
        return
    w = _scratch(len(view.theta), work)
    form = CLOSED_FORMS[constants.task]
    _mark_converged(view, form.converged(view.q, form.direction(view.q, w), constants, w), j)


def chunk_bounds(count, chunk_size):
    """[(start, stop), ...]: the samples 0..count-1 in ceil(count / chunk_size) chunks of
    nearly equal sizes (none much smaller than the others)."""
    chunks = max(1, -(-count // max(1, int(chunk_size))))
    edges = np.linspace(0, count, chunks + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def steps_per_block(steps, count, noise_size, noisy, budget=NOISE_BLOCK_BYTES):
    """Steps run chunk by chunk between two draws of the pixel noise: all of them without
    noise; with noise, as many as the (steps, N, noise_size) noise of a block fits ``budget``."""
    if not noisy:
        return max(1, steps)
    return max(1, min(steps, budget // max(1, 8 * count * noise_size)))


def run_columns(
    constants, p0, goal_pose, theta0, steps, rng, record=False, chunk_size=DEFAULT_CHUNK_SIZE, until_converged=False
):
    """Run ``steps`` look-and-move steps of N samples.

    The steps go in blocks; within a block, each chunk of samples runs every step of the block
    while its state (:class:`ChunkState`) stays in the cache. Without pixel noise a block is the
    whole run, and a chunk's state lives only while it runs. With noise, a block's noise is
    drawn first, step by step for the whole batch exactly as the general path draws it
    (``pixel_noise * rng.standard_normal((N, noise_size))`` per step), so the numbers do not
    depend on the chunks or blocks.

    Memory: the outputs and one chunk's state and scratch without noise; with noise also every
    chunk's state (about 20 columns of N) and one block's noise (at most NOISE_BLOCK_BYTES).

    Args:
        constants: :class:`LoopConstants`.
        p0: (N, p) initial pose errors; goal_pose: (p,) the goal (q0 = goal_pose + p0);
            theta0: (N,) initial camera angles [rad].
        steps: number of steps; rng: numpy Generator of the pixel noise.
        record: also return the trajectory (steps, N, ...) as the general path records it.
        chunk_size: the most samples per chunk (the results do not depend on it).
        until_converged: a chunk stops once all its samples have converged (first_converged
            and travel are the same; the final pose is the pose where its chunk stopped).

    Returns:
        (first_converged (N,) int, travel (N,) [m], final pose (N, p), trajectory dict or None).
    """
    task = constants.task
    count = p0.shape[0]
    first_converged, travel = np.empty(count, dtype=int), np.empty(count)
    final_pose = np.empty((count, task.pose_size))
    trajectory = None
    if record:
        trajectory = {
            "pose": np.empty((steps, count, task.pose_size)),
            "theta": np.empty((steps, count)),
            "image_error": np.empty((steps, count, task.error_size)),
            "valid": np.empty((steps, count), dtype=bool),
            "move": np.empty((steps, count, task.pose_size)),
            "camera_step": np.empty((steps, count)),
        }
    noisy = constants.pixel_noise > 0.0
    block = steps_per_block(steps, count, task.noise_size, noisy, NOISE_BLOCK_BYTES)
    blocks = [range(first, min(first + block, steps)) for first in range(0, steps, block)] or [range(0)]
    bounds = chunk_bounds(count, chunk_size)
    states = [None] * len(bounds)
    workspace = Workspace(max((stop - start for start, stop in bounds), default=0))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for block_steps in blocks:
            noise = (
                [constants.pixel_noise * rng.standard_normal((count, task.noise_size)) for _ in block_steps]
                if noisy
                else None
            )
            last_block = block_steps.stop == steps
            for index, (start, stop) in enumerate(bounds):
                state = states[index]
                if state is None:
                    state = ChunkState(constants, start, stop, goal_pose + p0[start:stop], theta0[start:stop])
                compact = until_converged and not record
                for j in block_steps:
                    if until_converged and not state.any_active:
                        break
                    if compact and j % COMPACT_EVERY == 0 and state.active.size and state.active.mean() < 0.5:
                        state.retire(first_converged, travel, final_pose)
                    look_and_move(
                        constants,
                        state,
                        j,
                        noise[j - block_steps.start][start:stop][state.index] if noisy else None,
                        trajectory,
                        workspace.columns(state.theta.size),
                    )
                if last_block:
                    mark_converged(constants, state, steps, workspace.columns(state.theta.size))
                    state.write(first_converged, travel, final_pose)
                    state = None
                states[index] = state
    return first_converged, travel, final_pose, trajectory
