"""The scenario: one dataclass of small config blocks, the task chosen by a YAML tag.

Every default lives here, once. Each block checks its own ranges (``validate``); checks that
need two blocks (the camera step and the policy, the camera's circle and the pipe) are
:meth:`Scenario.validate`'s. SI units: metres, radians, seconds; focal lengths and image errors
in pixels. ``task.p0`` is always the initial pose *error* P (seed notation); for the rod tasks
P = (X, Y, Z, alpha - alpha_d, beta - beta_d).

The task variants (YAML tags ``!PointTask``, ``!RodTask``, ``!StereoRods``, ``!InsertionCell``,
``!IbvsPoints``) also carry the task's geometry and its error measures (goal pose, convergence
test), so nothing downstream compares task names: it asks the task.

This module must not use ``from __future__ import annotations``: ``yaml_load_typed`` reads the
annotations as types.
"""

import logging
import math
from dataclasses import dataclass, field
from typing import List

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from partial_servo import ibvs
from partial_servo.camera_policies import POLICIES, PolicyParameters
from partial_servo.frames import camera_pose_in_world
from partial_servo.jacobians import DEFAULT_RANK_TOLERANCE, ControllerParameters, numerical_rank
from partial_servo.multiview import EstimatorModel
from partial_servo.projection import MEASUREMENT_MODELS, point_image_error, rod_direction, rod_image_error
from partial_servo.tasks import POINT_2D, ROD_3D

_logger = logging.getLogger(__name__)

# The rod held by the cell's arm (models/arm6.urdf): radius and length [m].
CELL_ROD_RADIUS = 0.005
CELL_PLATTER_TOP = 0.02  # [m], models/turntable.urdf
CELL_MIN_PERIOD = 0.3  # [s]: the arm and the table settle within it (docs/ROBOT_CELL.md)
CELL_ROD_LENGTH = 0.10


class ScenarioError(ValueError):
    """A scenario file or override that cannot be used; the message is one line for users."""


def require(condition, message):
    """Raise :class:`ScenarioError` with ``message`` unless ``condition``."""
    if not condition:
        raise ScenarioError(message)


def _finite(name, value):
    require(value is not None and math.isfinite(value), f"{name} must be a finite number (got {value})")


def _finite_list(name, values, size=None):
    require(values is not None, f"{name} must be set")
    if size is not None:
        require(len(values) == size, f"{name} must have {size} entries; got {len(values)}")
    require(all(v is not None and math.isfinite(v) for v in values), f"{name} must hold finite numbers")


# ---------------------------------------------------------------------------------------------
# The task variants.


@dataclass
class PointTask:
    """The reduced 2-D task (seed sec. 4.1): a point on a plane, a camera on a circle about it.

    ``p0``: the initial position (X, Z) of the point [m] (the seed: (7, 7)).
    """

    p0: List[float] = field(default_factory=lambda: [7.0, 7.0])

    maths = POINT_2D
    label = "point task"
    unmeasurable = "the point is behind the camera"

    def validate(self):
        _finite_list("task.p0", self.p0, self.maths.pose_size)

    def goal_pose(self):
        """Absolute pose of the goal in T: the origin."""
        return np.zeros(2)

    def initial_pose(self):
        """Absolute initial pose q0 = goal + p0."""
        return self.goal_pose() + np.asarray(self.p0, dtype=float)

    def errors(self, q):
        """Named true errors of poses q (..., 2): ``distance`` [m] to the goal."""
        return {"distance": np.linalg.norm(np.asarray(q) - self.goal_pose(), axis=-1)}

    def converged(self, q, stop):
        """Whether poses q (..., 2) are within ``stop.eps`` of the goal."""
        return self.errors(q)["distance"] < stop.eps

    def image_error(self, q, X_WC, camera, noise=None):
        """(E, valid) of the true pose q seen from X_WC by ``camera`` (seed eq. 3's ix)."""
        return point_image_error(q, X_WC, camera.f, camera.measurement, (0.0, 0.0, 0.0), noise)


def rod_angle_error_deg(q, alpha_d, beta_d):
    """Angle [deg] between the rod's direction (alpha, 1, beta) and the pipe's, for q (..., 5)."""
    q = np.asarray(q)
    cosine = np.sum(
        rod_direction(q[..., 3], q[..., 4]) * rod_direction(np.asarray(alpha_d), np.asarray(beta_d)), axis=-1
    )
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


