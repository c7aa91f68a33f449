"""The ``cell`` block: how the robot cell's controller reaches its station, in one Diagram or
over Drake's LCM messages (:mod:`partial_servo.cell.lcm_interface`, docs/HARDWARE.md), and the
topics of a ROS 2 recording. It applies to the robot cell only (every other kind of task lists
it in ``not_applicable``).

This module must not use ``from __future__ import annotations``: ``yaml_load_typed`` reads the
annotations as types.
"""

from dataclasses import dataclass

from partial_servo.scenario.checks import finite, require
from partial_servo.scenario.keys import key

# How the robot cell's controller reaches its station (``cell.interface``).
CELL_INTERFACES = ("simulated", "lcm")


@dataclass
class Ros2Topics:
    """The ROS 2 topics of a recorded cell (``replay`` reads them from a bag, ``simulate
    --ros2-bag`` writes them): the camera's ``sensor_msgs/Image``, the arm's and the table's
    ``sensor_msgs/JointState`` (measured, and commanded), the wrist's
    ``geometry_msgs/WrenchStamped`` (docs/HARDWARE.md)."""

    image: str = key("/camera/image_raw", "The camera's images (`sensor_msgs/Image`, rgba8 or rgb8; mono16 labels).")
    arm_joints: str = key(
        "/arm/joint_states", "The arm's measured joints (`sensor_msgs/JointState`: position, velocity)."
    )
    table_joints: str = key(
        "/table/joint_states", "The turntable's measured angle (`sensor_msgs/JointState`, one joint)."
    )
    wrist: str = key(
        "/wrist/wrench", "The wrist's force-torque reading (`geometry_msgs/WrenchStamped`, in the sensor's frame)."
    )
    arm_command: str = key(
        "/arm/joint_command",
        "The arm's commands (`sensor_msgs/JointState`: position, velocity feed-forward, and the torque "
        "feed-forward as effort).",
    )
    table_command: str = key("/table/joint_command", "The turntable's commanded angle (`sensor_msgs/JointState`).")

    def validate(self):
        for name in ("image", "arm_joints", "table_joints", "wrist", "arm_command", "table_command"):
            topic = getattr(self, name)
            require(
                isinstance(topic, str) and topic.startswith("/") and " " not in topic,
                f"cell.ros2_topics.{name} must be a ROS 2 topic name starting with '/'; got {topic!r}",
            )
        topics = [
            getattr(self, name)
            for name in ("image", "arm_joints", "table_joints", "wrist", "arm_command", "table_command")
        ]
        require(len(set(topics)) == len(topics), f"cell.ros2_topics must name six different topics; got {topics}")


@dataclass
class Cell:
    """How the robot cell's controller reaches its station (docs/HARDWARE.md): in one Diagram
    (``simulated``), or over Drake's LCM messages (``lcm``), the seam a real cell's driver plugs
    into, recorded as an LCM log and replayed by ``partial-servo replay``."""

    interface: str = key(
        "simulated",
        "`simulated`: the station and the controller are one Diagram; `lcm`: two Diagrams that talk only "
        "over LCM messages (the channel table of docs/HARDWARE.md), stepped in lock step.",
        choices=CELL_INTERFACES,
    )
    lcm_url: str = key(
        "memq://",
        "The LCM bus (`--lcm`) of `partial-servo station` and `controller`; `simulate` mirrors its run's messages "
        "onto it (its own lock step runs on a private `memq://`). `udpm://239.255.76.67:7667?ttl=0` on a lab "
        "network: never in tests, these machines must not send to a multicast group.",
    )
    sensor_timeout: float = key(
        0.1,
        "A sensor channel (the arm's or the table's joints, the wrist) silent or stale for longer than this stops "
        "the arm safely: the last command is held, and said in one line (the camera: `camera_timeout`).",
        unit="s",
        range="(0, 10]",
    )
    camera_timeout: float = key(
        0.0,
        "The camera silent (no image of the current look) for longer than this stops the arm as `sensor_timeout` "
        "does; 0: two and a half camera periods (one image may be lost or late: that look makes no move).",
        unit="s",
        range="[0, 100]",
    )
    max_image_age: float = key(
        0.05,
        "An image older than this at its look (its capture time, `utime`, against the look's time) is not measured: "
        "the look makes no move, as for an image lost.",
        unit="s",
        range="(0, 10]",
    )
    ros2_topics: Ros2Topics = key(factory=Ros2Topics, doc="The ROS 2 topics of a recorded cell (`replay` of a bag).")

    def validate(self):
        require(
            self.interface in CELL_INTERFACES,
            f"cell.interface must be one of {', '.join(CELL_INTERFACES)}; got {self.interface!r}",
        )
        require(
            isinstance(self.lcm_url, str) and "://" in self.lcm_url,
            f"cell.lcm_url must be an LCM URL such as memq:// or udpm://239.255.76.67:7667?ttl=0; got {self.lcm_url!r}",
        )
        provider = self.lcm_url.split("://", 1)[0]
        require(
            provider in ("memq", "udpm", "tcpq"),
            f"cell.lcm_url's provider must be memq, udpm or tcpq (log files: --lcm-log, replay); got {self.lcm_url!r}",
        )
        for name in ("sensor_timeout", "max_image_age"):
            value = getattr(self, name)
            finite(f"cell.{name}", value)
            require(0.0 < value <= 10.0, f"cell.{name} must lie in (0, 10]; got {value}")
        finite("cell.camera_timeout", self.camera_timeout)
        require(
            0.0 <= self.camera_timeout <= 100.0, f"cell.camera_timeout must lie in [0, 100]; got {self.camera_timeout}"
        )
        self.ros2_topics.validate()

    def camera_silence(self, period):
        """The camera's allowed silence [s] (``camera_timeout``, or 2.5 camera periods)."""
        return self.camera_timeout if self.camera_timeout > 0.0 else 2.5 * period
