"""The robot cell's station as scenario data: ``task.station`` (:mod:`partial_servo.cell.station`
builds it).

The cell is Drake model directives (``directives``: ``add_model``, ``add_weld``, ``add_frame``,
``add_directives``, as in Drake's ``examples/hardware_sim``), with ``package_map`` naming the
user's own model folders, and the frames and joints the task needs named here: the arm's model,
joints, servo gains and home configuration; the tool's flange, body, tip frame, axis and colour;
the part (the pipe the station builds from the task's geometry, or a model of the directives)
with its mouth frame and colour; the turntable's joint, gains and the camera's mount frame; and
the camera's Drake ``CameraConfig``. No model, link or joint name is written in code: the
default is the shipped cell, ``models/arm6_station.yaml`` (package ``partial_servo_models``).

Before the directives, the station adds three frames to the world, placed by the task's keys, so
that a cell file can weld to them and the task's keys keep moving the parts (docs/YOUR_OWN_CELL.md):

- ``goal``: the pipe's mouth, at ``task.pipe_top_height`` above the floor, its z axis the pipe's
  upward axis (``task.alpha_d``, 1, ``task.beta_d``) of the task frame;
- ``table_axis``: on the floor under the goal, shifted by ``camera.axis_offset``: where the
  turntable stands;
- ``arm_base``: on the floor ``task.base_distance`` from the table's centre, towards -x.

This module must not use ``from __future__ import annotations``: ``yaml_load_typed`` reads the
annotations as types.
"""

import functools
import importlib.resources
import math
import os
from dataclasses import dataclass
from typing import Dict, List, Optional

from partial_servo.scenario.checks import finite, finite_list, require
from partial_servo.scenario.keys import key

# The package that ships the cell's models (models/, installed as package data).
MODELS_PACKAGE = "partial_servo_models"
# The shipped cell: task.station's default (a Station block's YAML).
DEFAULT_STATION = "arm6_station.yaml"
# The world frames the station adds before the directives (see the module's docstring).
ANCHOR_FRAMES = ("goal", "table_axis", "arm_base")
# The model and frame of the pipe the station builds (part.generate).
GENERATED_PART_MODEL = "pipe"
GENERATED_PART_MOUTH = "pipe::mouth"
# Who compensates the arm's gravity (task.station.arm.gravity_compensation).
GRAVITY_COMPENSATIONS = ("controller", "driver")


def station_config_types():
    """(ModelDirective, CameraConfig): Drake's types of ``directives`` and ``camera``, imported on
    first use and then set as those fields' types (as :func:`partial_servo.scenario.tasks.cell.
    cell_config_types`: pydrake.multibody and pydrake.systems.sensors are not imported with the
    scenario)."""
    from pydrake.multibody.parsing import ModelDirective
    from pydrake.systems.sensors import CameraConfig

    fields = Station.__dataclass_fields__
    for name, kind in (("directives", List[ModelDirective]), ("camera", Optional[CameraConfig])):  # noqa: UP045
        if fields[name].type != kind:
            fields[name].type = Station.__annotations__[name] = kind
    return ModelDirective, CameraConfig


@dataclass
class JointGains:
    """One joint's position servo: the plant's implicit PD, u = p (q_d - q) + d (v_d - v)."""

    p: float = key(100.0, "The proportional gain.", unit="N m/rad (N/m: a prismatic joint)", range="(0, 1e6]")
    d: float = key(10.0, "The derivative gain.", unit="N m s/rad (N s/m)", range="[0, 1e6]")

    def validate(self, where):
        finite(f"{where}.p", self.p)
        finite(f"{where}.d", self.d)
        require(
            self.p > 0.0 and self.d >= 0.0, f"{where}: p must be positive and d >= 0; got p = {self.p}, d = {self.d}"
        )


