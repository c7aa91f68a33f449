"""The controller's side alone on recorded sensor messages (``partial-servo replay``): open loop,
what it would have commanded, beside what was recorded.

The sensor messages of a recording (an LCM log or a ROS 2 bag, :mod:`partial_servo.cell.recording`)
are published, in their time order, on a private in-process bus (``memq://``) to the controller's
side (:func:`partial_servo.cell.lcm_interface.add_controller_side`), stepped as in the lock step
(:mod:`partial_servo.cell.lockstep`): before its updates of t_k it takes in every sensor message
recorded up to t_k + h/2. What it publishes on the command channels is kept, and set beside the
recorded commands of the same ``utime``. A recording of a lock-stepped run is replayed exactly
(``tests/test_lcm.py``): the controller is a deterministic function of its sensor messages.

Outputs (:func:`partial_servo.report.replay_outputs.write_replay`): ``replay.csv`` (one row per
command: its time, the replayed and the recorded arm and table commands, their largest
difference, and the controller's image error, valid flag, stage, and estimate and covariance
where the estimator runs)
and ``replay.png`` (the two side by side).
"""

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from partial_servo.cell.lcm_interface import (
    ARM_COMMAND,
    ARM_STATUS,
    CAMERA,
    SENSOR_CHANNELS,
    TABLE_COMMAND,
    TABLE_STATUS,
    InterfaceError,
    add_controller_side,
    check_image_array,
    image_pixel_format,
    make_lcm,
)
from partial_servo.cell.lockstep import IMAGE_WAIT, ChannelWatch, Silence, take_in
from partial_servo.cell.recording import command_events, decode, sensor_events, shift_times

_logger = logging.getLogger(__name__)


@dataclass
class ReplayResult:
    """A replay: per command step i (its time ``t[i]`` [s]), the replayed and the recorded
    commands {"arm_position", "arm_velocity", "arm_torque": (m, n), "table_position": (m, 1)}
    (NaN where the recording has none), the controller's ``signals`` then {name: (m, width)},
    and the timing."""

    t: np.ndarray
    replayed: dict
    recorded: dict
    signals: dict
    joint_names: list
    timing: dict = field(default_factory=dict)
    images: int = 0

    def max_difference(self):
        """The largest |replayed - recorded| over every command the recording holds."""
        values = [np.nanmax(np.abs(self.replayed[k] - self.recorded[k]), initial=0.0) for k in self.replayed]
        return float(max(values))

    def compared(self):
        """How many command steps have a recorded command to compare with."""
        return int(np.sum(~np.isnan(self.recorded["arm_position"][:, 0])))


def command_values(channel, message):
    """{name: values} of a command message (the arm's lcmt_panda_command, the table's lcmt_iiwa_command)."""
    if channel == ARM_COMMAND:
        return {
            "arm_position": np.array(message.joint_position),
            "arm_velocity": np.array(message.joint_velocity),
            "arm_torque": np.array(message.joint_torque),
        }
    return {"table_position": np.array(message.joint_position)}


def check_recording(scenario, events, n, source):
    """Refuse (:class:`InterfaceError`, one line) a recording that is not of ``scenario``'s cell:
    a sensor channel missing, a joint count or an image that is not the scenario's."""
    channels = {channel for _, channel, _ in events}
    missing = [channel for channel in SENSOR_CHANNELS if channel not in channels]
    if missing:
        raise InterfaceError(
            f"{source}: not a recording of this cell: no {', '.join(missing)} "
            f"(it has {', '.join(sorted(channels)) or 'no channel'})"
        )
    seen = set()
    for _, channel, data in events:
        if channel in seen or channel not in (ARM_STATUS, TABLE_STATUS, CAMERA, ARM_COMMAND, TABLE_COMMAND):
            continue
        seen.add(channel)
        message = decode(channel, data)
        if channel == CAMERA:
            check_image_array(message, (scenario.task.width, scenario.task.height), image_pixel_format(scenario))
            continue
        count = message.num_joint_position if channel == ARM_COMMAND else message.num_joints
        expected = n if channel in (ARM_STATUS, ARM_COMMAND) else 1
        if count != expected:
            what = "arm" if expected == n else "turntable"
            raise InterfaceError(
                f"{source}: {channel} carries {count} joints, but the scenario's {what} has {expected} "
                "(a recording of another cell?)"
            )


