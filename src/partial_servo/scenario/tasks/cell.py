"""The robot cell (paper sec. 5) as a scenario block: ``task: !InsertionCell``.

This module must not use ``from __future__ import annotations``: ``yaml_load_typed`` reads the
annotations as types.
"""

import math
from dataclasses import dataclass
from typing import List

from partial_servo.scenario.checks import finite, require
from partial_servo.scenario.drake_configs import validate_plant_config
from partial_servo.scenario.keys import key
from partial_servo.scenario.registry import TaskKind, register_task
from partial_servo.scenario.tasks.cell_checks import check_cell
from partial_servo.scenario.tasks.rod import RodGeometry
from partial_servo.scenario.tasks.station import Station, default_station, station_config_types

CELL_PLATTER_TOP = 0.02  # [m], models/turntable.urdf


@dataclass
class Alignment:
    """The cell's switch from alignment to insertion: |ix| < ``px`` and |i_alpha| < ``slope`` on
    ``steps`` consecutive images whose camera angles span ``span`` (iy is not checked; the
    paper's loop sweeps the camera on while such a run lasts; with the estimating controller the
    estimate must agree, see :mod:`partial_servo.cell.estimating`)."""

    px: float = key(1.5, "The largest |ix| of an aligned image.", unit="px", range="(0, 1e4]")
    slope: float = key(0.01, "The largest |i_alpha| (the image slope error) of an aligned image.", range="(0, 100]")
    steps: int = key(6, "The consecutive aligned images that start the insertion.", range="[1, 1000]")
    span: float = key(1.6, "The camera angles of those images must span this much.", unit="rad", range="[0, 2pi]")

    def validate(self):
        for name in ("px", "slope", "span"):
            finite(f"task.alignment.{name}", getattr(self, name))
        require(
            self.px > 0.0 and self.slope > 0.0 and self.steps >= 1 and self.span >= 0.0,
            "task.alignment: px, slope and steps must be positive and span >= 0",
        )


@dataclass
class Compliance:
    """The force-guided insertion (``task.insertion_control: force``, :mod:`partial_servo.cell.compliance`):
    an approach along the rod's axis, then admittance on the commanded pose (axial force
    regulation, lateral and tilt compliance about the rod's end), a search guided by the sensed moment while the rod
    rests on the pipe's face, and a back-off above ``backoff_fraction`` of ``task.max_force_n``."""

    period: float = key(
        0.02, "The force loop's period (a multiple of task.plant.time_step).", unit="s", range="(0, 0.1]"
    )
    contact_force_n: float = key(
        1.5, "A sensed force above this ends the approach: contact.", unit="N", range="(0, 1000]"
    )
    target_force_n: float = key(
        5.0, "The axial force the insertion presses with in the bore.", unit="N", range="(0, 1000]"
    )
    search_force_n: float = key(
        2.0, "The axial force it presses with on the pipe's face (the search).", unit="N", range="(0, 1000]"
    )
    backoff_fraction: float = key(0.75, "Above this fraction of task.max_force_n the arm backs off.", range="(0, 1]")
    approach_speed: float = key(
        0.05, "The approach's speed along the rod, far from the pipe.", unit="m/s", range="(0, 0.2]"
    )
    slow_speed: float = key(0.015, "The approach's speed near the pipe.", unit="m/s", range="(0, 0.2]")
    slow_margin: float = key(
        0.005,
        "The approach slows this far before the expected contact (the hover's height above the pipe).",
        unit="m",
        range="[0, 0.5]",
    )
    insert_speed: float = key(0.03, "The fastest descent in contact.", unit="m/s", range="(0, 0.2]")
    axial_admittance: float = key(
        0.005, "Descent speed per newton below the target force.", unit="m/(N s)", range="(0, 1]"
    )
    lateral_admittance: float = key(
        0.002, "Lateral speed of the command per newton of sensed lateral force.", unit="m/(N s)", range="[0, 1]"
    )
    tilt_admittance: float = key(
        0.5,
        "Rotation speed of the command about the rod's end per newton metre of sensed moment there (in the bore).",
        unit="rad/(N m s)",
        range="[0, 100]",
    )
    max_tilt: float = key(0.02, "The tilt compliance's largest change of each slope (alpha, beta).", range="[0, 0.2]")
    search_speed: float = key(
        0.005,
        "The search's speed across the rod's axis, towards where the sensed moment puts the bore.",
        unit="m/s",
        range="(0, 0.1]",
    )
    search_radius: float = key(
        0.003, "The search's farthest slide: beyond it the search gives up.", unit="m", range="(0, 0.02]"
    )
    dwell: float = key(0.1, "Time in contact before the search starts.", unit="s", range="[0, 60]")
    entry_drop: float = key(
        0.001,
        "The rod is in the bore once it has gone this much deeper than where it first touched.",
        unit="m",
        range="(0, 0.1]",
    )
    catch_drop: float = key(
        0.00005,
        "The search waits while the rod is this much deeper than where it first touched (it caught the edge).",
        unit="m",
        range="(0, 0.1]",
    )
    give_up_time: float = key(
        6.0, "The insertion gives up this long after the rod first touched the pipe.", unit="s", range="(0, 600]"
    )
    backoff_distance: float = key(0.001, "How far each back-off retracts.", unit="m", range="(0, 0.02]")
    max_backoffs: int = key(5, "Back-offs before the insertion gives up.", range="[0, 100]")

    def validate(self):
        # Each key's declared range is the loader's (scenario/ranges.py); what else holds:
        require(
            isinstance(self.max_backoffs, int),
            f"task.compliance.max_backoffs must be an integer; got {self.max_backoffs!r}",
        )
        require(
            self.contact_force_n < min(self.target_force_n, self.search_force_n),
            "task.compliance.contact_force_n must be below task.compliance.target_force_n and search_force_n",
        )


