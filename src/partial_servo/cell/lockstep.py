"""The station and the controller as two Diagrams that talk only over LCM
(:mod:`partial_servo.cell.lcm_interface`), stepped in lock step by two Simulators
(``cell.interface: lcm``), and the recording of what crossed the wire.

In the one Diagram the plant's step is an unrestricted update, which Drake makes before the
discrete updates due at the same instant: the controller's updates of t_k (the image's
measurement, the force rule) read the state the plant reached in its step at t_k. One plant
step k (t_k = k h) of the lock step keeps that order::

    (the controller stands at t_k: its commands of t_k published, its updates of t_k due)
    lcm.HandleSubscriptions          the commands reach the station's subscribers
    station.AdvanceTo(t_k + 3h/4)    the plant steps at t_k on them; at t_k + h/2 the station
                                     publishes the sensors of the state it reached (and the
                                     camera's image when t_k is a look)
    lcm.HandleSubscriptions          the sensors reach the controller's subscribers, which take
                                     them in at once (:func:`take_in`)
    controller.AdvanceTo(t_{k+1})    its updates of t_k, its look's at t_k + h/2, its commands of
                                     t_{k+1} published (Drake's Simulator handles the publish
                                     events at the time it stops at and leaves that time's
                                     updates to the next call)

The station never stops at an instant where it has an event; the controller stops at t_{k+1}
(and at a look's t_j + h/2, to sample it) with the same floating-point expression as Drake's
periodic event times (offset + n period). So each side reads at each instant what the one Diagram
(:func:`partial_servo.cell.diagram.build_cell_diagram`) reads there: the same run, to round-off
(``tests/test_lcm.py``). The looks are sampled, and the run stopped, as the pipeline's monitor
does (:func:`partial_servo.pipeline.run`).
"""

import logging
import time
from dataclasses import dataclass, field

from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from partial_servo.cell.arm_kinematics import ArmKinematics
from partial_servo.cell.diagram import (
    add_controller_loggers,
    add_station_observers,
    cell_built,
    check_start_free,
    start_joints,
)
from partial_servo.cell.lcm_interface import add_controller_side, add_station_side, make_lcm

_logger = logging.getLogger(__name__)


@dataclass
class LcmCell:
    """The two sides of a cell built for the LCM seam: each its Diagram and :class:`Side`, the
    bus, and the outcome's :class:`partial_servo.diagrams.loop.BuiltDiagram` over both
    (``built.diagram`` the station's; its loggers in either)."""

    lcm: object
    station: object
    controller: object
    built: object
    station_loggers: dict = field(default_factory=dict)
    controller_loggers: dict = field(default_factory=dict)


def build_lcm_cell(scenario, lcm, meshcat=None, render_window=True):
    """Build the station's and the controller's Diagrams on the bus ``lcm`` (a DrakeLcm), with
    the cell diagram's loggers and outcome (:func:`partial_servo.cell.diagram.cell_built`)."""
    q0, reference = start_joints(scenario)
    station_builder, controller_builder = DiagramBuilder(), DiagramBuilder()
    station = add_station_side(station_builder, scenario, q0, lcm, meshcat, render_window, reference)
    cell = station.handles
    kinematics = ArmKinematics(cell.plant, cell.models, cell.params.p_WT)
    station_loggers, traces = add_station_observers(station_builder, scenario, station.inner, cell, kinematics, meshcat)
    controller = add_controller_side(controller_builder, scenario, lcm, labels=(cell.rod_label(), cell.pipe_label()))
    controller_loggers, phase_trace = add_controller_loggers(controller_builder, scenario, controller.inner)
    station.diagram = station_builder.Build()
    station.diagram.set_name("station_lcm")
    controller.diagram = controller_builder.Build()
    controller.diagram.set_name("controller_lcm")
    check_start_free(scenario, cell)
    systems = {
        **controller.handles.systems,
        "station": station.inner,
        "controller": controller.inner,
        "contact_monitor": traces.pop("contact"),
    }
    built = cell_built(
        scenario,
        station.diagram,
        systems,
        {**station_loggers, **controller_loggers},
        cell,
        kinematics,
        q0,
        controller.handles,
        {**traces, "phase_trace_logger": phase_trace},
        meshcat,
    )
    built.extras["controller_diagram"] = controller.diagram
    return LcmCell(lcm, station, controller, built, station_loggers, controller_loggers)


class Recorder:
    """Every message on the bus, with the simulated time it was published at: ``events``
    [(utime [us], channel, bytes)] (the LCM log's events; :mod:`partial_servo.cell.recording`
    writes them) where ``record``, and each also published on ``mirror`` (a DrakeLcm: a lab
    network's bus, for lcm-spy) where given."""

    def __init__(self, lcm, record=True, mirror=None):
        self.events, self.now, self.record, self.mirror = [], 0.0, record, mirror
        lcm.SubscribeAllChannels(self._handle)

    def _handle(self, channel, data):
        if self.record:
            self.events.append((int(round(self.now * 1e6)), channel, bytes(data)))
        if self.mirror is not None:
            self.mirror.Publish(channel, data, self.now)