@dataclass
class RodGeometry:
    """What the rod tasks share: a rod to align with a pipe whose direction is (alpha_d, 1,
    beta_d), its pose error P = (X, Y, Z [m], alpha - alpha_d, beta - beta_d), the errors and
    the convergence test. Not a task of its own (no YAML tag).

    ``p0``: the initial P; ``rod_length``, ``pipe_length`` [m].
    """

    p0: List[float] = field(default_factory=lambda: [0.05, 0.10, -0.06, 0.3, -0.2])
    alpha_d: float = 0.2
    beta_d: float = -0.1
    rod_length: float = 0.1
    pipe_length: float = 0.1

    maths = ROD_3D
    label = "rod task"
    unmeasurable = "a point of the rods is behind the camera, or a rod is horizontal in the image"

    def validate(self):
        _finite_list("task.p0", self.p0, self.maths.pose_size)
        _finite("task.alpha_d", self.alpha_d)
        _finite("task.beta_d", self.beta_d)
        _finite("task.rod_length", self.rod_length)
        _finite("task.pipe_length", self.pipe_length)
        require(
            self.rod_length > 0.0 and self.pipe_length > 0.0, "task.rod_length and task.pipe_length must be positive"
        )

    def goal_pose(self):
        """Absolute pose of the goal in T: the pipe's upper end and direction."""
        return np.array([0.0, 0.0, 0.0, self.alpha_d, self.beta_d])

    def initial_pose(self):
        return self.goal_pose() + np.asarray(self.p0, dtype=float)

    def errors(self, q):
        """Named true errors of poses q (..., 5): ``position`` [m] of the rod's lower end from
        the pipe's upper end, ``angle_deg`` between the rod and the pipe."""
        P = np.asarray(q) - self.goal_pose()
        return {
            "position": np.linalg.norm(P[..., :3], axis=-1),
            "angle_deg": rod_angle_error_deg(q, self.alpha_d, self.beta_d),
        }

    def converged(self, q, stop):
        """|(X, Y, Z)| < ``stop.eps`` and the rod-pipe angle < ``stop.angle_tolerance_deg``."""
        errors = self.errors(q)
        return (errors["position"] < stop.eps) & (errors["angle_deg"] < stop.angle_tolerance_deg)

    def image_error(self, q, X_WC, camera, noise=None):
        """(E, valid) of the true pose q seen from X_WC by ``camera`` (seed eq. 8's measurements)."""
        return rod_image_error(
            q,
            X_WC,
            camera.f,
            camera.measurement,
            self.alpha_d,
            self.beta_d,
            self.rod_length,
            self.pipe_length,
            (0.0, 0.0, 0.0),
            noise,
        )


@dataclass
class RodTask(RodGeometry):
    """The 3-D rod task (seed sec. 4.2) with the kinematic (ideal) robot and one camera on a
    turntable."""


@dataclass
class Occlusion:
    """Which cameras of the stereo pair are available at each step.

    ``probability``: each camera occluded independently with this probability per step;
    ``pattern``: rows of 0/1, one entry per camera, cycled step by step (overrides probability);
    ``seed``: seed of the random occlusions (step j's draw depends only on (seed, j)).
    """

    probability: float = 0.5
    pattern: list[list[float]] = field(default_factory=list)
    seed: int = 0

    def validate(self, camera_count):
        require(
            self.probability is not None and 0.0 <= self.probability < 1.0,
            f"task.occlusion.probability must lie in [0, 1); got {self.probability}",
        )
        for row in self.pattern:
            require(
                len(row) == camera_count and all(v in (0.0, 1.0) for v in row),
                f"task.occlusion.pattern rows must hold one 0 or 1 per camera; got {row}",
            )
        require(self.seed is not None and self.seed >= 0, f"task.occlusion.seed must be >= 0; got {self.seed}")

    def available(self, step_index, camera_count):
        """(n,) bool availability of each of ``camera_count`` cameras at step j."""
        if self.pattern:
            return np.asarray(self.pattern[step_index % len(self.pattern)], dtype=float) > 0.5
        draw = np.random.default_rng([self.seed, step_index]).random(camera_count)
        return draw >= self.probability


@dataclass
class StereoRods(RodGeometry):
    """The rod task with fixed cameras occluded in turn (seed secs. 1 and 3): each step the same
    generic controller uses the rows of the cameras that see the rods.

    ``camera_angles``: theta of each fixed camera on the circle of radius camera.r [rad].
    """

    camera_angles: List[float] = field(default_factory=lambda: [0.0, 1.2])
    occlusion: Occlusion = field(default_factory=Occlusion)

    label = "stereo pair"

    def validate(self):
        RodGeometry.validate(self)
        require(len(self.camera_angles) >= 1, "task.camera_angles must name at least one camera")
        _finite_list("task.camera_angles", self.camera_angles)
        self.occlusion.validate(len(self.camera_angles))

    def spanning_problem(self, k, rank_tolerance=DEFAULT_RANK_TOLERANCE):
        """Why no block of views can span the pose space (Theorem 1), or None.

        Every view the loop ever gets is one of the cameras that the occlusion makes available
        at some step: all of them with a random occlusion (its probability is below 1), those of
        the pattern's rows with a pattern. The weak-perspective Jacobians of those cameras
        (``k``: the controller's image scale f / r [px/m]), stacked, must have rank
        ``pose_size``; else the pose error along their common null space is never measured and
        the loop cannot converge, however long it runs."""
        size = self.maths.pose_size
        if self.occlusion.pattern:
            seen = sorted({i for row in self.occlusion.pattern for i, v in enumerate(row) if v > 0.5})
            where = f"task.occlusion.pattern {self.occlusion.pattern} makes " + (
                f"only camera(s) {', '.join(str(i + 1) for i in seen)} available" if seen else "no camera available"
            )
        else:
            seen = list(range(len(self.camera_angles)))
            where = f"task.camera_angles {list(self.camera_angles)}"
        if seen:
            stacked = np.concatenate([self.maths.weak_jacobian(float(self.camera_angles[i]), k) for i in seen])
            rank = numerical_rank(stacked, rank_tolerance)
        else:
            rank = 0
        if rank >= size:
            return None
        if seen and self.occlusion.pattern:
            # Say whether the cameras themselves could span it, had the pattern used them all.
            every = np.concatenate([self.maths.weak_jacobian(float(t), k) for t in self.camera_angles])
            if numerical_rank(every, rank_tolerance) < size:
                where += f" (and task.camera_angles {list(self.camera_angles)} could not either)"
        reason = ""
        if len(seen) > 1:
            reason = "; cameras at the same angle, or pi apart (theta and theta + pi see the same rows), add no rows"
        return (
            f"{where}: the stacked weak-perspective Jacobian of every view the loop ever gets has "
            f"rank {rank} < {size}, so no block of views spans the {size}-D pose space (Theorem 1)"
            f"{reason}; the pose error along its null space is never measured and the loop cannot "
            "converge"
        )


