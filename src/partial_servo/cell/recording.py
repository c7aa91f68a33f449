"""What crossed the LCM seam, recorded: LCM logs (``simulate --lcm-log``, read by ``replay``,
``lcm-logplayer`` and ``lcm-spy``) and ROS 2 bags (``simulate --ros2-bag``, read by ``replay``),
as one list of events [(time [us], channel, bytes of the LCM message)].

An LCM log is written and read with the ``lcm`` package's ``EventLog`` (the LCM project's own
reader and writer). It stops silently at a torn event; :func:`read_lcm_log` checks that the
events it read account for every byte of the file (the log format's event: a 28-byte header,
then the channel's name and the message), so a truncated or foreign file is one clear error.

A ROS 2 bag is written and read with the ``rosbags`` package (no ROS installation needed): the
camera's ``sensor_msgs/Image`` (``rgba8``; ``rgb8`` read too; ``16SC1`` for the label image),
the arm's and the table's ``sensor_msgs/JointState`` (measured: position and velocity; commanded:
position, velocity and, as effort, the torque feed-forward) and the wrist's
``geometry_msgs/WrenchStamped``, on the topics of ``cell.ros2_topics``. Reading converts each
back to the LCM message the interface carries (:mod:`partial_servo.cell.lcm_interface`), so that
a bag replays through the same controller side as a log. Times: a message's header stamp is its
``utime`` (sec, nanosec: exact), the bag's receive time the log's event time.
"""

import os
import struct

import numpy as np
from drake import (
    lcmt_force_torque,
    lcmt_header,
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_image,
    lcmt_image_array,
    lcmt_panda_command,
)

from partial_servo.cell.lcm_interface import (
    ARM_COMMAND,
    ARM_CONTROL_MODE,
    ARM_STATUS,
    CAMERA,
    COMMAND_CHANNELS,
    SENSOR_CHANNELS,
    TABLE_COMMAND,
    TABLE_STATUS,
    WRIST,
    InterfaceError,
)

# The LCM log format's event header: sync word, event number (int64), time (int64), the
# channel's and the data's lengths (int32 each).
EVENT_HEADER_BYTES = 4 + 8 + 8 + 4 + 4
MESSAGES = {
    CAMERA: lcmt_image_array,
    ARM_STATUS: lcmt_iiwa_status,
    TABLE_STATUS: lcmt_iiwa_status,
    WRIST: lcmt_force_torque,
    ARM_COMMAND: lcmt_panda_command,
    TABLE_COMMAND: lcmt_iiwa_command,
}


def write_lcm_log(path, events):
    """Write ``events`` [(utime, channel, bytes)] as an LCM log at ``path`` (replaced)."""
    import lcm

    log = lcm.EventLog(os.fspath(path), "w", overwrite=True)
    try:
        for stamp, channel, data in events:
            log.write_event(int(stamp), channel, data)
    finally:
        log.close()


def read_lcm_log(path):
    """The events [(utime, channel, bytes)] of the LCM log at ``path``; :class:`InterfaceError`
    for a file that is missing, not a log, or truncated."""
    import lcm

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InterfaceError(f"{path}: no such LCM log")
    size = os.path.getsize(path)
    log = lcm.EventLog(path, "r")
    events, consumed = [], 0
    try:
        for event in log:
            events.append((int(event.timestamp), event.channel, bytes(event.data)))
            consumed += EVENT_HEADER_BYTES + len(event.channel.encode()) + len(event.data)
    finally:
        log.close()
    if not events:
        raise InterfaceError(f"{path}: not an LCM log (no event could be read)")
    if consumed != size:
        raise InterfaceError(
            f"{path}: the LCM log is truncated or damaged after {len(events)} events "
            f"({size - consumed} of its {size} bytes are not a whole event)"
        )
    return events