def publish_now(side, context):
    """Force each LCM publisher of ``side`` to publish now (the station's sensors of the start)."""
    for publisher in side.publishers.values():
        publisher.ForcedPublish(publisher.GetMyContextFromRoot(context))


def take_in(side, context):
    """Copy each LCM subscriber of ``side`` that received a new message into ``context`` now
    (Drake's forced unrestricted update of an LcmSubscriberSystem), so that the events already
    due at this instant read it (the controller's updates of t_k read the sensors of the
    station's step at t_k). A subscriber with nothing new is left alone (copying a Python
    message again would deep-copy it: a whole image)."""
    counts = side.taken
    for channel, subscriber in side.subscribers.items():
        received = subscriber.WaitForMessage(-1)  # its count now (-1: never blocks)
        if counts.get(channel) != received:
            subscriber.ExecuteForcedEvents(subscriber.GetMyMutableContextFromRoot(context))
            counts[channel] = received


def run(scenario, stop_at_convergence=True, meshcat=None, progress=False, record_events=False):
    """Simulate ``scenario``'s cell as two Diagrams over LCM in lock step (the module's
    docstring); return (LcmCell, logs {name: (rows, width)}, root contexts (station's,
    controller's), timing dict, recorded events or None).

    The two exchange on a private ``memq://`` bus: in one process, a multicast bus would add
    nothing but lost fragments of the images and other processes' messages. Where
    ``cell.lcm_url`` names another bus, every message is also published there as it passes (a
    lab's lcm-spy can watch the run)."""
    start = time.perf_counter()
    lcm = DrakeLcm("memq://")
    mirror = None if scenario.cell.lcm_url.startswith("memq://") else make_lcm(scenario.cell.lcm_url)
    recorder = Recorder(lcm, record_events, mirror) if (record_events or mirror is not None) else None
    cell = build_lcm_cell(scenario, lcm, meshcat)
    built = cell.built
    station_sim, controller_sim = Simulator(cell.station.diagram), Simulator(cell.controller.diagram)
    for simulator in (station_sim, controller_sim):
        ApplySimulatorConfig(scenario.simulator, simulator)
    station_context, controller_context = station_sim.get_mutable_context(), controller_sim.get_mutable_context()
    built.cell.fresh_renderer(station_context)  # as the one Diagram's run (Cell.fresh_renderer)
    roots = (station_context, controller_context)
    h, period = scenario.task.plant.time_step, scenario.camera.period
    steps_per_look = int(round(period / h))
    loggers = [(logger, logger.GetMyContextFromRoot(station_context)) for logger in cell.station_loggers.values()]
    loggers += [
        (logger, logger.GetMyContextFromRoot(controller_context)) for logger in cell.controller_loggers.values()
    ]
    names = list(cell.station_loggers) + list(cell.controller_loggers)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=scenario.stop.max_steps, desc="look-and-move (lcm)", unit="look")

    def pump(now):
        if recorder is not None:
            recorder.now = now
        while lcm.HandleSubscriptions(0) > 0:
            pass

    built_at = time.perf_counter()
    # The start: the station's sensors of the start state, then the controller's
    # initialisation (it reads them) and its first command, then the station's initialisation.
    publish_now(cell.station, station_context)
    pump(0.0)
    controller_sim.Initialize()
    pump(0.0)
    station_sim.Initialize()
    if built.initialized is not None:
        built.initialized(station_context)
    last_k = scenario.stop.max_steps * steps_per_look
    for k in range(last_k + 1):
        t = k * h
        station_sim.AdvanceTo(t + 0.75 * h)  # the plant's step at t_k; the sensors at t_k + h/2
        pump(t + 0.5 * h)
        take_in(cell.controller, controller_context)
        if k % steps_per_look == 0:  # a look: sample it as the pipeline's monitor does
            j = k // steps_per_look
            controller_sim.AdvanceTo(0.5 * h + j * period)  # the look's updates are due then
            for logger, context in loggers:
                logger.ForcedPublish(context)
            if bar is not None:
                bar.update(j - bar.n)
            sample = {name: logger.GetLog(context).data()[:, -1] for name, (logger, context) in zip(names, loggers)}
            if (stop_at_convergence and built.done(sample)) or k == last_k:
                break
        controller_sim.AdvanceTo((k + 1) * h)  # the commands of t_{k+1}; its updates then are due
        pump((k + 1) * h)
    simulated_at = time.perf_counter()
    if bar is not None:
        bar.total = bar.n
        bar.refresh()
        bar.close()
    logs = {name: logger.GetLog(context).data().T.copy() for name, (logger, context) in zip(names, loggers)}
    timing = {
        "build_s": built_at - start,
        "simulation_s": simulated_at - built_at,
        "simulated_time_s": t + 0.5 * h,  # the last look's sample, as the pipeline's
    }
    return cell, logs, roots, timing, (recorder.events if record_events else None)