@dataclass
class Alignment:
    """The cell's switch from alignment to insertion: |ix| < ``px`` [px] and |i_alpha| <
    ``slope`` on ``steps`` consecutive images whose camera angles span ``span`` [rad] (iy is
    not checked; the seed's loop sweeps the camera on while such a run lasts; with the
    estimating controller the estimate must agree, see :mod:`partial_servo.cell.fewest_looks`)."""

    px: float = 1.5
    slope: float = 0.01
    steps: int = 6
    span: float = 1.6

    def validate(self):
        for name in ("px", "slope", "span"):
            _finite(f"task.alignment.{name}", getattr(self, name))
        require(
            self.px > 0.0 and self.slope > 0.0 and self.steps >= 1 and self.span >= 0.0,
            "task.alignment: px, slope and steps must be positive and span >= 0",
        )


# The strings Drake's configs accept (checked here: Drake's own failure is a traceback).
CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")
DISCRETE_CONTACT_APPROXIMATIONS = ("", "tamsi", "sap", "similar", "lagged")
CONTACT_SURFACES = ("triangle", "polygon")


def validate_plant_config(config, where):
    """Ranges of Drake's MultibodyPlantConfig (the cell's ``task.plant``)."""
    for name in ("time_step", "penetration_allowance", "stiction_tolerance", "sap_near_rigid_threshold"):
        _finite(f"{where}.{name}", getattr(config, name))
    require(config.time_step > 0.0, f"{where}.time_step must be positive (a discrete plant)")
    require(
        config.penetration_allowance > 0.0 and config.stiction_tolerance > 0.0,
        f"{where}.penetration_allowance and {where}.stiction_tolerance must be positive",
    )
    require(config.sap_near_rigid_threshold >= 0.0, f"{where}.sap_near_rigid_threshold must be >= 0")
    require(
        config.contact_model in CONTACT_MODELS,
        f"{where}.contact_model must be one of {', '.join(CONTACT_MODELS)}; got {config.contact_model!r}",
    )
    require(
        config.discrete_contact_approximation in DISCRETE_CONTACT_APPROXIMATIONS,
        f"{where}.discrete_contact_approximation must be one of "
        f"{', '.join(repr(v) for v in DISCRETE_CONTACT_APPROXIMATIONS)}; got {config.discrete_contact_approximation!r}",
    )
    require(
        config.contact_surface_representation in CONTACT_SURFACES,
        f"{where}.contact_surface_representation must be one of {', '.join(CONTACT_SURFACES)}",
    )