@dataclass
class StationArm:
    """The arm: its model instance, the joints it drives (in the command's order), their
    servos and the home configuration (the IK's seed for the start pose)."""

    model: str = key("", "The arm's model instance (an `add_model` name of the directives).")
    joints: List[str] = key(
        factory=list,
        doc="The arm's joints, in the order of arm.position and the gains (names in the arm's model); "
        "empty: every actuated joint of the model, in the model's order.",
    )
    gains: List[JointGains] = key(
        factory=list,
        doc="Each joint's servo gains {p, d}, one per joint; empty: from the joint's effort limit "
        "(p = effort / 0.2 rad) and its inertia at home (critical damping).",
    )
    home: List[float] = key(
        factory=list,
        doc="The arm's home configuration (one value per joint): the seed from which the start pose is solved; "
        "empty: all zeros.",
        unit="rad (m: a prismatic joint)",
        range="[-100, 100]",
    )
    gravity_compensation: str = key(
        "controller",
        "Who holds the arm against gravity: `controller` (it sends the gravity torque at its target, from its "
        "own model, as arm.torque) or `driver` (the station's driver, at the measured joints; the controller "
        "sends no torque).",
        choices=GRAVITY_COMPENSATIONS,
    )

    def validate(self):
        require(bool(self.model), "task.station.arm.model must name the arm's model instance")
        require(
            self.gravity_compensation in GRAVITY_COMPENSATIONS,
            f"task.station.arm.gravity_compensation must be one of {', '.join(GRAVITY_COMPENSATIONS)}; "
            f"got {self.gravity_compensation!r}",
        )
        for i, gains in enumerate(self.gains):
            gains.validate(f"task.station.arm.gains[{i}]")
        finite_list("task.station.arm.home", self.home)
        duplicates = sorted({name for name in self.joints if self.joints.count(name) > 1})
        require(not duplicates, f"task.station.arm.joints lists {duplicates} more than once")
        counts = {name: len(value) for name, value in (("gains", self.gains), ("home", self.home)) if value}
        if self.joints:
            counts = {"joints": len(self.joints), **counts}
        require(
            len(set(counts.values())) <= 1,
            "task.station.arm: the joints, gains and home configuration must have one entry per joint; got "
            + ", ".join(f"{count} {name}" for name, count in counts.items()),
        )


@dataclass
class StationTool:
    """The tool the arm holds (the rod): where it is welded, its controlled end and its axis."""

    flange: str = key("", "The arm's flange frame: the tool is welded to its body (the wrist sensor's weld).")
    body: str = key(
        "", "The tool's body (scoped name, `model::body`): the wrist sensor measures its weld to the flange."
    )
    tip: str = key("", "The tool's tip frame: its origin is the controlled end (the rod's lower end).")
    axis: List[float] = key(
        factory=lambda: [1.0, 0.0, 0.0],
        doc="The tool's axis in the tip frame, from its near end towards the tip (need not be unit).",
        range="[-1000, 1000]",
    )
    colour: List[float] = key(
        factory=lambda: [0.85, 0.10, 0.10],
        doc="The tool's diffuse colour (RGB in [0, 1]): the colour-image measurement finds the tool by it "
        "(the model's own must match).",
        range="[0, 1]",
    )

    def validate(self):
        for name in ("flange", "body", "tip"):
            require(bool(getattr(self, name)), f"task.station.tool.{name} must name a frame of the cell")
        finite_list("task.station.tool.axis", self.axis, 3, ("x", "y", "z"))
        require(math.hypot(*self.axis) > 1e-9, "task.station.tool.axis must not be zero")
        check_colour("task.station.tool.colour", self.colour)


@dataclass
class StationPart:
    """The part the tool goes into: the pipe the station builds from the task's geometry, or a
    model of the directives."""

    generate: bool = key(
        True,
        "Build the pipe from the task's geometry (pipe_length, bore_radius, outer_radius, bore_segments, "
        "chamfer) at the frame `goal`; false: the part is a model of the directives.",
    )
    mouth: str = key(
        GENERATED_PART_MOUTH,
        "The part's mouth frame: its origin the bore's upper end on its axis, its z axis the bore's axis "
        "pointing out of the mouth; it must stand at the frame `goal` (weld it there).",
    )
    colour: List[float] = key(
        factory=lambda: [0.15, 0.45, 0.85],
        doc="The part's diffuse colour (RGB in [0, 1]): the colour-image measurement finds the part by it "
        "(a generated pipe is painted so).",
        range="[0, 1]",
    )

    def validate(self):
        require(
            isinstance(self.generate, bool), f"task.station.part.generate must be true or false; got {self.generate!r}"
        )
        require(bool(self.mouth), "task.station.part.mouth must name the part's mouth frame")
        require(
            not self.generate or self.mouth == GENERATED_PART_MOUTH,
            f"task.station.part.mouth of the generated pipe is {GENERATED_PART_MOUTH}; got {self.mouth!r}",
        )
        check_colour("task.station.part.colour", self.colour)