class ControllerSide:
    """The controller's side alone on the bus ``lcm`` (a DrakeLcm), stepped as in the lock step
    (:mod:`partial_servo.cell.lockstep`), keeping what it publishes on the command channels and
    its signals at each command: for :func:`replay` (its sensors from a recording) and
    ``partial-servo controller`` (from a station or a real cell). The caller brings the sensor
    messages onto the bus before :meth:`start` and before each :meth:`step`."""

    def __init__(self, scenario, lcm):
        builder = DiagramBuilder()
        self.side = add_controller_side(builder, scenario, lcm, labels=render_labels(scenario))
        self.side.diagram = builder.Build()
        self.lcm, self.h = lcm, scenario.task.plant.time_step
        self.n = self.side.handles.kinematics.size
        self.simulator = Simulator(self.side.diagram)
        ApplySimulatorConfig(scenario.simulator, self.simulator)
        self.context = self.simulator.get_mutable_context()
        self.published, self.now = [], 0.0
        for channel in (ARM_COMMAND, TABLE_COMMAND):
            lcm.Subscribe(channel, lambda data, channel=channel: self.published.append((self.now, channel, data)))
        self.signals = SignalLog(self.side)

    def pump(self):
        while self.lcm.HandleSubscriptions(0) > 0:
            pass

    def start(self):
        """Initialise on the start's sensors (received by now): the first command, at t = 0."""
        self.pump()
        self.simulator.Initialize()
        self.pump()
        self.signals.sample(self.context)

    def step(self, k):
        """Take in the sensors of the plant's step at t_k, then advance to t_{k+1} (its command)."""
        self.pump()
        take_in(self.side, self.context)
        self.now = (k + 1) * self.h
        self.simulator.AdvanceTo((k + 1) * self.h)
        self.pump()
        self.signals.sample(self.context)

    def result(self, recorded=None):
        """The :class:`ReplayResult` of the commands published so far (beside ``recorded``)."""
        return self.signals.result(self.published, recorded or {}, self.side.handles)


def replay(scenario, events, source="the recording", progress=False):
    """Run the controller's side of ``scenario`` on the sensor messages of ``events`` [(time
    [us], channel, bytes)], open loop; return a :class:`ReplayResult`."""
    start = time.perf_counter()
    lcm = DrakeLcm("memq://")  # a private bus: nothing leaves the process
    controller = ControllerSide(scenario, lcm)
    check_recording(scenario, events, controller.n, source)
    h = scenario.task.plant.time_step
    start_time = min(stamp for stamp, channel, _ in events if channel in SENSOR_CHANNELS)
    if start_time != 0:  # a real cell's clock: replayed from its first sensor message
        _logger.info("%s starts at t = %.6f s: replayed from t = 0", source, start_time * 1e-6)
        events = shift_times(events, -start_time)
    sensors = sensor_events(events)
    recorded = {}  # by the commands' own utime (a real recording's receive times are not theirs)
    for _, channel, data in command_events(events):
        message = decode(channel, data)
        recorded.setdefault(int(message.utime), {}).update(command_values(channel, message))
    fed = 0

    def feed(until):
        """Publish the sensor messages recorded up to ``until`` [us]."""
        nonlocal fed
        while fed < len(sensors) and sensors[fed][0] <= until:
            _, channel, data = sensors[fed]
            lcm.Publish(channel, data)
            fed += 1

    built_at = time.perf_counter()
    # The start: every sensor's first message (a free-running cell's channels start apart).
    firsts = {}
    for stamp, channel, _ in sensors:
        firsts.setdefault(channel, stamp)
    feed(max(firsts.values()))
    controller.start()
    steps = int(math.floor((sensors[-1][0] * 1e-6) / h + 0.5)) + 1
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="replay", unit="step")
    for k in range(steps):
        feed(int(round((k + 0.5) * h * 1e6)))
        controller.step(k)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    replayed_at = time.perf_counter()
    result = controller.result(recorded)
    result.images = sum(1 for _, channel, _ in sensors if channel == CAMERA)
    result.timing = {"build_s": built_at - start, "replay_s": replayed_at - built_at}
    return result


