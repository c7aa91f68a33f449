"""The robot cell over Drake's LCM messages (``cell.interface: lcm``): the station's sensors
published on LCM channels, the controller's commands subscribed, and the controller's side the
other way round, so that the two can run as two Diagrams, in two processes, or against a real
cell's driver (docs/HARDWARE.md).

The channels (:data:`CHANNELS`; ``n`` the arm's joints, h ``task.plant.time_step``, T
``camera.period``)::

    station -> controller
      PARTIAL_SERVO_CAMERA        lcmt_image_array   every T, at t_j + h/2   rgba8 colour (label16i: the label
                                                                             measurement), uncompressed
      PARTIAL_SERVO_ARM_STATUS    lcmt_iiwa_status   every h, at t_k + h/2   n joints [rad, rad/s, N m]
      PARTIAL_SERVO_TABLE_STATUS  lcmt_iiwa_status   every h, at t_k + h/2   1 joint, the turntable [rad]
      PARTIAL_SERVO_WRIST         lcmt_force_torque  every h, at t_k + h/2   [N, N m] in the sensor's frame
    controller -> station
      PARTIAL_SERVO_ARM_COMMAND   lcmt_panda_command every h, at t_k         position, velocity, torque
                                                                             feed-forward (n each) [rad, rad/s, N m]
      PARTIAL_SERVO_TABLE_COMMAND lcmt_iiwa_command  every h, at t_k         1 joint [rad]

Each message carries its time (``utime``, ``timestamp``: microseconds of simulated or real
time): a sensor's is its capture time. The station publishes its sensors half a plant step after
each step (the state the plant reached), the controller its commands at each step, which the
plant's step of that instant reads (the image of the look at t_j is the one stamped t_j + h/2):
so the two Diagrams stepped in lock step (:mod:`partial_servo.cell.lockstep`)
see the same values at the same instants as the one Diagram (:func:`partial_servo.cell.diagram.build_cell_diagram`).

Drake's own systems do the work: ``LcmPublisherSystem`` / ``LcmSubscriberSystem``,
``ImageToLcmImageArrayT`` / ``LcmImageArrayToImages``, ``IiwaStatusSender`` /
``IiwaStatusReceiver``, ``IiwaCommandSender`` / ``IiwaCommandReceiver``, ``PandaCommandSender`` /
``PandaCommandReceiver``; the wrist's ``lcmt_force_torque`` has no Drake sender, so
:class:`WrenchSender` and :class:`WrenchReceiver` are here, and :class:`ImageStamp` reads an
image array's capture time and checks its size. :class:`CommandHold` is the controller's safe
stop: a sensor silent for longer than ``cell.sensor_timeout`` and the last command is held.
"""

import logging
from dataclasses import dataclass, field

import numpy as np
from drake import (
    lcmt_force_torque,
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_image,
    lcmt_image_array,
    lcmt_panda_command,
)
from pydrake.common.value import AbstractValue
from pydrake.manipulation import (
    IiwaCommandReceiver,
    IiwaCommandSender,
    IiwaControlMode,
    IiwaStatusReceiver,
    IiwaStatusSender,
    PandaCommandReceiver,
    PandaCommandSender,
    PandaControlMode,
)
from pydrake.systems.framework import LeafSystem
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.systems.sensors import ImageLabel16I, ImageToLcmImageArrayT, LcmImageArrayToImages, PixelType

from partial_servo.cell.controller import CAPTURE_INPUT, LABEL_INPUT, build_controller
from partial_servo.cell.station import build_station
from partial_servo.systems.caching import weakly

_logger = logging.getLogger(__name__)

CAMERA = "PARTIAL_SERVO_CAMERA"
ARM_STATUS = "PARTIAL_SERVO_ARM_STATUS"
TABLE_STATUS = "PARTIAL_SERVO_TABLE_STATUS"
WRIST = "PARTIAL_SERVO_WRIST"
ARM_COMMAND = "PARTIAL_SERVO_ARM_COMMAND"
TABLE_COMMAND = "PARTIAL_SERVO_TABLE_COMMAND"
SENSOR_CHANNELS = (CAMERA, ARM_STATUS, TABLE_STATUS, WRIST)
COMMAND_CHANNELS = (ARM_COMMAND, TABLE_COMMAND)
# The arm command's control mode: a position, a velocity and a torque feed-forward per joint.
ARM_CONTROL_MODE = int(PandaControlMode.kPosition) | int(PandaControlMode.kVelocity) | int(PandaControlMode.kTorque)