def validate_simulator_config(config):
    """Ranges of Drake's SimulatorConfig (``simulator``)."""
    require(
        config.integration_scheme in GetIntegrationSchemes(),
        f"simulator.integration_scheme must be one of {', '.join(GetIntegrationSchemes())}; "
        f"got {config.integration_scheme!r}",
    )
    for name in ("max_step_size", "accuracy", "target_realtime_rate", "start_time"):
        _finite(f"simulator.{name}", getattr(config, name))
    require(
        config.max_step_size > 0.0 and config.accuracy > 0.0,
        "simulator.max_step_size and simulator.accuracy must be positive",
    )
    require(config.target_realtime_rate >= 0.0, "simulator.target_realtime_rate must be >= 0 (0: as fast as possible)")
    require(config.start_time == 0.0, "simulator.start_time must be 0 (step j is at time j camera.period)")
    # Drake 1.51 has this field, newer releases do not (detected by capability, not by version).
    require(
        not getattr(config, "publish_every_time_step", False),
        "simulator.publish_every_time_step must be false: the pipeline samples its loggers once per look",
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
class InsertionCell(RodGeometry):
    """The robot cell (seed sec. 5): a MultibodyPlant arm (models/arm6.urdf) holding a rod, a
    hollow tilted pipe on a turntable that carries the camera (a rendered RgbdSensor),
    crossing-point measurements, alignment then insertion.

    ``p0``: the rod's lower end and direction relative to the pipe's top; ``bore_radius``,
    ``outer_radius`` [m] of the pipe (the rod's radius is 0.005 m); ``pipe_top_height`` [m]
    above the floor; ``base_distance``: the arm's base from the table's centre [m];
    ``width``, ``height``: the image [px] (the focal length is camera.f); ``line_spacing``: of
    the crossing-point lines [px]; ``goal_offset_px``: the alignment goal above the pipe's upper
    end [px]; ``insertion_depth``: the run stops when the rod's end is this deep [m];
    ``jam_force_n``: the contact force [N] above which a rod that stops advancing in the
    insertion stage is jammed (the run stops; see :func:`partial_servo.cell.diagram.jammed_rows`);
    ``insertion_push``: with controller.name estimating, the longest push per look of the
    insertion, made open loop on the estimate [m] (:mod:`partial_servo.cell.fewest_looks`);
    ``push_along_rod``: the insertion's vertical move follows the rod's own axis; ``plant``:
    Drake's MultibodyPlantConfig; ``visualization``: Drake's VisualizationConfig (Meshcat).
    """

    p0: List[float] = field(default_factory=lambda: [0.03, 0.08, -0.03, 0.3, -0.25])
    pipe_length: float = 0.12
    rod_length: float = CELL_ROD_LENGTH
    bore_radius: float = 0.007
    outer_radius: float = 0.010
    pipe_top_height: float = 0.30
    base_distance: float = 0.65
    width: int = 640
    height: int = 480
    line_spacing: int = 20
    goal_offset_px: float = 80.0
    alignment: Alignment = field(default_factory=Alignment)
    insertion_depth: float = 0.02
    jam_force_n: float = 2.0
    insertion_push: float = 0.025
    push_along_rod: bool = True
    plant: "MultibodyPlantConfig" = field(default_factory=_cell_plant_default)  # noqa: F821 (see cell_config_types)
    visualization: "VisualizationConfig" = field(default_factory=_cell_visualization_default)  # noqa: F821

    label = "robot cell"

    def validate(self):
        RodGeometry.validate(self)
        require(
            self.rod_length == CELL_ROD_LENGTH,
            f"task.rod_length is fixed by models/arm6.urdf ({CELL_ROD_LENGTH} m) in the robot cell",
        )
        for name in (
            "bore_radius",
            "outer_radius",
            "pipe_top_height",
            "base_distance",
            "goal_offset_px",
            "insertion_depth",
            "jam_force_n",
            "insertion_push",
        ):
            _finite(f"task.{name}", getattr(self, name))
        require(
            64 <= self.width <= 8192 and 64 <= self.height <= 8192,
            "task.width and task.height must lie in [64, 8192] px",
        )
        require(
            CELL_ROD_RADIUS < self.bore_radius < self.outer_radius,
            f"task.bore_radius must exceed the rod's radius ({CELL_ROD_RADIUS} m) and be below task.outer_radius",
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
        require(self.jam_force_n > 0.0, "task.jam_force_n must be positive [N]")
        require(0.0 < self.insertion_push <= 0.1, "task.insertion_push must lie in (0, 0.1] m")
        validate_plant_config(self.plant, "task.plant")
        require(
            self.plant.contact_model != "hydroelastic",
            "task.plant.contact_model: the cell's arm links and platter have point-contact shapes only; "
            "use point (the default) or hydroelastic_with_fallback (the rod and the pipe hydroelastic)",
        )
        _finite("task.visualization.publish_period", self.visualization.publish_period)
        require(self.visualization.publish_period > 0.0, "task.visualization.publish_period must be positive")
        require(
            self.visualization.lcm_bus == "default",
            "task.visualization.lcm_bus must stay 'default': the cell's visualization publishes "
            "to Meshcat only (its LCM half goes to an in-memory bus)",
        )

    @property
    def clearance(self):
        """Radial clearance between the rod and the bore [m]."""
        return self.bore_radius - CELL_ROD_RADIUS

    def image_error(self, q, X_WC, camera, noise=None):
        raise TypeError("the robot cell measures rendered images (partial_servo.cell), not a model")


@dataclass
class IbvsPoints:
    """Image-based visual servoing of point features with a free-flying eye-in-hand camera
    (ViSP's ``tutorial-ibvs-4pts``; the mathematics in :mod:`partial_servo.ibvs`): the seed's
    general controller dP = -lam pinv(J) E on its classic full-information instance, J the
    interaction matrix L of the points' normalised image coordinates.

    ``points``: the object's points in its frame O [m] (four for ViSP's square; two give the
    partial-information variant, rank 4 of 6); ``desired_pose``: the desired camera pose cdMo as
    ViSP's pose vector (tx, ty, tz [m], tux, tuy, tuz [rad], a theta-u rotation vector);
    ``p0``: the initial pose error in the same coordinates (the initial cMo is desired_pose +
    p0, entry by entry); ``interaction``: the interaction matrix fed to the controller,
    ``current`` (at the current features and true depths), ``desired`` or ``mean`` (ViSP's
    CURRENT, DESIRED, MEAN); ``principal_point`` (u0, v0) [px] and ``image_size`` (width,
    height) [px]: the intrinsics of the pixel figures, with the focal length camera.f [px].

    The shared blocks: camera.period is the sampling time dt [s]; controller.lam the gain
    [1/s] of V = -lam pinv(L) E (the seed's gain per step is lam dt); stop.eps the tolerance on
    |E| (normalised image units); stop.max_steps the most velocity commands.
    """

    points: list[list[float]] = field(
        default_factory=lambda: [[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]]
    )
    desired_pose: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.75, 0.0, 0.0, 0.0])
    p0: List[float] = field(
        default_factory=lambda: [0.15, -0.1, 0.25, 10 * math.pi / 180, -10 * math.pi / 180, 50 * math.pi / 180]
    )
    interaction: str = "current"
    principal_point: List[float] = field(default_factory=lambda: [320.0, 240.0])
    image_size: List[int] = field(default_factory=lambda: [640, 480])

    label = "IBVS task"
    unmeasurable = "a point is behind the camera"

    @property
    def maths(self):
        """The task's sizes (:func:`partial_servo.ibvs.point_feature_task`): pose 6, E 2n."""
        return ibvs.point_feature_task(len(self.points))

    def validate(self):
        require(
            self.points is not None and 1 <= len(self.points) <= 1000, "task.points must list between 1 and 1000 points"
        )
        for index, point in enumerate(self.points):
            _finite_list(f"task.points[{index}]", point, 3)
        require(
            len({tuple(point) for point in self.points}) == len(self.points),
            "task.points must be distinct (a repeated point repeats its rows of L)",
        )
        _finite_list("task.desired_pose", self.desired_pose, 6)
        _finite_list("task.p0", self.p0, 6)
        require(
            self.interaction in ibvs.INTERACTIONS,
            f"task.interaction must be one of {', '.join(ibvs.INTERACTIONS)}; got {self.interaction!r}",
        )
        _finite_list("task.principal_point", self.principal_point, 2)
        require(
            self.image_size is not None
            and len(self.image_size) == 2
            and all(isinstance(v, int) and 16 <= v <= 16384 for v in self.image_size),
            f"task.image_size must be two whole numbers of pixels in [16, 16384]; got {self.image_size}",
        )
        for name, pose in (
            ("task.desired_pose", self.goal_pose()),
            ("task.p0 (the initial pose is task.desired_pose + task.p0)", self.initial_pose()),
        ):
            _, _, valid = ibvs.project_points(ibvs.camera_pose_vector(pose), self.object_points())
            require(valid, f"{name}: {self.unmeasurable} (every point needs a positive depth)")

    def object_points(self):
        """(n, 3) the points in O [m] (O is the IBVS diagram's world frame)."""
        return np.asarray(self.points, dtype=float)

    def goal_pose(self):
        """The desired pose vector of cMo (6,)."""
        return np.asarray(self.desired_pose, dtype=float)

    def initial_pose(self):
        """The initial pose vector of cMo, goal + p0 (6,)."""
        return self.goal_pose() + np.asarray(self.p0, dtype=float)

    def desired_features(self):
        """(s* (2n,), Z* (n,) [m]) of the points seen from the desired pose."""
        s_star, Z_star, _ = ibvs.project_points(ibvs.camera_pose_vector(self.goal_pose()), self.object_points())
        return s_star, Z_star

    def errors(self, q):
        """Named true errors of pose vectors q (..., 6): the camera's ``translation`` [m] and
        ``rotation`` [rad] from the desired camera pose (:func:`partial_servo.ibvs.camera_pose_error`)."""
        q = np.asarray(q, dtype=float)
        rows = np.array([ibvs.camera_pose_error(row, self.goal_pose()) for row in q.reshape(-1, 6)])
        return {"translation": rows[:, 0].reshape(q.shape[:-1]), "rotation": rows[:, 1].reshape(q.shape[:-1])}

    def done(self, image_error, stop):
        """Whether |E| < stop.eps (normalised image units), for E (..., 2n)."""
        return np.linalg.norm(np.asarray(image_error), axis=-1) < stop.eps

    def travel(self, q):
        """The camera centre's path length [m] through pose vectors q (n, 6)."""
        centres = np.array([ibvs.camera_centre(row) for row in np.asarray(q, dtype=float).reshape(-1, 6)])
        return float(np.sum(np.linalg.norm(np.diff(centres, axis=0), axis=1)))