def cell_config_types():
    """(MultibodyPlantConfig, VisualizationConfig): Drake's types of the cell's ``task.plant``
    and ``task.visualization``, imported on first use and then set as those fields' types.

    Not imported with this module: pydrake.visualization (which loads matplotlib) and
    pydrake.multibody are most of a kinematic run's start-up. The two fields are annotated by
    name; their default factories call this, so the types are in place before
    ``yaml_load_typed`` reads them (it makes the task, then reads its fields), and the loader's
    key checks call it before they walk the cell's fields."""
    from pydrake.multibody.plant import MultibodyPlantConfig
    from pydrake.visualization import VisualizationConfig

    station_config_types()
    fields = InsertionCell.__dataclass_fields__
    for name, kind in (("plant", MultibodyPlantConfig), ("visualization", VisualizationConfig)):
        if fields[name].type is not kind:
            fields[name].type = InsertionCell.__annotations__[name] = kind
    return MultibodyPlantConfig, VisualizationConfig


def _cell_plant_default():
    MultibodyPlantConfig, _ = cell_config_types()
    # A 20 ms step: 20 plant steps per 0.4 s look; settling, contact and insertion measured
    # against the former 2 ms in docs/ROBOT_CELL.md ("The plant's step").
    return MultibodyPlantConfig(time_step=0.02, contact_model="point", discrete_contact_approximation="lagged")


def _cell_visualization_default():
    _, VisualizationConfig = cell_config_types()
    return VisualizationConfig(publish_proximity=False, publish_contacts=True, publish_inertia=False)


@dataclass
class JointLimits:
    """The arm's joint-limit avoidance: a secondary task of every IK solve in the null space of
    the 5-D rod-pose task (the rod's spin about its own axis; :mod:`partial_servo.maths.redundancy`,
    :class:`partial_servo.cell.arm_kinematics.JointLimitAvoidance`). With the straight tool that
    spin is joint 6 alone (docs/ROBOT_CELL.md, "Joint limits and the arm's spare freedom")."""

    avoid: bool = key(False, "Use the arm's spare freedom to keep its joints away from their limits.")
    activation: float = key(
        0.1,
        "The outer fraction of each joint's range, at either end, where the avoidance acts (ViSP's rho).",
        range="(0, 0.5)",
    )
    gain: float = key(0.5, "The fraction of a joint's depth into that zone undone per IK iteration.", range="(0, 1]")

    def validate(self):
        require(isinstance(self.avoid, bool), f"task.joint_limits.avoid must be true or false; got {self.avoid!r}")
        for name, low, high, closed in (("activation", 0.0, 0.5, False), ("gain", 0.0, 1.0, True)):
            value = getattr(self, name)
            finite(f"task.joint_limits.{name}", value)
            inside = low < value and (value <= high if closed else value < high)
            require(
                inside, f"task.joint_limits.{name} must lie in ({low:g}, {high:g}{']' if closed else ')'}; got {value}"
            )