class InterfaceError(ValueError):
    """A message that does not fit the scenario (its joints, its image size) or a bad log."""


@dataclass(frozen=True)
class Channel:
    """One row of the channel table (docs/HARDWARE.md)."""

    name: str
    message: type
    source: str  # "station" or "controller"
    rate: str
    content: str


def channel_table(scenario):
    """The channels of ``scenario``'s cell (:class:`Channel` rows), with its joint count, rates
    and image."""
    task, camera = scenario.task, scenario.camera
    from partial_servo.cell.cell_models import control_plant

    n = len(task.station.arm.joints) if task.station.arm.joints else len(control_plant(scenario)[1].joints)
    h, period = task.plant.time_step, camera.period
    image = "label16i (the label measurement)" if camera.cell_image == "label" else "rgba8"
    step = f"every {h:g} s (the plant step), at t_k + {h / 2:g} s"
    return [
        Channel(
            CAMERA,
            lcmt_image_array,
            "station",
            f"every {period:g} s, at t_j + {h / 2:g} s",
            f"{task.width}x{task.height} {image}, uncompressed",
        ),
        Channel(
            ARM_STATUS,
            lcmt_iiwa_status,
            "station",
            step,
            f"{n} joints: position_measured [rad], velocity_estimated [rad/s], position_commanded, "
            "torque_commanded [N m]",
        ),
        Channel(TABLE_STATUS, lcmt_iiwa_status, "station", step, "1 joint: the turntable's angle [rad]"),
        Channel(
            WRIST, lcmt_force_torque, "station", step, "the wrist's reading on the tool [N, N m], in the sensor's frame"
        ),
        Channel(
            ARM_COMMAND,
            lcmt_panda_command,
            "controller",
            f"every {h:g} s, at t_k",
            f"{n} joints: position [rad], velocity [rad/s], torque feed-forward [N m]",
        ),
        Channel(
            TABLE_COMMAND,
            lcmt_iiwa_command,
            "controller",
            f"every {h:g} s, at t_k",
            "1 joint: the turntable's angle [rad]",
        ),
    ]


def make_lcm(url):
    """Drake's LCM bus at ``url`` (``cell.lcm_url``); :class:`InterfaceError` (one line) where
    LCM cannot open it."""
    from pydrake.lcm import DrakeLcm

    try:
        return DrakeLcm(url)
    except RuntimeError as error:
        raise InterfaceError(f"cell.lcm_url {url!r}: LCM cannot open it ({' '.join(str(error).split())})") from None


def utime(t):
    """Microseconds of the time t [s], rounded (the messages' ``utime``)."""
    return int(round(t * 1e6))


class WrenchSender(LeafSystem):
    """The wrist's reading as ``lcmt_force_torque``: input ``wrench`` (6,) [torque, force] [N m,
    N] (the station's ``wrist.wrench``), output ``lcmt_force_torque`` (fx, fy, fz, tx, ty, tz;
    ``timestamp`` the time in microseconds)."""

    def __init__(self):
        super().__init__()
        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self.DeclareAbstractOutputPort(  # (weakly: a bound method here would keep the diagram alive)
            "lcmt_force_torque", lambda: AbstractValue.Make(lcmt_force_torque()), weakly(self._calc)
        )

    def _calc(self, context, output):
        tx, ty, tz, fx, fy, fz = (float(v) for v in self._wrench.Eval(context))
        message = lcmt_force_torque()
        message.timestamp = utime(context.get_time())
        message.fx, message.fy, message.fz, message.tx, message.ty, message.tz = fx, fy, fz, tx, ty, tz
        output.set_value(message)


class WrenchReceiver(LeafSystem):
    """``lcmt_force_torque`` back to the wrench (6,) [torque, force] (the controller's
    ``wrist.wrench``) and ``time_measured`` (1,) [s] (0 before the first message, as Drake's
    status receivers: a channel never heard is silent since the start)."""

    def __init__(self):
        super().__init__()
        self._message = self.DeclareAbstractInputPort("lcmt_force_torque", AbstractValue.Make(lcmt_force_torque()))
        self.DeclareVectorOutputPort("wrench", 6, self._wrench)
        self.DeclareVectorOutputPort("time_measured", 1, self._time)

    def _wrench(self, context, output):
        m = self._message.Eval(context)
        output.SetFromVector([m.tx, m.ty, m.tz, m.fx, m.fy, m.fz])

    def _time(self, context, output):
        output.SetFromVector([self._message.Eval(context).timestamp * 1e-6])