# ---------------------------------------------------------------------------------------------
# The blocks shared by every task.


@dataclass
class Camera:
    """The true camera(s): on a turntable about the goal, or the stereo pair's fixed cameras.

    ``theta0``: initial angle [rad] (seed eq. 11); ``step``: the camera step per look [rad];
    ``r``: radius of the camera's circle [m]; ``f``: focal length [px]; ``measurement``: the
    true camera model, ``weak`` or ``perspective``; ``pixel_noise``: std of Gaussian image noise
    [px], seeded by ``seed``; ``axis_offset``: the turntable axis (x, z) in the task frame [m];
    ``period``: one look-and-move step [s] (the camera rate).
    """

    theta0: float = 0.0
    step: float = 0.2
    r: float = 0.35
    f: float = 600.0
    measurement: str = "weak"
    pixel_noise: float = 0.0
    seed: int = 0
    axis_offset: List[float] = field(default_factory=lambda: [0.0, 0.0])
    period: float = 1.0

    def validate(self):
        for name in ("theta0", "step", "r", "f", "pixel_noise", "period"):
            _finite(f"camera.{name}", getattr(self, name))
        require(self.r > 0.0, f"camera.r (camera radius) must be positive; got {self.r}")
        require(self.f > 0.0, f"camera.f (focal length) must be positive; got {self.f}")
        require(0.0 <= self.step < math.pi, f"camera.step must lie in [0, pi) rad; got {self.step}")
        require(
            self.measurement in MEASUREMENT_MODELS,
            f"camera.measurement must be one of {', '.join(MEASUREMENT_MODELS)}; got {self.measurement!r}",
        )
        require(self.pixel_noise >= 0.0, f"camera.pixel_noise must be >= 0; got {self.pixel_noise}")
        require(self.seed is not None and 0 <= self.seed < 2**32, f"camera.seed must lie in [0, 2^32); got {self.seed}")
        _finite_list("camera.axis_offset", self.axis_offset, 2)
        require(self.period > 0.0, f"camera.period must be positive; got {self.period}")


CONTROLLERS = ("jacobian", "estimating")


@dataclass
class Controller:
    """The controller: ``jacobian``, the seed's dP = -lam pinv(J) E (seed eq. 2), or
    ``estimating``, dP = -lam_estimate P_hat on the multi-view estimate when it is confident and
    the seed's law otherwise (:class:`partial_servo.systems.multiview.EstimatingController`).

    ``lam``: the gain lambda, in (0, 2) for convergence (Theorem 1); ``rank_tolerance``: the
    relative singular-value cut-off of pinv(J); ``lam_estimate``: lam_e, in (0, 2).
    """

    name: str = "jacobian"
    lam: float = 0.3
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE
    lam_estimate: float = 1.0

    def validate(self, check_gain=True):
        require(self.name in CONTROLLERS, f"controller.name must be one of {', '.join(CONTROLLERS)}; got {self.name!r}")
        _finite("controller.lam", self.lam)
        _finite("controller.lam_estimate", self.lam_estimate)
        require(0.0 < self.lam_estimate < 2.0, f"controller.lam_estimate must lie in (0, 2); got {self.lam_estimate}")
        _finite("controller.rank_tolerance", self.rank_tolerance)
        if check_gain:
            require(
                0.0 < self.lam < 2.0, f"controller.lam must lie in (0, 2) for convergence (Theorem 1); got {self.lam}"
            )
        else:
            require(self.lam > 0.0, f"controller.lam must be positive; got {self.lam}")
        require(
            0.0 < self.rank_tolerance < 1.0, f"controller.rank_tolerance must lie in (0, 1); got {self.rank_tolerance}"
        )


