"""The one pipeline: ``build(scenario)`` picks the diagram's factory by the scenario's task
type (the only dispatch on the kind of task); ``run(scenario)`` drives Drake's ``Simulator``
for every task, the robot cell included.

Every diagram logs with ``LogVectorOutput`` once per look-and-move period, so row j of every log
holds step j: the true pose and the camera angle *before* the j-th move, the image error E_j,
the move dP_j and the camera step dtheta_j. A monitor (``Simulator.set_monitor``) stops the
run at the first step that is done (converged for the kinematic tasks, the configured insertion
depth for the cell); after ``stop.max_steps`` moves the run ends anyway (max_steps + 1 images).
The phases (build, simulation) are timed here, outside the systems.
"""

import contextlib
import logging
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import EventStatus

from partial_servo.scenario import kind_of

if TYPE_CHECKING:  # for the annotations only: the diagrams sit above this module's imports
    from partial_servo.diagrams.loop import BuiltDiagram
    from partial_servo.scenario.schema import Scenario

# The diagram factories are imported by build() for the task that runs (the robot cell's load
# Drake's multibody, geometry and visualization modules: most of a kinematic run's start-up
# otherwise), and tqdm only for a progress bar.

_logger = logging.getLogger(__name__)


def logging_redirect_tqdm():
    """tqdm's ``logging_redirect_tqdm()`` (log lines through the progress bar), imported when used."""
    from tqdm.contrib.logging import logging_redirect_tqdm as redirect

    return redirect()


@dataclass
class RunRecord:
    """The per-step record of one run; arrays have one row per step j = 0..n-1.

    ``pose`` is the absolute true pose q_j, ``pose_error`` P_j = q_j - q_d, ``theta`` (n,
    cameras) the camera angle(s), ``image_error`` E_j, ``valid`` (n, cameras) whether each view
    was measurable, ``move`` dP_j, ``camera_step`` dtheta_j (zero for fixed cameras).
    ``steps`` is the index of the first done row (the number of moves made before it) or
    ``stop.max_steps``. ``extra``: per-row arrays of the task (the cell's stage, joints, depth,
    ...); ``summary``: the task's own summary entries (the cell's ``inserted`` and others);
    ``built``: the diagram that ran (the cell's figures render views with it).
    """

    scenario: "Scenario"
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
    timing: dict
    extra: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    built: "BuiltDiagram | None" = None

    @property
    def wall_time_s(self) -> float:
        return self.timing["simulation_s"]

    @property
    def travel(self) -> float:
        """Distance travelled by the controlled point until convergence [m] (paper Fig. 4a); a
        task that defines ``travel(poses)`` measures it itself (the IBVS camera's centre)."""
        task: Any = self.scenario.task
        own = getattr(task, "travel", None)
        if own is not None:
            return own(self.pose[: self.steps + 1])
        moves = self.move[: self.steps, : int(task.maths.position_size)]
        return float(np.sum(np.linalg.norm(moves, axis=1)))

    def errors(self) -> dict[str, np.ndarray]:
        """The task's named true errors of every row (distance, or position and angle)."""
        task: Any = self.scenario.task
        return task.errors(self.pose)


def build(scenario: "Scenario", meshcat: Any = None) -> "BuiltDiagram":
    """The diagram of ``scenario``, made by its task kind's factory
    (:meth:`partial_servo.scenario.registry.TaskKind.build`); returns a
    :class:`partial_servo.diagrams.loop.BuiltDiagram` whose ``done`` (the latest logged sample
    {name: vector} -> bool, for the monitor) and ``rows`` (logs, root context -> the record's
    rows) are the task's. ``meshcat``: a task that draws in Meshcat (the robot cell)."""
    kind = kind_of(scenario.task)
    if meshcat is not None:
        kind.require_meshcat("a Meshcat to draw in")
    return kind.build(scenario, meshcat)


class DiagramReuse:
    """Built diagrams (and their Simulators) kept for the next runs of the same key, for a caller
    that knows its runs of one key differ only in their task kind's ``resettable`` keys (a
    campaign's trial process: :func:`partial_servo.campaign.trial.run_trial` keys them by the
    base scenario and the overrides other than those: one key per variant). :func:`run` then
    sets the new values in a kept diagram (the kind's ``retarget``, e.g.
    :func:`partial_servo.cell.retarget.retarget_cell`) and starts from its default context
    again, instead of building: the same trajectories. A kind without ``retarget``, a new key,
    or a diagram the retarget refuses: built anew (and kept). At most ``capacity`` diagrams are
    kept, the least recently used dropped first (a campaign runs its variants in turn)."""

    def __init__(self, capacity=4):
        self.key = None
        self.capacity = int(capacity)
        self._kept = {}  # key -> (built, simulator), the least recently used first

    def keyed(self, key):
        """This object, for a run of ``key`` (any hashable value; None: no reuse)."""
        self.key = key
        return self

    def take(self, scenario, build_diagram):
        """(built, simulator, reused): the diagram kept for this key retargeted to ``scenario``
        where it can be, else ``build_diagram()`` and a new Simulator (kept where the kind can
        retarget)."""
        kind = kind_of(scenario.task)
        key = self.key
        kept = self._kept.pop(key, None) if key is not None else None
        if kept is not None and kind.retarget:
            from partial_servo.scenario import ScenarioError
            from partial_servo.scenario.registry import resolve

            built, simulator = kept
            try:
                retargeted = resolve(kind.retarget)(built, scenario)
            except ScenarioError:
                self._kept[key] = kept  # a refused draw leaves the diagram as it was
                raise
            if retargeted:
                self._kept[key] = kept
                return built, simulator, True
        built = build_diagram()
        simulator = Simulator(built.diagram)
        if kind.retarget and key is not None:
            self._kept[key] = (built, simulator)
            while len(self._kept) > self.capacity:
                del self._kept[next(iter(self._kept))]
        return built, simulator, False