# partial-servo controller: how long a look waits for its image once the joints are in [s].
IMAGE_WAIT = 1.0


class Silence(RuntimeError):
    """The other side stopped talking (``partial-servo station`` / ``controller``)."""


class ChannelWatch:
    """The latest ``utime`` heard on each of ``channels`` of ``lcm`` (a raw subscription beside
    the Diagram's subscribers), and waiting for them with a wall-clock timeout."""

    def __init__(self, lcm, channels):
        from partial_servo.cell.recording import decode

        self.lcm, self.latest = lcm, {channel: None for channel in channels}
        self.heard = 0

        def handler(data, channel):
            message = decode(channel, data)
            stamp = getattr(message, "utime", None)
            if stamp is None:
                stamp = message.header.utime if hasattr(message, "header") else message.timestamp
            self.latest[channel] = int(stamp)
            self.heard += 1

        for channel in channels:
            lcm.Subscribe(channel, lambda data, channel=channel: handler(data, channel))

    def wait(self, until, timeout, channels=None, what="a message", on_wait=None):
        """Handle the bus until every one of ``channels`` (default all) was heard at a time >=
        ``until`` [us]; :class:`Silence` after ``timeout`` [s] of wall clock without it.
        ``on_wait``: called about every half second while waiting (e.g. to publish again)."""
        channels = list(self.latest) if channels is None else channels
        start = last = time.monotonic()
        while not all(self.latest[c] is not None and self.latest[c] >= until for c in channels):
            if time.monotonic() - start > timeout:
                silent = [c for c in channels if self.latest[c] is None or self.latest[c] < until]
                raise Silence(f"no {what} on {', '.join(silent)} for {timeout:g} s")
            self.lcm.HandleSubscriptions(50)
            if on_wait is not None and time.monotonic() - last > 0.5:
                on_wait()
                last = time.monotonic()


def _inserted(scenario, cell, kinematics, context):
    """Whether the rod's end is ``task.insertion_depth`` down the pipe (the station's truth)."""
    from partial_servo.cell.outcome import insertion_geometry

    q = cell.plant.GetPositions(cell.plant.GetMyContextFromRoot(context))[cell.arm_position_indices()]
    tip_W, axis_W = kinematics.tip_and_axis_W(q)
    return insertion_geometry(scenario.task, tip_W, axis_W)[0] >= scenario.task.insertion_depth


def run_station(scenario, timeout=10.0, meshcat=None):
    """``partial-servo station``: the simulated station alone on ``cell.lcm_url``, in step with
    the commands it receives: it publishes its sensors (the start's again every half second
    until the controller's first command), then at each plant step waits for the controller's
    command of that step. It ends after ``stop.max_steps`` looks, once the rod's end is
    ``task.insertion_depth`` deep, or when no command came for ``timeout`` [s] (:class:`Silence`
    if none ever came). Returns (steps run, the reason it ended)."""
    from partial_servo.cell.lcm_interface import ARM_COMMAND, TABLE_COMMAND, add_station_side, utime

    lcm = make_lcm(scenario.cell.lcm_url)
    q0, reference = start_joints(scenario)
    builder = DiagramBuilder()
    side = add_station_side(builder, scenario, q0, lcm, meshcat, True, reference)
    side.diagram = builder.Build()
    cell = side.handles
    check_start_free(scenario, cell)
    kinematics = ArmKinematics(cell.plant, cell.models, cell.params.p_WT)
    watch = ChannelWatch(lcm, (ARM_COMMAND, TABLE_COMMAND))
    simulator = Simulator(side.diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    cell.fresh_renderer(context)  # as the one Diagram's run (Cell.fresh_renderer)
    h, period = scenario.task.plant.time_step, scenario.camera.period
    steps_per_look = int(round(period / h))
    publish_now(side, context)
    _logger.info("the station publishes on %s; waiting for the controller's first command", scenario.cell.lcm_url)
    watch.wait(0, timeout, what="command", on_wait=lambda: publish_now(side, context))
    simulator.Initialize()
    last_k = scenario.stop.max_steps * steps_per_look
    for k in range(last_k + 1):
        simulator.AdvanceTo(k * h + 0.75 * h)
        if k % steps_per_look == 0 and _inserted(scenario, cell, kinematics, context):
            return k, f"the rod's end is {1000 * scenario.task.insertion_depth:g} mm deep"
        if k == last_k:
            break
        try:
            watch.wait(utime((k + 1) * h), timeout, what=f"command of t = {(k + 1) * h:.2f} s")
        except Silence as silence:
            _logger.warning("the station stops: the controller stopped talking (%s)", silence)
            return k, "the controller stopped talking"
    return last_k, f"stop.max_steps = {scenario.stop.max_steps} looks"