def decode(channel, data):
    """The LCM message of ``channel`` in ``data`` (:data:`MESSAGES`)."""
    try:
        return MESSAGES[channel].decode(data)
    except (ValueError, struct.error, IndexError) as error:
        raise InterfaceError(f"{channel}: a message that is not a {MESSAGES[channel].__name__} ({error})") from None


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _stamp(types, utime):
    Header, Time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    return lambda frame: Header(
        stamp=Time(sec=int(utime // 1_000_000), nanosec=int(utime % 1_000_000) * 1000), frame_id=frame
    )


def _utime(header):
    return int(header.stamp.sec) * 1_000_000 + int(header.stamp.nanosec) // 1000


ROS_ENCODINGS = {lcmt_image.PIXEL_FORMAT_RGBA: ("rgba8", 4, 1), lcmt_image.PIXEL_FORMAT_LABEL: ("16SC1", 1, 2)}


def to_ros(types, channel, message, names):
    """(ROS 2 message type name, message) of the LCM ``message`` of ``channel``; ``names``:
    {"arm": joint names, "table": [its joint's name]}."""
    float_array = lambda values: np.asarray(values, dtype=np.float64)  # noqa: E731
    if channel == CAMERA:
        image = message.images[0]
        encoding, _, _ = ROS_ENCODINGS[image.pixel_format]
        header = _stamp(types, message.header.utime)("camera")
        return "sensor_msgs/msg/Image", types["sensor_msgs/msg/Image"](
            header=header,
            height=image.height,
            width=image.width,
            encoding=encoding,
            is_bigendian=0,
            step=image.row_stride,
            data=np.frombuffer(image.data, dtype=np.uint8).copy(),
        )
    JointState = types["sensor_msgs/msg/JointState"]
    if channel in (ARM_STATUS, TABLE_STATUS):
        joints = names["arm"] if channel == ARM_STATUS else names["table"]
        return "sensor_msgs/msg/JointState", JointState(
            header=_stamp(types, message.utime)(""),
            name=list(joints),
            position=float_array(message.joint_position_measured),
            velocity=float_array(message.joint_velocity_estimated),
            effort=float_array(message.joint_torque_commanded),
        )
    if channel == WRIST:
        Wrench, Vector3 = types["geometry_msgs/msg/Wrench"], types["geometry_msgs/msg/Vector3"]
        m = message
        return "geometry_msgs/msg/WrenchStamped", types["geometry_msgs/msg/WrenchStamped"](
            header=_stamp(types, m.timestamp)("wrist"),
            wrench=Wrench(force=Vector3(x=m.fx, y=m.fy, z=m.fz), torque=Vector3(x=m.tx, y=m.ty, z=m.tz)),
        )
    if channel == ARM_COMMAND:
        return "sensor_msgs/msg/JointState", JointState(
            header=_stamp(types, message.utime)(""),
            name=list(names["arm"]),
            position=float_array(message.joint_position),
            velocity=float_array(message.joint_velocity),
            effort=float_array(message.joint_torque),
        )
    return "sensor_msgs/msg/JointState", JointState(  # TABLE_COMMAND
        header=_stamp(types, message.utime)(""),
        name=list(names["table"]),
        position=float_array(message.joint_position),
        velocity=float_array([]),
        effort=float_array([]),
    )


# The ROS 2 message type of each channel's topic.
ROS_TYPES = {
    CAMERA: "sensor_msgs/msg/Image",
    ARM_STATUS: "sensor_msgs/msg/JointState",
    TABLE_STATUS: "sensor_msgs/msg/JointState",
    WRIST: "geometry_msgs/msg/WrenchStamped",
    ARM_COMMAND: "sensor_msgs/msg/JointState",
    TABLE_COMMAND: "sensor_msgs/msg/JointState",
}


def topics_of(scenario):
    """{LCM channel: ROS 2 topic} of ``scenario``'s ``cell.ros2_topics``."""
    t = scenario.cell.ros2_topics
    return {
        CAMERA: t.image,
        ARM_STATUS: t.arm_joints,
        TABLE_STATUS: t.table_joints,
        WRIST: t.wrist,
        ARM_COMMAND: t.arm_command,
        TABLE_COMMAND: t.table_command,
    }


def write_ros2_bag(path, events, scenario, names):
    """Write ``events`` (the LCM seam's) as a ROS 2 bag (a folder, sqlite3 storage) at ``path``,
    on the topics of ``cell.ros2_topics``; ``names``: {"arm": joint names, "table": [name]}."""
    from rosbags.rosbag2 import Writer

    store = _typestore()
    topics = topics_of(scenario)
    with Writer(os.fspath(path), version=8) as writer:
        connections = {}
        for stamp, channel, data in events:
            if channel not in topics:
                continue
            kind, message = to_ros(store.types, channel, decode(channel, data), names)
            if channel not in connections:
                connections[channel] = writer.add_connection(topics[channel], kind, typestore=store)
            writer.write(connections[channel], int(stamp) * 1000, store.serialize_cdr(message, kind))


def _joint_order(message, joints, topic, what):
    """The indices that put ``message``'s (a JointState) entries in the order of ``joints``
    (the scenario's names): by name where it names them all, else as they come."""
    names = list(message.name)
    if len(message.position) != len(joints):
        raise InterfaceError(
            f"{topic}: {len(message.position)} joints ({', '.join(names) or 'no names'}), but the "
            f"scenario's {what} has {len(joints)} ({', '.join(joints)})"
        )
    if names and sorted(names) == sorted(joints):
        return [names.index(joint) for joint in joints]
    if names and names != list(joints):
        raise InterfaceError(f"{topic}: joints {', '.join(names)}, but the scenario's {what} has {', '.join(joints)}")
    return list(range(len(joints)))


def from_ros(channel, message, topic, names):
    """The LCM message (bytes) of ``channel`` for the ROS 2 ``message`` read from ``topic``;
    ``names``: {"arm": the arm's joint names, "table": [the table joint's]} (a JointState's
    entries are put in their order)."""
    utime = _utime(message.header)
    if channel == CAMERA:
        encodings = {
            "rgba8": (lcmt_image.PIXEL_FORMAT_RGBA, 4),
            "rgb8": (lcmt_image.PIXEL_FORMAT_RGBA, 3),
            "16SC1": (lcmt_image.PIXEL_FORMAT_LABEL, 2),
            "mono16": (lcmt_image.PIXEL_FORMAT_LABEL, 2),
        }
        if message.encoding not in encodings:
            raise InterfaceError(f"{topic}: image encoding {message.encoding!r}; read are {', '.join(encodings)}")
        pixel_format, size = encodings[message.encoding]
        data = np.asarray(message.data, dtype=np.uint8)
        if message.step < message.width * size or data.size != message.height * message.step:
            raise InterfaceError(
                f"{topic}: an image whose data ({data.size} bytes) does not fit its header "
                f"({message.width}x{message.height}, step {message.step}, {message.encoding})"
            )
        data = data.reshape(message.height, message.step)[:, : message.width * size]
        if message.encoding == "rgb8":  # add an opaque alpha
            rgb = data.reshape(message.height, message.width, 3)
            data = np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 255, np.uint8)], axis=2)
        elif pixel_format == lcmt_image.PIXEL_FORMAT_LABEL and message.is_bigendian:
            data = data.reshape(message.height, message.width, 2)[:, :, ::-1]
        data = np.ascontiguousarray(data).tobytes()
        image = lcmt_image()
        image.header = lcmt_header()
        image.header.utime, image.header.frame_name = utime, "camera"
        image.width, image.height = int(message.width), int(message.height)
        image.row_stride = len(data) // max(image.height, 1)
        image.size, image.data, image.bigendian = len(data), data, False
        image.pixel_format = pixel_format
        image.channel_type = lcmt_image.CHANNEL_TYPE_UINT8 if size != 2 else lcmt_image.CHANNEL_TYPE_INT16
        image.compression_method = lcmt_image.COMPRESSION_METHOD_NOT_COMPRESSED
        array = lcmt_image_array()
        array.header = lcmt_header()
        array.header.utime = utime
        array.num_images, array.images = 1, [image]
        return array.encode()
    if channel == WRIST:
        m = lcmt_force_torque()
        m.timestamp = utime
        f, t = message.wrench.force, message.wrench.torque
        m.fx, m.fy, m.fz, m.tx, m.ty, m.tz = (float(v) for v in (f.x, f.y, f.z, t.x, t.y, t.z))
        return m.encode()
    joints = names["arm"] if channel in (ARM_STATUS, ARM_COMMAND) else names["table"]
    order = _joint_order(message, joints, topic, "arm" if joints is names["arm"] else "turntable")
    count = len(joints)

    def ordered(values, fill=0.0):
        values = [float(v) for v in values]
        return [values[i] for i in order] if len(values) == count else [fill] * count

    position = ordered(message.position)
    if channel in (ARM_STATUS, TABLE_STATUS):
        m = lcmt_iiwa_status()
        m.utime, m.num_joints = utime, count
        velocity, effort = ordered(message.velocity), ordered(message.effort)
        m.joint_position_measured, m.joint_velocity_estimated = position, velocity
        m.joint_position_commanded, m.joint_position_ipo = position, [0.0] * count
        m.joint_torque_measured, m.joint_torque_commanded = [0.0] * count, effort
        m.joint_torque_external = [0.0] * count
        return m.encode()
    if channel == ARM_COMMAND:
        m = lcmt_panda_command()
        m.utime = utime
        m.num_joint_position = m.num_joint_velocity = m.num_joint_torque = count
        m.joint_position = position
        m.joint_velocity, m.joint_torque = ordered(message.velocity), ordered(message.effort)
        m.control_mode_expected = ARM_CONTROL_MODE
        return m.encode()
    m = lcmt_iiwa_command()  # TABLE_COMMAND
    m.utime, m.num_joints, m.joint_position = utime, 1, position
    m.num_torques, m.joint_torque = 0, []
    return m.encode()