def _restart(built, simulator):
    """Put a reused diagram's context back to its defaults at t = 0, its logs emptied."""
    from pydrake.systems.primitives import VectorLogSink

    context = simulator.get_mutable_context()
    context.SetTime(0.0)
    built.diagram.SetDefaultContext(context)
    for system in built.diagram.GetSystems():
        if isinstance(system, VectorLogSink):
            system.FindMutableLog(context).Clear()


def run(
    scenario: "Scenario",
    stop_at_convergence: bool = True,
    meshcat: Any = None,
    record: bool = False,
    progress: bool = False,
    realtime: bool = False,
    before_run: Callable[[], object] | None = None,
    record_html: object = None,
    reuse: DiagramReuse | None = None,
) -> RunRecord:
    """Simulate ``scenario`` with Drake's Simulator; return its :class:`RunRecord`.

    Args:
        scenario: a validated :class:`partial_servo.scenario.Scenario`.
        stop_at_convergence: stop at the first done step (else run ``stop.max_steps`` moves).
        meshcat: robot cell: a Meshcat to draw in; ``record``: record the run into Meshcat's
            animation and publish it at the end (the browser's replay controls;
            ``meshcat.StaticHtml()`` then holds it, for a self-contained file). Recorded
            without drawing each frame live unless ``realtime``.
        progress: show a progress bar of the looks (tqdm).
        realtime: pace the simulation at real time (for live viewing).
        before_run: called with no argument once the simulator is initialised (the viewer shows
            the start), before the first step: e.g. wait for a browser. Its time is not part of
            the timing, nor of the real-time pacing.
        record_html: the earlier name of ``record`` (kept for callers of version 0.1.0).
        reuse: a :class:`DiagramReuse` (with its key) whose kept diagram this run may reuse and
            keep (not with ``meshcat``). The record's ``built`` is then that diagram, which the
            next run of the key retargets.
    """
    if record_html is not None:
        record = record or bool(record_html)
    if scenario.cell.interface == "lcm":
        return run_over_lcm(scenario, stop_at_convergence, meshcat, record, progress)
    start = time.perf_counter()
    if reuse is not None and meshcat is None:
        built, simulator, reused = reuse.take(scenario, lambda: build(scenario))
        if reused:
            _restart(built, simulator)
    else:
        built = build(scenario, meshcat)
        simulator = Simulator(built.diagram)
    if built.restart is not None:  # the task's own start of every run (the cell's fresh renderer)
        built.restart(simulator.get_mutable_context())
    diagram = built.diagram
    ApplySimulatorConfig(scenario.simulator, simulator)
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    context = simulator.get_mutable_context()
    if meshcat is not None and record:
        meshcat.StartRecording(set_visualizations_while_recording=bool(realtime))
    period, offset = scenario.camera.period, built.sample_offset
    logger_contexts = [(logger, logger.GetMyContextFromRoot(context)) for logger in built.loggers.values()]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=scenario.stop.max_steps, desc="look-and-move", unit="look")

    sampled = [-1]  # the last step sampled

    def monitor(root_context):
        # The monitor runs after each simulator step, before the discrete updates due at that
        # time: at t_j + sample_offset every signal belongs to step j. Sample it once, then
        # judge the sample.
        t = root_context.get_time() - offset
        j = round(t / period)
        if abs(t - j * period) > 1e-9 * max(1.0, j * period) or j <= sampled[0]:
            return EventStatus.DidNothing()
        sampled[0] = j
        for logger, logger_context in logger_contexts:
            logger.ForcedPublish(logger_context)
        if bar is not None:
            bar.update(j - bar.n)
        sample = {
            name: logger.GetLog(logger_context).data()[:, -1]
            for (name, logger), (_, logger_context) in zip(built.loggers.items(), logger_contexts)
        }
        if stop_at_convergence and built.done(sample):
            return EventStatus.ReachedTermination(diagram, "done")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    built_at, waited = time.perf_counter(), 0.0
    # Log lines go through tqdm while the bar is shown, so that they do not split its line.
    with logging_redirect_tqdm() if bar is not None else contextlib.nullcontext():
        simulator.Initialize()
        if built.initialized is not None:  # e.g. Meshcat markers: the visualizer clears its tree in Initialize
            built.initialized(context)
        if before_run is not None:
            waiting = time.perf_counter()
            before_run()
            waited = time.perf_counter() - waiting
            simulator.ResetStatistics()  # the real-time pacing starts now
        simulator.AdvanceTo(scenario.stop.max_steps * period + offset)
    simulated_at = time.perf_counter()
    if bar is not None:
        bar.total = bar.n  # a run that stopped early ends its bar at 100 %
        bar.refresh()
        bar.close()
    if meshcat is not None and record:
        meshcat.StopRecording()
        meshcat.PublishRecording()

    logs = {name: logger.FindLog(context).data().T.copy() for name, logger in built.loggers.items()}
    timing = {
        "build_s": built_at - start,
        "simulation_s": simulated_at - built_at - waited,
        "simulated_time_s": float(context.get_time()),
    }
    return make_record(scenario, built, logs, context, timing, stop_at_convergence)