def render_labels(scenario):
    """The label measurement's (tool, part) render labels: their bodies' indices, the same in a
    plant of the cell's models alone as in the station's (``tests/test_lcm.py``)."""
    from partial_servo.cell.cell_models import control_plant

    _, models = control_plant(scenario)
    return int(models.tool_body.index()), int(models.part_body.index())


class SignalLog:
    """The controller's signals at each command step (image error, valid, stage, and the
    estimator's estimate, covariance and confident flag where it runs), for ``replay.csv``."""

    NAMES = ("image_error", "valid", "stage", "estimate", "covariance", "confident")

    def __init__(self, side):
        self.side = side
        self.ports = {name: side.inner.GetOutputPort(name) for name in self.NAMES if side.inner.HasOutputPort(name)}
        self.rows = {name: [] for name in self.ports}

    def sample(self, root_context):
        context = self.side.inner.GetMyContextFromRoot(root_context)
        for name, port in self.ports.items():
            self.rows[name].append(np.array(port.Eval(context)))

    def result(self, published, recorded, controller):
        """The :class:`ReplayResult` of the commands ``published`` [(t [s], channel, bytes)]
        beside ``recorded`` {utime: {name: values}}."""
        by_time = {}
        for _, channel, data in published:
            message = decode(channel, data)
            by_time.setdefault(int(message.utime), {}).update(command_values(channel, message))
        stamps = sorted(by_time)
        n = controller.kinematics.size
        widths = {"arm_position": n, "arm_velocity": n, "arm_torque": n, "table_position": 1}
        replayed = {name: np.full((len(stamps), width), np.nan) for name, width in widths.items()}
        recorded_rows = {name: np.full((len(stamps), width), np.nan) for name, width in widths.items()}
        for i, stamp in enumerate(stamps):
            for name, values in by_time[stamp].items():
                replayed[name][i] = values
            for name, values in recorded.get(stamp, {}).items():
                if len(values) == widths[name]:
                    recorded_rows[name][i] = values
        rows = {name: np.array(values[: len(stamps)]) for name, values in self.rows.items()}
        names = [joint.name() for joint in controller.models.joints]
        return ReplayResult(np.array(stamps) * 1e-6, replayed, recorded_rows, rows, names)


def collect(side):
    """A :class:`SignalLog` of ``side``'s controller."""
    return SignalLog(side)


def run_controller(scenario, timeout=10.0):
    """``partial-servo controller``: the controller's side alone on ``cell.lcm_url``, in step
    with the sensor messages it receives (the station's or a real cell's driver in lock step):
    it waits for the start's sensors, then at each plant step for the sensors of that step (and
    the image at a look). It ends after ``stop.max_steps`` looks, or when no sensor message came
    for ``timeout`` [s] (:class:`Silence` if none ever came). Returns (what it commanded: a
    :class:`partial_servo.cell.replay.ReplayResult` with no recorded commands, why it ended)."""
    from partial_servo.cell.lcm_interface import WRIST, utime

    lcm = make_lcm(scenario.cell.lcm_url)
    controller = ControllerSide(scenario, lcm)
    watch = ChannelWatch(lcm, SENSOR_CHANNELS)
    h, steps_per_look = controller.h, int(round(scenario.camera.period / controller.h))
    _logger.info("the controller listens on %s; waiting for the station's sensors", scenario.cell.lcm_url)
    watch.wait(0, timeout, what="sensor message")
    controller.start()
    ended = f"stop.max_steps = {scenario.stop.max_steps} looks"
    for k in range(scenario.stop.max_steps * steps_per_look):
        until = utime(k * h + 0.5 * h)
        try:
            watch.wait(until, timeout, [ARM_STATUS, TABLE_STATUS, WRIST], what=f"sensor message of t = {k * h:.2f} s")
        except Silence as silence:
            _logger.warning("the controller stops: the station stopped talking (%s)", silence)
            ended = "the station stopped talking"
            break
        if k % steps_per_look == 0:  # a look's image: a lost one costs that look, not the run
            try:
                watch.wait(until, min(timeout, IMAGE_WAIT), [CAMERA], what="image")
            except Silence:
                pass  # the measurement finds the image stale: no move this look
        controller.step(k)
    return controller.result(), ended