def read_ros2_bag(path, scenario, names):
    """The events [(time [us], channel, bytes)] of the ROS 2 bag at ``path`` (a folder), its
    topics named by ``cell.ros2_topics``, converted to the interface's LCM messages; ``names``:
    {"arm": the arm's joint names, "table": [the table joint's]} (:func:`joint_names`).
    :class:`InterfaceError` for a folder that is not a bag, or one without the scenario's
    topics."""
    from rosbags.rosbag2 import Reader, ReaderError

    path = os.fspath(path)
    if not os.path.isdir(path):
        raise InterfaceError(f"{path}: no such ROS 2 bag (a folder with metadata.yaml)")
    store = _typestore()
    channels = {topic: channel for channel, topic in topics_of(scenario).items()}
    events = []
    try:
        with Reader(path) as reader:
            wanted = [c for c in reader.connections if c.topic in channels]
            missing = sorted(
                set(channels)
                - {c.topic for c in reader.connections}
                - {topics_of(scenario)[c] for c in COMMAND_CHANNELS}
            )
            if missing:
                raise InterfaceError(
                    f"{path}: the bag has no topic {', '.join(missing)} (cell.ros2_topics; it has "
                    f"{', '.join(sorted(c.topic for c in reader.connections)) or 'none'})"
                )
            for connection in wanted:
                expected = ROS_TYPES[channels[connection.topic]]
                if connection.msgtype != expected:
                    raise InterfaceError(
                        f"{path}: the topic {connection.topic} holds {connection.msgtype}, not {expected}"
                    )
            for connection, stamp, raw in reader.messages(connections=wanted):
                try:
                    message = store.deserialize_cdr(raw, connection.msgtype)
                except Exception as error:  # rosbags raises its own and struct's errors
                    raise InterfaceError(f"{path}: a message on {connection.topic} cannot be read ({error})") from None
                channel = channels[connection.topic]
                events.append((int(stamp) // 1000, channel, from_ros(channel, message, connection.topic, names)))
    except ReaderError as error:
        raise InterfaceError(f"{path}: not a readable ROS 2 bag ({error})") from None
    return events


def joint_names(models):
    """{"arm": the arm's joint names, "table": [the table joint's]} of a CellModels."""
    return {"arm": [joint.name() for joint in models.joints], "table": [models.table_joint.name()]}


def shift_times(events, offset):
    """``events`` with every time moved by ``offset`` [us]: the log's and each message's own
    (``utime``, an image array's and its images' ``header.utime``, ``timestamp``). A recording
    on a real cell's clock (microseconds since 1970) is replayed from t = 0 so."""
    if offset == 0:
        return list(events)
    shifted = []
    for stamp, channel, data in events:
        message = decode(channel, data) if channel in MESSAGES else None
        if message is None:
            continue
        if channel == CAMERA:
            message.header.utime += offset
            for image in message.images:
                image.header.utime += offset
        elif channel == WRIST:
            message.timestamp += offset
        else:
            message.utime += offset
        shifted.append((stamp + offset, channel, message.encode()))
    return shifted


def sensor_events(events):
    """The station's side of ``events``: the sensor channels', in time order (stable)."""
    return sorted((e for e in events if e[1] in SENSOR_CHANNELS), key=lambda e: e[0])


def command_events(events):
    """The controller's side of ``events``: the command channels', in time order (stable)."""
    return sorted((e for e in events if e[1] in COMMAND_CHANNELS), key=lambda e: e[0])
