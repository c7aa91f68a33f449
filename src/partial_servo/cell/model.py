"""The robot cell's geometry (paper sec. 5): where its parts stand (:class:`CellGeometry`, from
the scenario), the station's world frames the directives weld to (:func:`add_anchor_frames`), the
pipe the station builds from the task's geometry (:func:`pipe_wall_pieces`, :func:`_add_pipe`),
the package map of the cell's models (:func:`configure_package_map`). The directives and the
names the task gives are resolved in :mod:`partial_servo.cell.cell_models`; the camera is
:mod:`partial_servo.cell.camera`'s.

Frame letters: W world (z up), T task frame (origin at the pipe's upper endpoint, y up; see
:mod:`partial_servo.maths.frames`), B the arm's base, P the pipe (its mouth frame: origin at the
bore's upper end on the axis, z along the axis, up).

The three world frames the station adds before the directives (``goal``, ``table_axis``,
``arm_base``) are placed by the task's keys, so that the shipped directives
(models/arm6_station.yaml) follow ``task.pipe_top_height``, ``camera.axis_offset``,
``task.base_distance`` and ``task.base_yaw``.

The generated pipe (``task.station.part.generate``): a ring of boxes around a bore, welded at
``goal`` as its own body so that it has its own render label, its shapes registered on the world
body: anchored geometry is never re-posed, neither by the broadphase nor by the renderer, at the
plant's rate (on the pipe body, its 16 boxes more than doubled the plant's cost per look).
Contact: the rod, the distal arm links and the platter carry collision geometry from their
models; the pipe's wall boxes here, with the same point-contact stiffness, dissipation and
friction (mu = 0.3) as the models; the bore is free.
"""

import importlib.resources
from dataclasses import dataclass, replace