@dataclass
class Calibration:
    """The controller's beliefs: r_hat = r (1 + r_error), f_hat = f (1 + f_error). In the robot
    cell, ``base_to_table_error`` [m] (the lateral error of the measured base-to-table distance)
    turns the believed task frame by atan(error / base distance)."""

    r_error: float = 0.0
    f_error: float = 0.0
    base_to_table_error: float = 0.0

    def validate(self):
        for name in ("r_error", "f_error"):
            value = getattr(self, name)
            _finite(f"calibration.{name}", value)
            require(value > -1.0, f"calibration.{name} must be > -1 (the belief must stay positive); got {value}")
        _finite("calibration.base_to_table_error", self.base_to_table_error)

    def believed(self, camera):
        """(r_hat, f_hat): the controller's belief of the camera's radius and focal length."""
        return camera.r * (1.0 + self.r_error), camera.f * (1.0 + self.f_error)

    def believed_scale(self, camera):
        """k_hat = f_hat / r_hat [px/m]: the believed image scale of the weak-perspective model."""
        r_hat, f_hat = self.believed(camera)
        return f_hat / r_hat


@dataclass
class Policy:
    """The camera-moving policy (seed secs. 4.1.3, 4.2.3).

    ``name``: paper | time_sharing | fixed_rotation | static | active (the most informative next
    view for the multi-view estimator, :func:`partial_servo.multiview.choose_camera_step`);
    ``first_direction``: the first
    camera step's direction, +1 or -1; ``switch_period``: time sharing: steps between target
    switches; ``first_subtask``: time sharing's first target, ``endpoint`` or ``slope``.
    """

    name: str = "time_sharing"
    first_direction: float = 1.0
    switch_period: int = 10
    first_subtask: str = "endpoint"

    def validate(self, task):
        names = POLICIES + ("active",)
        require(self.name in names, f"policy.name must be one of {', '.join(names)}; got {self.name!r}")
        require(
            self.first_direction in (1.0, -1.0), f"policy.first_direction must be +1 or -1; got {self.first_direction}"
        )
        require(
            self.switch_period is not None and self.switch_period >= 1,
            f"policy.switch_period must be at least 1; got {self.switch_period}",
        )
        names = [subtask.name for subtask in task.maths.subtasks]
        require(
            self.first_subtask in names,
            f"policy.first_subtask must be one of {', '.join(names)} for the {task.label}; got {self.first_subtask!r}",
        )

    def first_subtask_index(self, task):
        return [subtask.name for subtask in task.maths.subtasks].index(self.first_subtask)


ESTIMATOR_MODELS = ("perspective", "weak")
GATE_PROBABILITIES = (0.99, 0.999, 0.9999)


@dataclass
class Estimator:
    """The multi-view estimator (:mod:`partial_servo.multiview`), used by ``controller.name:
    estimating`` and ``policy.name: active``.

    ``model``: its measurement model, ``perspective`` or ``weak``; ``pixel_noise``: the image
    noise it assumes [px] (> 0); ``prior_position_std`` [m], ``prior_slope_std``: its prior on
    P; ``calibration_std``: its prior on the relative errors of r and f; ``move_noise``,
    ``move_noise_abs`` [m]: a move dP is executed to within move_noise |dP| + move_noise_abs;
    ``gate_probability``: the chi^2 probability of the innovation test (0.99, 0.999, 0.9999);
    ``confident_std``: the estimate moves the robot once every direction of P is known to within
    this many stop tolerances (one sigma); ``iterations``: Gauss-Newton iterations per image.
    """

    model: str = "perspective"
    pixel_noise: float = 0.5
    prior_position_std: float = 0.1
    prior_slope_std: float = 0.5
    calibration_std: float = 0.2
    move_noise: float = 0.02
    move_noise_abs: float = 1e-4
    gate_probability: float = 0.999
    confident_std: float = 10.0
    iterations: int = 5

    def validate(self):
        require(
            self.model in ESTIMATOR_MODELS,
            f"estimator.model must be one of {', '.join(ESTIMATOR_MODELS)}; got {self.model!r}",
        )
        for name in (
            "pixel_noise",
            "prior_position_std",
            "prior_slope_std",
            "calibration_std",
            "move_noise",
            "move_noise_abs",
            "confident_std",
        ):
            _finite(f"estimator.{name}", getattr(self, name))
        for name in ("pixel_noise", "prior_position_std", "prior_slope_std", "calibration_std", "confident_std"):
            require(getattr(self, name) > 0.0, f"estimator.{name} must be positive; got {getattr(self, name)}")
        require(self.move_noise >= 0.0 and self.move_noise_abs >= 0.0, "estimator.move_noise must be >= 0")
        require(
            self.gate_probability in GATE_PROBABILITIES,
            f"estimator.gate_probability must be one of {', '.join(map(str, GATE_PROBABILITIES))}",
        )
        require(
            self.iterations is not None and 1 <= self.iterations <= 50,
            f"estimator.iterations must lie in [1, 50]; got {self.iterations}",
        )