class ImageStamp(LeafSystem):
    """An image array's capture time, and its label image: input ``lcmt_image_array`` (the
    camera's channel, decoded in Python), outputs ``capture_time`` (1,) [s] (its header's
    ``utime``; -inf before the first image: stale at every look), ``time_measured`` (the same,
    0 before the first image, for :class:`CommandHold`) and, for the label measurement,
    ``label_image`` (ImageLabel16I; Drake's ``LcmImageArrayToImages`` copies only half of a
    label16i image's rows, seen on 1.58.0, so it is read here). An image whose size or pixel
    format is not the scenario's camera's is an :class:`InterfaceError` (one line), not a wrong
    measurement."""

    def __init__(self, width, height, pixel_format):
        super().__init__()
        self.size, self.pixel_format = (int(width), int(height)), int(pixel_format)
        self._message = self.DeclareAbstractInputPort("lcmt_image_array", AbstractValue.Make(lcmt_image_array()))
        self.DeclareVectorOutputPort("capture_time", 1, lambda c, o: o.SetFromVector([self.capture_time(c, -np.inf)]))
        self.DeclareVectorOutputPort("time_measured", 1, lambda c, o: o.SetFromVector([self.capture_time(c, 0.0)]))
        if self.pixel_format == lcmt_image.PIXEL_FORMAT_LABEL:
            size = self.size
            self.DeclareAbstractOutputPort(
                "label_image", lambda: AbstractValue.Make(ImageLabel16I(*size)), weakly(self._label_image)
            )

    def capture_time(self, context, none):
        """The image's capture time [s], or ``none`` before the first image."""
        m = self._message.Eval(context)
        if m.num_images == 0:
            return none
        check_image_array(m, self.size, self.pixel_format)
        return m.header.utime * 1e-6

    def _label_image(self, context, output):
        m = self._message.Eval(context)
        image = output.get_mutable_value()
        if m.num_images == 0:
            image.mutable_data[:] = 0
            return
        data = check_image_array(m, self.size, self.pixel_format)
        image.mutable_data[:] = np.frombuffer(data.data, dtype="<i2").reshape(self.size[1], self.size[0], 1)


def check_image_array(message, size, pixel_format):
    """``message``'s (lcmt_image_array) image of ``size`` (width, height) [px] in
    ``pixel_format`` (lcmt_image's), uncompressed; else :class:`InterfaceError`."""
    images = [image for image in message.images if image.pixel_format == pixel_format]
    if not images:
        formats = sorted({image.pixel_format for image in message.images})
        raise InterfaceError(
            f"{CAMERA}: no image of pixel format {pixel_format} (the scenario's camera.cell_image); "
            f"got formats {formats}"
        )
    image = images[0]
    if (image.width, image.height) != tuple(size):
        raise InterfaceError(
            f"{CAMERA}: an image of {image.width}x{image.height} px, but the scenario's camera is "
            f"{size[0]}x{size[1]} (task.width, task.height)"
        )
    if image.compression_method != lcmt_image.COMPRESSION_METHOD_NOT_COMPRESSED:
        raise InterfaceError(f"{CAMERA}: compressed images are not read (the interface sends them uncompressed)")
    pixel_bytes = 2 if pixel_format == lcmt_image.PIXEL_FORMAT_LABEL else 4
    if (
        image.bigendian
        or image.row_stride != image.width * pixel_bytes
        or image.row_stride * image.height != image.size
        or len(image.data) != image.size
    ):
        raise InterfaceError(
            f"{CAMERA}: an image whose data does not fit its header (row_stride {image.row_stride}, "
            f"size {image.size}, {len(image.data)} bytes, bigendian {image.bigendian})"
        )
    return image