def run_over_lcm(
    scenario: "Scenario",
    stop_at_convergence: bool = True,
    meshcat: Any = None,
    record: bool = False,
    progress: bool = False,
    lcm_events: Any = None,
) -> RunRecord:
    """:func:`run` with ``cell.interface: lcm``: the station and the controller as two Diagrams
    over LCM in lock step (:func:`partial_servo.cell.lockstep.run`). ``lcm_events``: a list that
    receives every message on the bus [(utime, channel, bytes)] (``--lcm-log``, ``--ros2-bag``)."""
    from partial_servo.cell import lockstep

    if meshcat is not None and record:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    cell, logs, roots, timing, events = lockstep.run(
        scenario, stop_at_convergence, meshcat, progress, record_events=lcm_events is not None
    )
    if meshcat is not None and record:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    if lcm_events is not None:
        lcm_events.extend(events)
    result = make_record(scenario, cell.built, logs, roots, timing, stop_at_convergence)
    result.built.extras["lcm_cell"] = cell
    return result


def make_record(scenario, built, logs, context, timing, stop_at_convergence):
    """The :class:`RunRecord` of a run's logs ({name: (rows, width)}) and its root context
    (or, for the LCM seam, the tuple of the two sides' root contexts)."""
    rows, extra, summary, done_rows = built.rows(logs, context)
    done_at = np.flatnonzero(done_rows)
    finished = done_at.size > 0
    steps = int(done_at[0]) if finished else scenario.stop.max_steps
    count = steps + 1 if finished and stop_at_convergence else rows["pose"].shape[0]
    converged = bool(summary.pop("converged", finished))
    timing["real_time_factor"] = timing["simulated_time_s"] / max(timing["simulation_s"], 1e-12)
    record = RunRecord(
        scenario=scenario,
        step=np.arange(count),
        pose=rows["pose"][:count],
        pose_error=rows["pose"][:count] - scenario.task.goal_pose(),
        theta=rows["theta"][:count],
        image_error=rows["image_error"][:count],
        valid=rows["valid"][:count],
        move=rows["move"][:count],
        camera_step=rows["camera_step"][:count],
        converged=converged,
        steps=steps,
        timing=timing,
        extra={key: value[:count] for key, value in extra.items()},
        summary=summary,
        built=built,
    )
    _logger.debug(
        "%s: %s after %d steps (%.3f s simulation)",
        kind_of(scenario.task).name,
        "done" if finished else "not done",
        steps,
        timing["simulation_s"],
    )
    return record


def controller_jacobians(record: RunRecord) -> list[np.ndarray]:
    """The controller's weak-perspective Jacobians J_j of the moves made (steps 0..steps-1),
    stacked over the views measured at each step; a (0, p) array where none was. For Theorem
    1's spanning check. A run that logged the Jacobians its controller was fed
    (``record.extra["jacobian"]``, row-major: the IBVS interaction matrices) gives those."""
    law = record.scenario.controller_parameters()
    count = min(record.steps, record.step.size)
    if "jacobian" in record.extra:
        size = (law.task.error_size, law.task.pose_size)
        valid = record.valid.reshape(record.step.size, -1)[:, 0]
        return [
            np.reshape(record.extra["jacobian"][j], size) if valid[j] else np.zeros((0, size[1])) for j in range(count)
        ]
    # The angle the controller believed (camera.step_error: the commanded one, not the true one).
    theta = record.extra.get("theta_commanded", record.theta).reshape(record.step.size, -1)
    valid = record.valid.reshape(record.step.size, -1)
    jacobians = []
    for j in range(count):
        rows = [law.task.weak_jacobian(theta[j, i], law.k) for i in range(theta.shape[1]) if valid[j, i]]
        jacobians.append(np.concatenate(rows, axis=0) if rows else np.zeros((0, law.task.pose_size)))
    return jacobians