@dataclass
class Stop:
    """When a run ends: converged (true error within tolerance) or after ``max_steps`` looks.

    ``eps``: the position tolerance [m] (point: |P|; rod: |(X, Y, Z)|); ``angle_tolerance_deg``:
    the rod-pipe angle tolerance [deg] (rod tasks; the cell's ``converged`` also needs it).
    """

    eps: float = 0.001
    angle_tolerance_deg: float = 1.0
    max_steps: int = 2000

    def validate(self):
        _finite("stop.eps", self.eps)
        _finite("stop.angle_tolerance_deg", self.angle_tolerance_deg)
        require(self.eps > 0.0, f"stop.eps must be positive; got {self.eps}")
        require(
            0.0 < self.angle_tolerance_deg < 90.0,
            f"stop.angle_tolerance_deg must lie in (0, 90); got {self.angle_tolerance_deg}",
        )
        require(
            self.max_steps is not None and 1 <= self.max_steps <= 1_000_000,
            f"stop.max_steps must lie in [1, 1000000]; got {self.max_steps}",
        )


@dataclass
class Scenario:
    """One run: the task (a tagged variant) and the shared blocks.

    The YAML file reads ``task: !RodTask {...}``, then ``camera``, ``controller``,
    ``calibration``, ``policy``, ``stop`` and ``simulator`` (Drake's SimulatorConfig).
    """

    task: PointTask | RodTask | StereoRods | InsertionCell | IbvsPoints = field(default_factory=RodTask)
    camera: Camera = field(default_factory=Camera)
    controller: Controller = field(default_factory=Controller)
    calibration: Calibration = field(default_factory=Calibration)
    policy: Policy = field(default_factory=Policy)
    estimator: Estimator = field(default_factory=Estimator)
    stop: Stop = field(default_factory=Stop)
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)

    @property
    def moving_camera(self):
        """Whether a turntable camera moves between looks (not the fixed stereo pair, nor the
        free-flying IBVS camera, which has no camera angle)."""
        return not isinstance(self.task, (StereoRods, IbvsPoints))

    @property
    def camera_on_circle(self):
        """Whether the camera(s) sit on the circle about the goal with an angle theta (every
        task but the free-flying IBVS camera)."""
        return not isinstance(self.task, IbvsPoints)

    @property
    def camera_angles(self):
        """The initial angle of every camera: the fixed pair's, or the turntable camera's."""
        if isinstance(self.task, StereoRods):
            return [float(theta) for theta in self.task.camera_angles]
        return [float(self.camera.theta0)]

    @property
    def uses_estimator(self):
        """Whether the diagram has the multi-view estimator (the estimating controller or the
        active policy)."""
        return self.controller.name == "estimating" or (self.moving_camera and self.policy.name == "active")

    def estimator_model(self):
        """The estimator's beliefs: its model, the believed r and f, its priors and noises."""
        r_hat, f_hat = self.calibration.believed(self.camera)
        block, maths = self.estimator, self.task.maths
        prior = [
            block.prior_position_std if i < maths.position_size else block.prior_slope_std
            for i in range(maths.pose_size)
        ]
        return EstimatorModel(
            task=self.task,
            model=block.model,
            r_hat=r_hat,
            f_hat=f_hat,
            pixel_noise=block.pixel_noise,
            prior_std=tuple(prior),
            calibration_std=block.calibration_std,
            move_noise=(block.move_noise, block.move_noise_abs),
            gate=block.gate_probability,
            iterations=block.iterations,
        )

    def controller_parameters(self):
        """The controller's law with its beliefs of r and f (one view per camera)."""
        return ControllerParameters(
            task=self.task.maths,
            lam=self.controller.lam,
            k=self.calibration.believed_scale(self.camera),
            rank_tolerance=self.controller.rank_tolerance,
            camera_count=len(self.camera_angles),
        )

    def policy_parameters(self):
        """The camera policy's rule; it converts ix to cX with the controller's belief of f / r."""
        return PolicyParameters(
            name=self.policy.name,
            camera_step=self.camera.step,
            first_direction=self.policy.first_direction,
            switch_period=self.policy.switch_period,
            first_subtask=self.policy.first_subtask_index(self.task),
            k=self.calibration.believed_scale(self.camera),
        )

    def validate(self, check_gain=True, warn=True):
        """Check every block and the checks across blocks; return self. With ``warn``, warn
        about a static camera (with a rank-deficient J it cannot converge) and about fixed
        cameras whose views never span the pose space (Theorem 1:
        :meth:`StereoRods.spanning_problem`)."""
        task = self.task
        if isinstance(task, IbvsPoints):
            return self._validate_ibvs(check_gain, warn)
        task.validate()
        self.camera.validate()
        self.controller.validate(check_gain)
        self.calibration.validate()
        self.estimator.validate()
        self.stop.validate()
        validate_simulator_config(self.simulator)
        if self.uses_estimator:
            require(
                isinstance(task, (PointTask, RodTask, InsertionCell)),
                "controller.name: estimating and policy.name: active need a turntable camera "
                f"task (PointTask, RodTask or InsertionCell), not a {type(task).__name__}",
            )
            require(
                not isinstance(task, InsertionCell) or self.controller.name == "estimating",
                "the robot cell runs the multi-view estimator only with controller.name: estimating "
                "(policy.name: active alone is not supported in the cell)",
            )
            require(
                not isinstance(task, InsertionCell) or self.estimator.model == "perspective",
                "the robot cell's camera is a real (perspective) one: estimator.model must be perspective",
            )
        if self.moving_camera:
            self.policy.validate(task)
            if self.policy.name != "static":
                require(self.camera.step > 0.0, f"camera.step must be positive for policy {self.policy.name!r}")
        if isinstance(task, InsertionCell):
            require(
                self.camera.r > task.outer_radius + 0.05,
                f"camera.r = {self.camera.r} m puts the camera inside or against the pipe (outer "
                f"radius {task.outer_radius} m): the camera's circle must clear it by 5 cm",
            )
            require(
                self.camera.period >= 20 * task.plant.time_step * (1.0 - 1e-12),
                f"camera.period must hold at least 20 plant steps of task.plant.time_step (the plant settles "
                f"between images; fewer were measured unsettled, docs/ROBOT_CELL.md); got "
                f"{self.camera.period:g} s with {task.plant.time_step:g} s steps",
            )
            require(
                self.camera.period >= CELL_MIN_PERIOD,
                f"camera.period must be at least {CELL_MIN_PERIOD} s in the robot cell: the arm and the "
                "table settle to their commands within it (docs/ROBOT_CELL.md)",
            )
            return self
        require(
            self.calibration.base_to_table_error == 0.0,
            "calibration.base_to_table_error applies only to the robot cell",
        )
        self._check_initial_view()
        if warn and self.moving_camera and self.policy.name == "static":
            _logger.warning(
                "policy 'static' with a rank-deficient image Jacobian (rank %d < %d): the pose error "
                "along the null space is never corrected, the loop cannot converge",
                task.maths.rank,
                task.maths.pose_size,
            )
        if warn and isinstance(task, StereoRods):
            problem = task.spanning_problem(
                self.calibration.believed_scale(self.camera), self.controller.rank_tolerance
            )
            if problem is not None:
                _logger.warning("%s", problem)
        return self

    def _validate_ibvs(self, check_gain, warn):
        """The IBVS task's checks: its own blocks, the gain per sampling period lam dt in
        (0, 2) (the seed's gain of the twist V dt), and a warning when fewer than three points
        leave the pose partly unobserved."""
        task = self.task
        task.validate()
        self.camera.validate()
        self.controller.validate(check_gain=False)
        self.stop.validate()
        validate_simulator_config(self.simulator)
        gain = self.controller.lam * self.camera.period
        if check_gain:
            require(
                0.0 < gain < 2.0,
                f"controller.lam * camera.period (the gain per step, lam dt) must lie in (0, 2) for "
                f"convergence (Theorem 1); got {self.controller.lam:g} * {self.camera.period:g} = {gain:g}",
            )
        rank = task.maths.rank
        if warn and rank < task.maths.pose_size:
            _logger.warning(
                "%d point(s): the interaction matrix has rank at most %d < %d; the features can converge but "
                "the camera's pose along its %d-D null space is never observed (it ends where the loop "
                "leaves it, not at task.desired_pose)",
                len(task.points),
                rank,
                task.maths.pose_size,
                task.maths.pose_size - rank,
            )
        return self

    def _check_initial_view(self):
        """The object must start in front of every camera (else nothing is ever measured)."""
        for theta in self.camera_angles:
            X_WC = camera_pose_in_world(theta, self.camera.r, self.camera.axis_offset)
            _, valid = self.task.image_error(self.task.initial_pose(), X_WC, self.camera)
            require(
                bool(valid),
                f"the initial pose task.p0 is not measurable from the camera at theta = "
                f"{theta:g} ({self.task.unmeasurable})",
            )