@dataclass
class InsertionCell(RodGeometry):
    """The robot cell (paper sec. 5): a MultibodyPlant arm holding a rod (the tool), a hollow
    tilted pipe (the part) on a turntable that carries the camera (a rendered RgbdSensor),
    crossing-point measurements, alignment then insertion. The image's focal length is camera.f.
    The cell's models are ``station`` (:mod:`partial_servo.scenario.tasks.station`; default: the
    shipped 6-joint cell, models/arm6_station.yaml).
    """

    p0: List[float] = key(
        factory=lambda: [0.03, 0.08, -0.03, 0.3, -0.25],
        doc="The initial pose error P = (X, Y, Z, alpha - alpha_d, beta - beta_d): the rod's lower end "
        "from the pipe's top [m] and the slope errors of its direction.",
        unit="m (slopes: 1)",
        range="[-1000, 1000]",
    )
    pipe_length: float = key(0.12, "The pipe's length.", unit="m", range="(0, 10]")
    rod_length: float = key(
        0.10,
        "The tool's length, from its near end to its tip (the rod's image: the estimator's model); "
        "it must match the tool's model.",
        unit="m",
        range="(0, 10]",
    )
    rod_radius: float = key(0.005, "The tool's radius; it must match the tool's model.", unit="m", range="(0, 1]")
    bore_radius: float = key(
        0.007,
        "The pipe's inner radius.",
        unit="m",
        range="(task.rod_radius, task.outer_radius)",
    )
    outer_radius: float = key(0.010, "The pipe's outer radius.", unit="m", range="(task.bore_radius, 1]")
    bore_segments: int = key(
        16,
        "The wall pieces around the bore: a regular polygon of inradius bore_radius, whose corners stand "
        "1 / cos(pi / n) - 1 beyond its flats (16: 1.9 %; 96: 0.05 %, 4 um at 7 mm).",
        range="[8, 256]",
    )
    chamfer: float = key(
        0.0,
        "A 45-degree chamfer at the pipe's mouth: the bore widens by this much at the top (0: none).",
        unit="m",
        range="[0, task.outer_radius - task.bore_radius)",
    )
    pipe_top_height: float = key(
        0.30,
        "The pipe's upper end above the floor (its lowest point must clear the turntable by 10 mm).",
        unit="m",
        range="[0, 3]",
    )
    base_distance: float = key(
        0.65,
        "The arm's base from the table's centre, towards -x: where the station's frame `arm_base` stands.",
        unit="m",
        range="(0.3, 5]",
    )
    base_yaw: float = key(
        0.0,
        "The station's frame `arm_base` turned about the vertical by this angle (0: its x axis towards the "
        "table's centre).",
        unit="rad",
        range="[-pi, pi]",
    )
    width: int = key(640, "The rendered image's width.", unit="px", range="[64, 8192]")
    height: int = key(480, "The rendered image's height.", unit="px", range="[64, 8192]")
    line_spacing: int = key(20, "The spacing of the crossing-point lines.", unit="px", range="[2, 1000]")
    goal_offset_px: float = key(
        80.0, "The alignment goal's height above the pipe's upper end in the image.", unit="px", range="(0, 1e4]"
    )
    alignment: Alignment = key(factory=Alignment, doc="When the alignment stage ends and the insertion begins.")
    insertion_depth: float = key(
        0.02, "The run stops when the rod's end is this deep in the pipe.", unit="m", range="(0, task.pipe_length)"
    )
    jam_force_n: float = key(
        2.0,
        "With the vision push, a rod that stops advancing in the insertion stage with a sensed wrist force "
        "above this is jammed (the run stops; `cell.outcome.jammed_rows`); the force-guided insertion is "
        "jammed when its rule gives up.",
        unit="N",
        range="(0, 1000]",
    )
    insertion_push: float = key(
        0.025,
        "With controller.name `estimating`: the longest push per look of the insertion, made open loop "
        "on the estimate (`cell.estimating`).",
        unit="m",
        range="(0, 0.1]",
    )
    push_along_rod: bool = key(True, "The insertion's vertical move follows the rod's own axis.")
    insertion_control: str = key(
        "vision",
        "The insertion stage: `vision` (pushes along the rod, today's open-loop insertion) or `force` "
        "(force-guided and compliant under task.max_force_n, task.compliance).",
        choices=("vision", "force"),
    )
    max_force_n: float = key(
        20.0,
        "The force limit: the force-guided insertion backs off before the sensed wrist force reaches it; "
        "the summary's `force_limit_exceeded` reports a run whose wrist force went above it.",
        unit="N",
        range="(0, 1e4]",
    )
    compliance: Compliance = key(factory=Compliance, doc="The force-guided insertion's parameters.")
    tool_tilt: float = key(
        0.0,
        "The tool's angle to the flange's axis: the tool's weld (the `add_weld` directive of "
        "task.station.tool.body) turned by it about the flange's z axis. 0 is the straight tool, whose "
        "spin is the last joint alone; a tilted tool's spin moves the wrist's other joints too.",
        unit="rad",
        range="[0, 1]",
    )
    joint_limits: JointLimits = key(factory=JointLimits, doc="The arm's joint-limit avoidance.")
    plant: "MultibodyPlantConfig" = key(  # noqa: F821 (see cell_config_types)
        factory=_cell_plant_default, doc="Drake's MultibodyPlantConfig of the cell's plant."
    )
    visualization: "VisualizationConfig" = key(  # noqa: F821
        factory=_cell_visualization_default, doc="Drake's VisualizationConfig (Meshcat)."
    )
    station: Station = key(
        factory=default_station,
        doc="The cell's models, and the frames and joints the task names in them "
        "(`partial_servo.scenario.tasks.station`; docs/YOUR_OWN_CELL.md).",
    )

    label = "robot cell"

    def validate(self):
        RodGeometry.validate(self)
        for name in (
            "rod_radius",
            "bore_radius",
            "outer_radius",
            "pipe_top_height",
            "base_distance",
            "base_yaw",
            "goal_offset_px",
            "insertion_depth",
            "jam_force_n",
            "insertion_push",
            "chamfer",
            "max_force_n",
        ):
            finite(f"task.{name}", getattr(self, name))
        require(
            isinstance(self.bore_segments, int) and 8 <= self.bore_segments <= 256,
            f"task.bore_segments must be an integer in [8, 256]; got {self.bore_segments!r}",
        )
        require(
            0.0 <= self.chamfer < self.outer_radius - self.bore_radius and self.chamfer < self.pipe_length,
            f"task.chamfer must lie in [0, task.outer_radius - task.bore_radius) = [0, "
            f"{self.outer_radius - self.bore_radius:.4g}) m; got {self.chamfer}",
        )
        require(
            64 <= self.width <= 8192 and 64 <= self.height <= 8192,
            "task.width and task.height must lie in [64, 8192] px",
        )
        require(self.rod_radius > 0.0, f"task.rod_radius must be positive; got {self.rod_radius}")
        require(
            self.rod_radius < self.bore_radius < self.outer_radius,
            f"task.bore_radius must exceed the rod's radius (task.rod_radius = {self.rod_radius} m) and be "
            "below task.outer_radius",
        )
        tilt = math.atan(math.hypot(self.alpha_d, self.beta_d))
        lowest = self.pipe_top_height - self.pipe_length * math.cos(tilt) - self.outer_radius * math.sin(tilt)
        require(
            lowest > CELL_PLATTER_TOP + 0.01,
            f"the pipe's lowest point ({lowest:.3f} m) must clear the turntable's platter (top at "
            f"{CELL_PLATTER_TOP} m) by 10 mm: raise task.pipe_top_height or shorten task.pipe_length",
        )
        require(self.line_spacing >= 2, "task.line_spacing must be at least 2 px")
        require(self.goal_offset_px > 0.0, "task.goal_offset_px must be positive")
        self.alignment.validate()
        require(
            0.0 < self.insertion_depth < self.pipe_length,
            "task.insertion_depth must lie between 0 and the pipe's length",
        )
        require(self.base_distance > 0.3, "task.base_distance must exceed 0.3 m")
        require(-math.pi <= self.base_yaw <= math.pi, f"task.base_yaw must lie in [-pi, pi] rad; got {self.base_yaw}")
        require(self.jam_force_n > 0.0, "task.jam_force_n must be positive [N]")
        require(0.0 < self.insertion_push <= 0.1, "task.insertion_push must lie in (0, 0.1] m")
        require(
            self.insertion_control in ("vision", "force"),
            f"task.insertion_control must be vision or force; got {self.insertion_control!r}",
        )
        require(self.max_force_n > 0.0, "task.max_force_n must be positive [N]")
        finite("task.tool_tilt", self.tool_tilt)
        require(0.0 <= self.tool_tilt <= 1.0, f"task.tool_tilt must lie in [0, 1] rad; got {self.tool_tilt}")
        self.joint_limits.validate()
        self.compliance.validate()
        self.station.validate()
        require(
            max(self.compliance.target_force_n, self.compliance.search_force_n)
            < self.compliance.backoff_fraction * self.max_force_n,
            "task.compliance.target_force_n and search_force_n must be below "
            "task.compliance.backoff_fraction * task.max_force_n",
        )
        validate_plant_config(self.plant, "task.plant")
        steps = self.compliance.period / self.plant.time_step
        require(
            self.insertion_control != "force" or (abs(steps - round(steps)) < 1e-9 and round(steps) >= 1),
            f"task.compliance.period ({self.compliance.period:g} s) must be a whole multiple of "
            f"task.plant.time_step ({self.plant.time_step:g} s)",
        )
        require(
            self.plant.contact_model != "hydroelastic",
            "task.plant.contact_model: the cell's arm links and platter have point-contact shapes only; "
            "use point (the default) or hydroelastic_with_fallback (the rod and the pipe hydroelastic)",
        )
        finite("task.visualization.publish_period", self.visualization.publish_period)
        require(self.visualization.publish_period > 0.0, "task.visualization.publish_period must be positive")
        require(
            self.visualization.lcm_bus == "default",
            "task.visualization.lcm_bus must stay 'default': the cell's visualization publishes "
            "to Meshcat only (its LCM half goes to an in-memory bus)",
        )

    @property
    def clearance(self):
        """Radial clearance between the rod and the bore [m]."""
        return self.bore_radius - self.rod_radius

    def image_error(self, q, X_WC, camera, noise=None):
        raise TypeError("the robot cell measures rendered images (partial_servo.cell), not a model")

    @classmethod
    def resolve_field_types(cls):
        """Bind Drake's config types of ``plant``, ``visualization`` and the station's
        ``directives`` and ``camera`` (:func:`cell_config_types`)."""
        cell_config_types()

    @classmethod
    def defaults_for(cls, keys):
        """The task's defaults under a scenario file whose task gives ``keys``: with a ``station``
        block the station starts empty (:class:`partial_servo.scenario.tasks.station.Station`),
        not from the shipped cell, so that a user's cell inherits no name, gain or home of the
        shipped arm (a key it leaves out is refused as unset); ``--set task.station.*`` still
        changes one key of the station the file has."""
        return cls(station=Station()) if "station" in keys else cls()

    def resolve_paths(self, folder):
        """Relative ``station.package_map`` folders start at ``folder`` (the scenario file's)."""
        self.station.resolve_paths(folder)

    def float_image_error(self, camera):
        """None: the cell measures rendered images."""
        return None


register_task(
    TaskKind(
        block=InsertionCell,
        diagram="partial_servo.cell.diagram:build_cell_diagram",
        estimator=True,
        not_applicable={
            "camera.measurement": "the cell renders its images with a real (perspective) camera",
            "camera.pixel_noise": "the cell measures rendered images",
            "camera.step_error": "the cell's turntable is driven to its commanded angle by its PD (logged as theta)",
            "stop.eps": "the cell stops at task.insertion_depth",
        },
        validate=check_cell,
        figures="partial_servo.report.cell_figures:cell_figures",
        figure_renders="partial_servo.report.cell_figures:FIGURE_RENDERS",
        summary_line="partial_servo.report.summary_lines:insertion_line",
        meshcat=True,
        lcm=True,
        sweep=False,
        retarget="partial_servo.cell.retarget:retarget_cell",
        resettable=(
            "task.p0",
            "camera.theta0",
            "calibration.r_error",
            "calibration.f_error",
            "calibration.base_to_table_error",
        ),
    )
)