class CommandHold(LeafSystem):
    """The controller's safe stop: its commands pass through while every sensor is fresh; once
    one is silent or stale for longer than it may be (its latest message's time against now:
    ``watched``, {channel: seconds}), the last command is held (the arm's
    positions, zero velocity, its last torque; the table's angle) until the end, and said once.

    Inputs: ``arm_position``, ``arm_velocity``, ``arm_torque`` (n,), ``table_position`` (1,),
    then one ``time_<channel>`` (1,) [s] per watched channel. Outputs: the same four commands and
    ``stopped`` (1,). Update: every ``period`` (the plant step) at 0, so the first held command
    is the step after the one that found the silence."""

    def __init__(self, n, period, watched):
        super().__init__()
        self.n = n
        self.watched = dict(watched)  # {channel: its allowed age [s]}
        self._commands = [
            self.DeclareVectorInputPort(name, size)
            for name, size in (("arm_position", n), ("arm_velocity", n), ("arm_torque", n), ("table_position", 1))
        ]
        self._times = {channel: self.DeclareVectorInputPort(f"time_{channel}", 1) for channel in self.watched}
        # [stopped, q (n), torque (n), table]
        self._held = self.DeclareDiscreteState(2 + 2 * n)
        ticket = {self.xd_ticket(), *(port.ticket() for port in self._commands)}
        slices = ((0, slice(1, 1 + n)), (1, None), (2, slice(1 + n, 1 + 2 * n)), (3, slice(1 + 2 * n, 2 + 2 * n)))
        for (index, held), name in zip(slices, ("arm_position", "arm_velocity", "arm_torque", "table_position")):
            size = 1 if name == "table_position" else n
            self.DeclareVectorOutputPort(
                name, size, lambda c, o, index=index, held=held: self._output(c, o, index, held), ticket
            )
        self.DeclareVectorOutputPort("stopped", 1, lambda c, o: o.set_value(self._state(c)[:1]), {self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _state(self, context):
        return context.get_discrete_state(self._held).value()

    def _output(self, context, output, index, held):
        state = self._state(context)
        if state[0] < 0.5:
            output.set_value(self._commands[index].Eval(context))
        elif held is None:  # the velocity of a held command
            output.set_value(np.zeros(self.n))
        else:
            output.set_value(state[held])

    def silent(self, context):
        """[(channel, age [s])] of the watched channels older than they may be now."""
        now = context.get_time()
        return [
            (channel, now - port.Eval(context)[0])
            for channel, port in self._times.items()
            if now - port.Eval(context)[0] > self.watched[channel]
        ]

    def _update(self, context, discrete_state):
        if self._state(context)[0] >= 0.5:
            return
        silent = self.silent(context)
        if not silent:
            return
        q, _, torque, table = (port.Eval(context) for port in self._commands)
        discrete_state.get_mutable_vector(self._held).set_value(np.concatenate([[1.0], q, torque, table]))
        channel, age = silent[0]
        _logger.warning(
            "t = %.2f s: %s is silent for %.3f s (more than %g s): the arm and the table hold their last command",
            context.get_time(),
            channel,
            age,
            self.watched[channel],
        )


@dataclass
class Side:
    """One side of the LCM seam: its Diagram, the LCM systems in it by channel, and the handles
    of what it wraps (the station's :class:`partial_servo.cell.station.Cell`, or the
    controller's :class:`partial_servo.cell.controller.Controller`)."""

    diagram: object
    inner: object  # the wrapped Diagram's system in ``diagram``
    handles: object
    publishers: dict
    subscribers: dict
    taken: dict = field(default_factory=dict)  # {channel: the message count taken in (lockstep.take_in)}


def _publisher(builder, channel, message, lcm, period, offset, cpp):
    system = LcmPublisherSystem.Make(
        channel=channel, lcm_type=message, lcm=lcm, publish_period=period, publish_offset=offset, use_cpp_serializer=cpp
    )
    return builder.AddNamedSystem(f"publish {channel}", system)


def _subscriber(builder, channel, message, lcm, cpp, name=None):
    system = LcmSubscriberSystem.Make(
        channel=channel,
        lcm_type=message,
        lcm=lcm,
        use_cpp_serializer=cpp,
        wait_for_message_on_initialization_timeout=0.0,
    )
    return builder.AddNamedSystem(name or f"subscribe {channel}", system)


def image_pixel_format(scenario):
    """The camera channel's lcmt_image pixel format: label16i for the label measurement, rgba8."""
    return lcmt_image.PIXEL_FORMAT_LABEL if scenario.camera.cell_image == "label" else lcmt_image.PIXEL_FORMAT_RGBA


def add_station_side(builder, scenario, q0, lcm, meshcat=None, render_window=True, reference=None):
    """Add the station (:func:`partial_servo.cell.station.build_station`) to ``builder`` with its
    sensors published on ``lcm`` and its commands subscribed (the module's channel table).
    Returns a :class:`Side` (its ``diagram`` None: the caller builds)."""
    task, camera = scenario.task, scenario.camera
    h, period = task.plant.time_step, camera.period
    station_diagram, cell = build_station(
        scenario, q0, meshcat=meshcat, render_window=render_window, reference=reference
    )
    station = builder.AddNamedSystem("station", station_diagram)
    n = len(cell.models.joints)
    publishers, subscribers = {}, {}

    images = builder.AddNamedSystem("camera_to_lcm", ImageToLcmImageArrayT(False))
    if camera.cell_image == "label":
        port = images.DeclareImageInputPort[PixelType.kLabel16I]("label")
        builder.Connect(station.GetOutputPort("truth.label_image"), port)
    else:
        port = images.DeclareImageInputPort[PixelType.kRgba8U]("color")
        builder.Connect(station.GetOutputPort("camera.rgb_image"), port)
    publishers[CAMERA] = _publisher(builder, CAMERA, lcmt_image_array, lcm, period, 0.5 * h, True)
    builder.Connect(images.get_output_port(), publishers[CAMERA].get_input_port())

    subscribers[ARM_COMMAND] = _subscriber(builder, ARM_COMMAND, lcmt_panda_command, lcm, True)
    arm_command = builder.AddNamedSystem("arm_command_receiver", PandaCommandReceiver(n, ARM_CONTROL_MODE))
    builder.Connect(subscribers[ARM_COMMAND].get_output_port(), arm_command.GetInputPort("lcmt_panda_command"))
    builder.Connect(station.GetOutputPort("arm.position_measured"), arm_command.GetInputPort("position_measured"))
    for name in ("position", "velocity", "torque"):
        builder.Connect(arm_command.GetOutputPort(name), station.GetInputPort(f"arm.{name}"))
    subscribers[TABLE_COMMAND] = _subscriber(builder, TABLE_COMMAND, lcmt_iiwa_command, lcm, True)
    table_command = builder.AddNamedSystem(
        "table_command_receiver", IiwaCommandReceiver(1, IiwaControlMode.kPositionOnly)
    )
    builder.Connect(subscribers[TABLE_COMMAND].get_output_port(), table_command.GetInputPort("lcmt_iiwa_command"))
    builder.Connect(station.GetOutputPort("table.position_measured"), table_command.GetInputPort("position_measured"))
    builder.Connect(table_command.GetOutputPort("position"), station.GetInputPort("table.position"))

    arm_status = builder.AddNamedSystem("arm_status_sender", IiwaStatusSender(n))
    builder.Connect(arm_command.GetOutputPort("position"), arm_status.GetInputPort("position_commanded"))
    builder.Connect(station.GetOutputPort("arm.position_measured"), arm_status.GetInputPort("position_measured"))
    builder.Connect(station.GetOutputPort("arm.velocity_estimated"), arm_status.GetInputPort("velocity_estimated"))
    builder.Connect(arm_command.GetOutputPort("torque"), arm_status.GetInputPort("torque_commanded"))
    table_status = builder.AddNamedSystem("table_status_sender", IiwaStatusSender(1))
    builder.Connect(table_command.GetOutputPort("position"), table_status.GetInputPort("position_commanded"))
    builder.Connect(station.GetOutputPort("table.position_measured"), table_status.GetInputPort("position_measured"))
    zero = builder.AddNamedSystem("table_torque", ConstantVectorSource(np.zeros(1)))
    builder.Connect(zero.get_output_port(), table_status.GetInputPort("torque_commanded"))
    wrench = builder.AddNamedSystem("wrist_to_lcm", WrenchSender())
    builder.Connect(station.GetOutputPort("wrist.wrench"), wrench.GetInputPort("wrench"))
    for channel, sender, message, cpp in (
        (ARM_STATUS, arm_status, lcmt_iiwa_status, True),
        (TABLE_STATUS, table_status, lcmt_iiwa_status, True),
        (WRIST, wrench, lcmt_force_torque, False),
    ):
        publishers[channel] = _publisher(builder, channel, message, lcm, h, 0.5 * h, cpp)
        builder.Connect(sender.get_output_port(), publishers[channel].get_input_port())
    return Side(diagram=None, inner=station, handles=cell, publishers=publishers, subscribers=subscribers)


def add_controller_side(builder, scenario, lcm, labels=None):
    """Add the controller (:func:`partial_servo.cell.controller.build_controller`) to
    ``builder`` with its sensors subscribed on ``lcm`` and its commands published through a
    :class:`CommandHold`. Returns a :class:`Side` (``handles``: the Controller; ``hold``: the
    CommandHold system, in ``Side.handles.systems["command_hold"]``)."""
    task, camera, cell = scenario.task, scenario.camera, scenario.cell
    h, period = task.plant.time_step, camera.period
    controller_diagram, controller = build_controller(scenario, labels=labels, over_lcm=True)
    control = builder.AddNamedSystem("controller", controller_diagram)
    n = controller.kinematics.size
    publishers, subscribers = {}, {}

    # The camera's channel decoded in Python: the capture time, the size check, the label image.
    subscribers[CAMERA] = _subscriber(builder, CAMERA, lcmt_image_array, lcm, False)
    stamp = builder.AddNamedSystem("image_stamp", ImageStamp(task.width, task.height, image_pixel_format(scenario)))
    builder.Connect(subscribers[CAMERA].get_output_port(), stamp.get_input_port())
    builder.Connect(stamp.GetOutputPort("capture_time"), control.GetInputPort(CAPTURE_INPUT))
    if camera.cell_image == "label":
        builder.Connect(stamp.GetOutputPort("label_image"), control.GetInputPort(LABEL_INPUT))
    else:  # and in C++ for Drake's decoder of the colour image
        colour = _subscriber(builder, CAMERA, lcmt_image_array, lcm, True, name=f"subscribe {CAMERA} (colour)")
        subscribers[CAMERA + " (colour)"] = colour
        images = builder.AddNamedSystem("lcm_to_images", LcmImageArrayToImages())
        builder.Connect(colour.get_output_port(), images.image_array_t_input_port())
        builder.Connect(images.color_image_output_port(), control.GetInputPort("camera.rgb_image"))

    times = {CAMERA: stamp.GetOutputPort("time_measured")}
    for channel, size, sink in ((ARM_STATUS, n, "arm.position_measured"), (TABLE_STATUS, 1, "table.position_measured")):
        subscribers[channel] = _subscriber(builder, channel, lcmt_iiwa_status, lcm, True)
        receiver = builder.AddNamedSystem(f"{channel.lower()}_receiver", IiwaStatusReceiver(size))
        builder.Connect(subscribers[channel].get_output_port(), receiver.GetInputPort("lcmt_iiwa_status"))
        builder.Connect(receiver.GetOutputPort("position_measured"), control.GetInputPort(sink))
        times[channel] = receiver.GetOutputPort("time_measured")
    subscribers[WRIST] = _subscriber(builder, WRIST, lcmt_force_torque, lcm, False)
    wrench = builder.AddNamedSystem("lcm_to_wrist", WrenchReceiver())
    builder.Connect(subscribers[WRIST].get_output_port(), wrench.get_input_port())
    builder.Connect(wrench.GetOutputPort("wrench"), control.GetInputPort("wrist.wrench"))
    times[WRIST] = wrench.GetOutputPort("time_measured")

    watched = {channel: cell.sensor_timeout for channel in times}
    watched[CAMERA] = cell.camera_silence(period)
    hold = builder.AddNamedSystem("command_hold", CommandHold(n, h, watched))
    for name in ("position", "velocity", "torque"):
        builder.Connect(control.GetOutputPort(f"arm.{name}"), hold.GetInputPort(f"arm_{name}"))
    builder.Connect(control.GetOutputPort("table.position"), hold.GetInputPort("table_position"))
    for channel, port in times.items():
        builder.Connect(port, hold.GetInputPort(f"time_{channel}"))
    arm = builder.AddNamedSystem("arm_command_sender", PandaCommandSender(n, ARM_CONTROL_MODE))
    for name in ("position", "velocity", "torque"):
        builder.Connect(hold.GetOutputPort(f"arm_{name}"), arm.GetInputPort(name))
    table = builder.AddNamedSystem("table_command_sender", IiwaCommandSender(1, IiwaControlMode.kPositionOnly))
    builder.Connect(hold.GetOutputPort("table_position"), table.GetInputPort("position"))
    for channel, sender, message in ((ARM_COMMAND, arm, lcmt_panda_command), (TABLE_COMMAND, table, lcmt_iiwa_command)):
        publishers[channel] = _publisher(builder, channel, message, lcm, h, 0.0, True)
        builder.Connect(sender.get_output_port(), publishers[channel].get_input_port())
    controller.systems["command_hold"] = hold
    return Side(diagram=None, inner=control, handles=controller, publishers=publishers, subscribers=subscribers)