TASK_TYPES = (PointTask, RodTask, StereoRods, InsertionCell, IbvsPoints)

# Keys that a task does not use, with the reason; naming one in a file or an override is an error.
NOT_APPLICABLE = {
    PointTask: {
        "stop.angle_tolerance_deg": "the point task has no angle",
        "policy.switch_period": "the point task has one subtask",
        "calibration.base_to_table_error": "it applies only to the robot cell",
    },
    RodTask: {"calibration.base_to_table_error": "it applies only to the robot cell"},
    StereoRods: {
        "camera.theta0": "the stereo pair's cameras are fixed (task.camera_angles)",
        "camera.step": "the stereo pair's cameras are fixed (task.camera_angles)",
        "camera.axis_offset": "the stereo pair's cameras are fixed (task.camera_angles)",
        "policy": "the stereo pair's cameras are fixed (task.camera_angles)",
        "estimator": "the multi-view estimator runs with a turntable camera",
        "calibration.base_to_table_error": "it applies only to the robot cell",
    },
    IbvsPoints: {
        "camera.theta0": "the IBVS camera flies freely (its start is task.desired_pose + task.p0)",
        "camera.step": "the IBVS camera flies freely (the controller commands its velocity)",
        "camera.r": "the IBVS camera flies freely (no turntable)",
        "camera.axis_offset": "the IBVS camera flies freely (no turntable)",
        "camera.measurement": "the IBVS features are perspective projections (normalised image coordinates)",
        "camera.pixel_noise": "the IBVS task measures noise-free features, as ViSP's tutorial",
        "camera.seed": "the IBVS task measures noise-free features, as ViSP's tutorial",
        "calibration": "the IBVS controller uses the true depths and normalised coordinates",
        "policy": "the IBVS camera is moved by the controller itself",
        "estimator": "the multi-view estimator runs with a turntable camera",
        "controller.name": "the IBVS task runs the seed's Jacobian controller",
        "controller.lam_estimate": "the IBVS task runs the seed's Jacobian controller",
        "stop.angle_tolerance_deg": "the IBVS task stops on the image error, |E| < stop.eps",
    },
    InsertionCell: {
        "camera.measurement": "the cell renders its images with a real (perspective) camera",
        "camera.pixel_noise": "the cell measures rendered images",
        "camera.seed": "the cell measures rendered images",
        "stop.eps": "the cell stops at task.insertion_depth",
    },
}