import numpy as np
from pydrake.geometry import (
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    GeometryInstance,
    IllustrationProperties,
    PerceptionProperties,
    ProximityProperties,
    RenderLabel,
    Rgba,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import ContactModel, CoulombFriction
from pydrake.multibody.tree import FixedOffsetFrame, SpatialInertia, UnitInertia

from partial_servo.cell.camera import camera_config, principal_point_of
from partial_servo.maths.frames import R_WT
from partial_servo.scenario import ScenarioError
from partial_servo.scenario.tasks.station import GENERATED_PART_MODEL, MODELS_PACKAGE

# The generated pipe's contact: point-contact stiffness [N/m] (1 N presses it 10 um),
# Hunt-Crossley dissipation [s/m] and Coulomb friction; the shipped models carry the same values.
CONTACT_STIFFNESS = 1.0e5
CONTACT_DISSIPATION = 10.0
FRICTION = CoulombFriction(0.3, 0.3)
# The wall pieces of the pipe the camera renders (camera_pipe_params): the default pipe's.
CAMERA_BORE_SEGMENTS = 16


@dataclass(frozen=True)
class CellGeometry:
    """Where the cell's parts stand and what the camera is, derived once from the scenario [m,
    rad, px].

    ``p_WT``: the pipe's upper endpoint in W (the task frame's origin); ``base_position`` and
    ``base_yaw``: the station's frame ``arm_base``; the camera's circle radius ``r``, ``axis_offset`` (x, z) in T;
    the image ``width``, ``height``, focal lengths ``f`` (x) and ``focal_y``, principal point
    ``center`` (cx, cy) in Drake's pixel coordinates (pixel i covers [i, i + 1)).
    """

    r: float
    p_WT: tuple
    axis_offset: tuple
    base_position: tuple
    alpha_d: float
    beta_d: float
    pipe_length: float
    bore_radius: float
    outer_radius: float
    width: int
    height: int
    f: float
    bore_segments: int = 16
    chamfer: float = 0.0
    tool_tilt: float = 0.0
    focal_y: float = None
    center: tuple = None
    base_yaw: float = 0.0

    def __post_init__(self):
        if self.focal_y is None:
            object.__setattr__(self, "focal_y", self.f)
        if self.center is None:
            object.__setattr__(self, "center", (self.width / 2.0, self.height / 2.0))

    @classmethod
    def of(cls, scenario):
        task, camera = scenario.task, scenario.camera
        config = camera_config(scenario)
        return cls(
            r=camera.r,
            p_WT=(0.0, 0.0, task.pipe_top_height),
            axis_offset=tuple(camera.axis_offset),
            base_position=(-task.base_distance, 0.0, 0.0),
            alpha_d=task.alpha_d,
            beta_d=task.beta_d,
            pipe_length=task.pipe_length,
            bore_radius=task.bore_radius,
            outer_radius=task.outer_radius,
            width=task.width,
            height=task.height,
            f=camera.f,
            bore_segments=task.bore_segments,
            chamfer=task.chamfer,
            tool_tilt=task.tool_tilt,
            focal_y=float(config.focal_y()),
            center=tuple(float(c) for c in principal_point_of(config)),
            base_yaw=task.base_yaw,
        )

    @property
    def aspect(self):
        """fx / fy: the image's rows in units of its columns' pixels (1 for square pixels)."""
        return self.f / self.focal_y


def configure_package_map(package_map, station=None):
    """Register the installed ``partial_servo_models`` package (its package.xml) and the
    station's ``package_map`` folders (a missing folder is a ScenarioError), and drop
    ``drake_models``, so that a stray reference to it fails at once instead of downloading."""
    if package_map.Contains("drake_models"):
        package_map.Remove("drake_models")
    if not package_map.Contains(MODELS_PACKAGE):
        package_xml = importlib.resources.files(MODELS_PACKAGE).joinpath("package.xml")
        package_map.AddPackageXml(str(package_xml))
    for name, folder in (station.package_map if station is not None else {}).items():
        if package_map.Contains(name):
            if package_map.GetPath(name) == folder:
                continue
            raise ScenarioError(
                f"task.station.package_map.{name}: the package {name!r} is already {package_map.GetPath(name)}"
            )
        try:
            package_map.Add(name, folder)
        except Exception:
            raise ScenarioError(f"task.station.package_map.{name}: the folder {folder} does not exist") from None


def pipe_rotation_W(alpha_d, beta_d):
    """R_WPipe: the pipe body's +z is the pipe axis (alpha_d, 1, beta_d) of T, pointing up."""
    d_T = np.array([alpha_d, 1.0, beta_d])
    d_W = R_WT @ (d_T / np.linalg.norm(d_T))
    return RotationMatrix.MakeFromOneVector(d_W, 2)


def goal_pose(params):
    """X_W of the station's frame ``goal``: the pipe's mouth (:func:`pipe_rotation_W`, at p_WT)."""
    return RigidTransform(pipe_rotation_W(params.alpha_d, params.beta_d), np.asarray(params.p_WT, float))


def table_position(params):
    """The turntable axis in W: below the pipe top, shifted by axis_offset (x_T, z_T)."""
    ox, oz = params.axis_offset
    offset_W = R_WT @ np.array([ox, 0.0, oz])
    return np.array([params.p_WT[0] + offset_W[0], params.p_WT[1] + offset_W[1], 0.0])


def add_anchor_frames(plant, params):
    """The world frames ``goal``, ``table_axis`` and ``arm_base`` the directives may weld to
    (:mod:`partial_servo.scenario.tasks.station`)."""
    world = plant.world_frame()
    for name, X in (
        ("goal", goal_pose(params)),
        ("table_axis", RigidTransform(table_position(params))),
        (
            "arm_base",
            RigidTransform(RotationMatrix.MakeZRotation(params.base_yaw), np.asarray(params.base_position, float)),
        ),
    ):
        plant.AddFrame(FixedOffsetFrame(name, world, X))


def principal_point(params):
    """(cx, cy) in Drake's continuous pixel coordinates (pixel i covers [i, i + 1))."""
    return tuple(params.center)


def _register_visual(plant, body, X_BG, shape, name, color, label=None):
    """Visual geometry on ``body``: illustration (Meshcat) always; perception (the camera's
    renderer) only when a render ``label`` is given. Geometry the camera never needs to see
    stays out of the renderer, which re-poses every dynamic perception geometry whenever its
    scene graph is queried (the camera's own: once per render, see :mod:`partial_servo.cell.station`)."""
    instance = GeometryInstance(X_BG, shape, name)
    illustration = IllustrationProperties()
    illustration.AddProperty("phong", "diffuse", Rgba(*color))
    instance.set_illustration_properties(illustration)
    if label is not None:
        perception = PerceptionProperties()
        perception.AddProperty("phong", "diffuse", Rgba(*color))
        perception.AddProperty("label", "id", RenderLabel(label))
        instance.set_perception_properties(perception)
    return plant.RegisterVisualGeometry(body, instance)


def pipe_wall_pieces(params):
    """The pipe's wall as boxes, in the pipe frame P (origin at the bore's upper end on the axis,
    z along the axis, up): [(name, X_PBox, (size x, y, z))].

    Without a chamfer: ``bore_segments`` boxes around the bore, their inner faces the flats of a
    regular polygon of inradius ``bore_radius``, the full length. With a chamfer c (45 degrees):
    an outer ring from radius b + c to the outer radius, the full length; an inner ring from b to
    the outer radius below depth c; and a slanted box per segment whose inner face runs from (b + c, 0) to
    (b, -c) (radius, z): the bore widens by c at the mouth, and the boxes' union is the wall with
    no gap (each box overlaps its neighbours, never the bore)."""
    n, b, c = int(params.bore_segments), params.bore_radius, params.chamfer
    outer, length = params.outer_radius, params.pipe_length
    width = 2.0 * np.pi * outer / n * 1.05  # tangential: the pieces overlap at every radius inside outer

    def ring(inner, depth_top, name):
        thickness, height = outer - inner, length - depth_top
        mid = 0.5 * (inner + outer)
        for k in range(n):
            angle = 2.0 * np.pi * k / n
            X = RigidTransform(
                RotationMatrix.MakeZRotation(angle),
                [mid * np.cos(angle), mid * np.sin(angle), -depth_top - 0.5 * height],
            )
            yield f"{name}_{k}", X, (thickness, width, height)

    if c == 0.0:
        return list(ring(b, 0.0, "pipe_wall"))
    pieces = list(ring(b + c, 0.0, "pipe_wall")) + list(ring(b, c, "pipe_wall_inner"))
    # The slanted box: local x radial (its -x face the chamfer), y tangential, z along the slant;
    # Ry(45 deg) takes x to (1, 0, -1) / sqrt 2, so the -x face's normal points in and up.
    thickness = c / np.sqrt(2.0)  # its +x face passes through (b + c, -c): inside the rings
    slant = c * np.sqrt(2.0)
    centre = np.array([b + 0.5 * c, -0.5 * c]) + 0.5 * thickness * np.array([1.0, -1.0]) / np.sqrt(2.0)
    for k in range(n):
        angle = 2.0 * np.pi * k / n
        R = RotationMatrix.MakeZRotation(angle) @ RotationMatrix.MakeYRotation(np.pi / 4.0)
        X = RigidTransform(R, [centre[0] * np.cos(angle), centre[0] * np.sin(angle), centre[1]])
        pieces.append((f"pipe_chamfer_{k}", X, (thickness, width * (b + c) / outer, slant)))
    return pieces


def camera_pipe_params(params):
    """The pipe the camera renders: the cell's with :data:`CAMERA_BORE_SEGMENTS` wall pieces and
    no chamfer. The camera looks at the pipe from the height of its top (the turntable's circle
    lies in the pipe top's plane), so it sees the wall's outside and never the bore or the
    chamfer; the renderer's cost grows with the pieces it draws (96 pieces with a chamfer, 288
    boxes, rendered in 73 ms against 36 ms for the 16 of the default pipe: bench/bench_tight_trials.py)."""
    return replace(params, bore_segments=CAMERA_BORE_SEGMENTS, chamfer=0.0)


def _add_pipe(plant, params, colour, camera_copy=False, illustrated=True):
    """The generated pipe (:func:`pipe_wall_pieces`; a chamfer where ``params.chamfer`` > 0),
    its mouth at the station's frame ``goal`` (its body frame, and the frame ``pipe::mouth``).
    In the plant: collision shapes, and, where ``illustrated`` (a Meshcat draws the cell),
    illustration shapes. In the camera's copy of the cell (``camera_copy``): perception shapes
    only, of the wall of :func:`camera_pipe_params` (the pipe the camera renders), in
    ``colour`` (RGB). Each role only where something reads it: a campaign's trial builds its own
    cell and draws nothing, and the visuals of a chamfered tight pipe's 288 boxes cost each build
    time (docs/PERFORMANCE.md). Returns the pipe's body."""
    instance = plant.AddModelInstance(GENERATED_PART_MODEL)
    pipe = plant.AddRigidBody("pipe", instance, SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.02, 0.02, 0.1)))
    X_WPipe = goal_pose(params)
    plant.WeldFrames(plant.GetFrameByName("goal"), pipe.body_frame(), RigidTransform())
    plant.AddFrame(FixedOffsetFrame("mouth", pipe.body_frame(), RigidTransform()))
    if not plant.geometry_source_is_registered():  # the controller's plant: no geometry
        return pipe
    color = np.array([*colour, 1.0])
    proximity = ProximityProperties()
    AddContactMaterial(
        dissipation=CONTACT_DISSIPATION, point_stiffness=CONTACT_STIFFNESS, friction=FRICTION, properties=proximity
    )
    if plant.get_contact_model() != ContactModel.kPoint:  # hydroelastic contact reads it
        # (Each rigid hydroelastic box costs the scene graph's first context about 0.12 ms:
        # 12 ms a build for the tight pipe's 96 pieces, 35 ms with the chamfer's 288.)
        AddRigidHydroelasticProperties(properties=proximity)
    world = plant.world_body()
    for name, X_PBox, size in pipe_wall_pieces(camera_pipe_params(params) if camera_copy else params):
        X = X_WPipe @ X_PBox
        wall = Box(*size)
        if camera_copy:
            _register_visual(plant, world, X, wall, name, color, label=int(pipe.index()))
            continue
        if illustrated:
            _register_visual(plant, world, X, wall, name, color)
        plant.RegisterCollisionGeometry(world, X, wall, name, proximity)
    return pipe