@dataclass
class StationTable:
    """The turntable that carries the camera about the goal (paper sec. 5)."""

    joint: str = key("", "The turntable's joint (scoped name, `model::joint`); its angle is the camera angle theta.")
    mount: str = key("", "The frame the camera is mounted on (it turns with the table's joint).")
    gains: JointGains = key(factory=lambda: JointGains(400.0, 15.0), doc="The table joint's servo gains {p, d}.")

    def validate(self):
        require(bool(self.joint), "task.station.table.joint must name the turntable's joint")
        require(bool(self.mount), "task.station.table.mount must name the camera's mount frame")
        self.gains.validate("task.station.table.gains")


@dataclass
class Station:
    """The station (:mod:`partial_servo.cell.station`): the cell's models and what the task
    names in them (see the module's docstring)."""

    package_map: Dict[str, str] = key(
        factory=dict,
        doc="The user's model packages: {package name: folder} (relative to the scenario file), for "
        "`package://NAME/...` URLs in the directives.",
    )
    directives: "List[ModelDirective]" = key(  # noqa: F821 (see station_config_types)
        factory=list,
        doc="Drake model directives of the cell (`add_model`, `add_weld`, `add_frame`, `add_directives`); "
        "they may weld to the station's frames `goal`, `table_axis` and `arm_base`.",
    )
    arm: StationArm = key(factory=StationArm, doc="The arm.")
    tool: StationTool = key(factory=StationTool, doc="The tool.")
    part: StationPart = key(factory=StationPart, doc="The part.")
    table: StationTable = key(factory=StationTable, doc="The turntable and the camera's mount.")
    camera: "CameraConfig | None" = key(  # noqa: F821
        None,
        "Drake's CameraConfig of the cell's camera, in full (focal lengths, principal point, size, clipping, "
        "renderer, background; depth: true exports camera.depth_image); null: the task.width x task.height "
        "image of focal length camera.f, centred. Its size and focal length x must agree with task.width, "
        "task.height and camera.f.",
    )

    def validate(self):
        require(bool(self.directives), "task.station.directives is empty: the station needs the cell's models")
        for name, folder in self.package_map.items():
            require(bool(name) and "/" not in name, f"task.station.package_map: {name!r} is not a package name")
            require(isinstance(folder, str) and bool(folder), f"task.station.package_map.{name} must be a folder")
        self.arm.validate()
        self.tool.validate()
        self.part.validate()
        self.table.validate()

    def resolve_paths(self, folder):
        """Make the ``package_map`` folders absolute, a relative one from ``folder`` (the scenario
        file's: the loader calls this once the scenario is loaded)."""
        self.package_map = {
            name: os.path.normpath(os.path.join(folder, os.path.expanduser(path))) if isinstance(path, str) else path
            for name, path in self.package_map.items()
        }


def check_colour(where, colour):
    finite_list(where, colour, 3)
    require(all(0.0 <= c <= 1.0 for c in colour) and max(colour) > 0.0, f"{where} must be RGB in [0, 1], not black")


@functools.lru_cache(maxsize=1)
def _default_station_text():
    return importlib.resources.files(MODELS_PACKAGE).joinpath(DEFAULT_STATION).read_text(encoding="utf-8")


def default_station():
    """task.station's default: the shipped cell (``models/arm6_station.yaml``), a new copy."""
    from pydrake.common.yaml import yaml_load_typed

    station_config_types()
    return yaml_load_typed(schema=Station, data=_default_station_text())
