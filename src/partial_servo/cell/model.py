"""The robot cell's models (paper sec. 5), from the scenario's station block
(:mod:`partial_servo.scenario.tasks.station`): Drake model directives for the arm, the tool, the
turntable and any other part, the pipe the station builds from the task's geometry, the camera
body on the turntable, and the names the task gives them resolved into a plant
(:class:`CellModels`).

Frame letters: W world (z up), T task frame (origin at the pipe's upper endpoint, y up; see
:mod:`partial_servo.maths.frames`), B the arm's base, E the arm's flange, R the tool's body,
K the tool's tip frame, S the wrist sensor's frame (the child frame of the flange-tool weld),
M the camera's mount (the turntable's platter), C the camera (Drake's camera frame), P the pipe
(its mouth frame: origin at the bore's upper end on the axis, z along the axis, up).

The three world frames the station adds before the directives (``goal``, ``table_axis``,
``arm_base``: :func:`add_anchor_frames`) are placed by the task's keys, so that the shipped
directives (models/arm6_station.yaml) follow ``task.pipe_top_height``, ``camera.axis_offset``
and ``task.base_distance``.

The generated pipe (``task.station.part.generate``): a ring of boxes around a bore
(:func:`pipe_wall_pieces`), welded at ``goal`` as its own body so that it has its own render
label, its shapes registered on the world body: anchored geometry is never re-posed, neither by
the broadphase nor by the renderer, at the plant's rate (on the pipe body, its 16 boxes more than
doubled the plant's cost per look). Contact: the rod, the distal arm links and the platter carry
collision geometry from their models; the pipe's wall boxes here, with the same point-contact
stiffness, dissipation and friction (mu = 0.3) as the models; the bore is free.
"""

import importlib.resources
import math
from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.schema import Transform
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
from pydrake.multibody.parsing import Parser, ProcessModelDirectives
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, JointIndex, SpatialInertia, UnitInertia
from pydrake.systems.sensors import CameraConfig

from partial_servo.maths.frames import R_WT, camera_pose_in_world, vector_to_pose
from partial_servo.scenario import ScenarioError
from partial_servo.scenario.tasks.station import GENERATED_PART_MODEL, MODELS_PACKAGE

# The renderer of the default camera (RenderEngineVtk: no display needed).
RENDERER = "vtk"
# The generated pipe's contact: point-contact stiffness [N/m] (1 N presses it 10 um),
# Hunt-Crossley dissipation [s/m] and Coulomb friction; the shipped models carry the same values.
CONTACT_STIFFNESS = 1.0e5
CONTACT_DISSIPATION = 10.0
FRICTION = CoulombFriction(0.3, 0.3)
# The wall pieces of the pipe the camera renders (camera_pipe_params): the default pipe's.
CAMERA_BORE_SEGMENTS = 16
# The camera's mount is checked against the paper's circle at this table angle [rad], to this [m].
MOUNT_CHECK_ANGLE = 0.7
MOUNT_TOLERANCE = 1e-6
# The part's mouth frame must stand at the station's frame `goal` to this [m] and [rad].
MOUTH_TOLERANCE = 1e-6


@dataclass(frozen=True)
class CellGeometry:
    """Where the cell's parts stand and what the camera is, derived once from the scenario [m,
    rad, px].

    ``p_WT``: the pipe's upper endpoint in W (the task frame's origin); ``base_position``: the
    station's frame ``arm_base``; the camera's circle radius ``r``, ``axis_offset`` (x, z) in T;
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
        )

    @property
    def aspect(self):
        """fx / fy: the image's rows in units of its columns' pixels (1 for square pixels)."""
        return self.f / self.focal_y


def principal_point_of(config):
    """(cx, cy) of a CameraConfig: its ``center_x``, ``center_y`` where set, else Drake's default."""
    default = config.principal_point()
    return (
        default[0] if config.center_x is None else config.center_x,
        default[1] if config.center_y is None else config.center_y,
    )


# The fields of the user's CameraConfig that the station does not use: their Drake defaults
# (a non-default value is refused, not ignored).
_UNUSED_CAMERA_FIELDS = ("fps", "capture_offset", "output_delay", "show_rgb", "lcm_bus", "label")


def camera_config(scenario):
    """Drake's CameraConfig of the cell's camera: ``task.station.camera`` in full, or (null) the
    ``task.width`` x ``task.height`` image of focal length ``camera.f``, centred, rendered by
    RenderEngineVtk. The image size and horizontal focal length are the paper's model's too:
    a given CameraConfig must agree with task.width, task.height and camera.f (ScenarioError
    otherwise, and for the fields the station cannot honour)."""
    task, camera, given = scenario.task, scenario.camera, scenario.task.station.camera
    if given is None:
        return CameraConfig(
            width=task.width,
            height=task.height,
            focal=CameraConfig.FocalLength(x=camera.f, y=camera.f),
            center_x=task.width / 2.0,
            center_y=task.height / 2.0,
            clipping_near=0.01,
            clipping_far=5.0,
            z_near=0.01,
            z_far=5.0,
            renderer_name=RENDERER,
            name="camera_sensor",
            rgb=True,
        )
    where = "task.station.camera"
    if given.width != task.width or given.height != task.height:
        raise ScenarioError(
            f"{where} is {given.width} x {given.height} px but task.width x task.height is {task.width} x "
            f"{task.height}: the image size is also the measurement's; set both alike"
        )
    try:
        focal_x, focal_y = given.focal_x(), given.focal_y()
    except Exception as error:  # Drake's own check of the focal lengths
        raise ScenarioError(f"{where}.focal: {' '.join(str(error).split())}") from None
    if not (math.isfinite(focal_x) and math.isfinite(focal_y) and focal_x > 0 and focal_y > 0):
        raise ScenarioError(f"{where}.focal must give positive focal lengths; got {focal_x}, {focal_y}")
    if abs(focal_x - camera.f) > 1e-9 * camera.f:
        raise ScenarioError(
            f"{where}'s focal length x is {focal_x:.10g} px but camera.f is {camera.f:.10g} px: camera.f is the "
            f"paper's true focal length (the calibration's); set camera.f: {focal_x:.10g}"
        )
    default = CameraConfig()
    for name in _UNUSED_CAMERA_FIELDS:
        if getattr(given, name) != getattr(default, name):
            raise ScenarioError(
                f"{where}.{name} is not used by the station (it renders one image per camera.period when the "
                f"controller reads it; the label image is truth.label_image): leave it out"
            )
    for name in ("X_PB", "X_BC", "X_BD"):
        X = getattr(given, name)
        if X.base_frame or not np.allclose(X.GetDeterministicValue().GetAsMatrix4(), np.eye(4)):
            raise ScenarioError(
                f"{where}.{name} must be left out: the camera's pose is the paper's circle (camera.r, "
                "camera.axis_offset, camera.theta0) on task.station.table.mount"
            )
    if given.renderer_class not in ("", "RenderEngineVtk") and type(given.renderer_class).__name__ not in (
        "RenderEngineVtkParams",
    ):
        raise ScenarioError(f"{where}.renderer_class must be RenderEngineVtk (or its parameters): it renders headless")
    cx, cy = principal_point_of(given)
    if not (0.0 <= cx <= task.width and 0.0 <= cy <= task.height):
        raise ScenarioError(f"{where}: the principal point ({cx}, {cy}) lies outside the image")
    if not (0.0 < given.clipping_near < given.clipping_far and 0.0 < given.z_near < given.z_far):
        raise ScenarioError(f"{where}: clipping_near < clipping_far and z_near < z_far must be positive")
    config = replace(given) if hasattr(given, "__dataclass_fields__") else CameraConfig(given)
    config.focal = CameraConfig.FocalLength(x=focal_x, y=focal_y)
    config.center_x, config.center_y = cx, cy
    config.renderer_name = given.renderer_name if given.renderer_name != "default" else RENDERER
    config.name = "camera_sensor"
    return config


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
            raise ScenarioError(f"task.station.package_map.{name}: the package {name!r} is already {package_map.GetPath(name)}")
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
        ("arm_base", RigidTransform(np.asarray(params.base_position, float))),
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


def camera_mount(params, X_WM):
    """X_MC: the camera in its mount frame M (posed at X_WM when the table's angle is 0), so that
    at table angle theta the camera pose is :func:`partial_servo.maths.frames.camera_pose_in_world`
    (theta, r, axis_offset, p_WT)."""
    R_WC, p_WC = vector_to_pose(camera_pose_in_world(0.0, params.r, params.axis_offset, params.p_WT))
    return X_WM.inverse() @ RigidTransform(RotationMatrix(R_WC), p_WC)


def cell_directives(scenario):
    """The station's directives with the tool's tilt applied (``task.tool_tilt``): the
    ``add_weld`` directive whose child is the tool's body turned by it about its parent frame's
    z axis (ScenarioError where there is none to turn)."""
    import copy

    station, tilt = scenario.task.station, scenario.task.tool_tilt
    directives = copy.deepcopy(list(station.directives))
    if tilt == 0.0:
        return directives
    welds = [d for d in directives if d.add_weld is not None and d.add_weld.child == station.tool.body]
    if len(welds) != 1:
        raise ScenarioError(
            f"task.tool_tilt turns the tool's weld: task.station.directives needs one add_weld whose child is "
            f"the tool's body {station.tool.body!r} (found {len(welds)})"
        )
    weld = welds[0].add_weld
    X_PC = RigidTransform() if weld.X_PC is None else weld.X_PC.GetDeterministicValue()
    weld.X_PC = Transform(RigidTransform(RotationMatrix.MakeZRotation(tilt)) @ X_PC)
    return directives


def _one_line(error):
    text = " ".join(str(error).split())
    return text[len("error: ") :] if text.startswith("error: ") else text


@dataclass
class CellModels:
    """The names of ``task.station`` resolved in a plant: the arm's model instance and joints,
    the tool's body, tip frame and sensor weld, the part's body and mouth frame, the table's
    joint and the camera's mount and body (None until added)."""

    plant: object
    arm: object
    joints: list
    tool_body: object
    tool_bodies: list
    tip_frame: object
    flange_frame: object
    weld: object
    part_body: object
    mouth_frame: object
    table_joint: object
    mount_frame: object
    camera_body: object = None
    tool_axis: np.ndarray = None

    @property
    def table(self):
        """The turntable's model instance."""
        return self.table_joint.model_instance()

    @property
    def robot_bodies(self):
        """The arm's bodies and the tool's (the contact monitor's robot, never in contact with
        each other)."""
        plant = self.plant
        bodies = [plant.get_body(i) for i in plant.GetBodyIndices(self.arm)]
        return bodies + [body for body in self.tool_bodies if body not in bodies]


def actuated_joints(plant, model_instance):
    """The joints of ``model_instance`` that have an actuator, in the actuators' order (before or
    after Finalize: the plant's per-instance index lists exist only after it)."""
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
    return [actuator.joint() for actuator in actuators if actuator.model_instance() == model_instance]


def _frame(plant, name, what):
    """The frame ``name`` (``model::frame``, or a world frame) of ``plant``, or ScenarioError."""
    try:
        if "::" in name:
            model, _, frame = name.rpartition("::")
            return plant.GetFrameByName(frame, plant.GetModelInstanceByName(model))
        return plant.GetFrameByName(name)
    except Exception:
        raise ScenarioError(f"{what} names the frame {name!r}, which the cell's models lack") from None


def _tool_subtree(plant, tool_body, weld):
    """The tool's body and every body welded to it beyond the sensor's ``weld`` (the load the
    wrist sensor carries)."""
    bodies, grown = [tool_body], True
    while grown:
        grown = False
        for index in range(plant.num_joints()):
            joint = plant.get_joint(JointIndex(index))
            if joint.index() == weld.index() or joint.num_velocities() != 0:
                continue
            for a, b in ((joint.parent_body(), joint.child_body()), (joint.child_body(), joint.parent_body())):
                if a in bodies and b not in bodies and b.index() != plant.world_body().index():
                    bodies.append(b)
                    grown = True
    return bodies


def resolve_cell(plant, scenario):
    """:class:`CellModels` of ``task.station`` in ``plant`` (its models added, before or after
    Finalize); ScenarioError, one line, for a name the models lack, a joint count that does not
    match the gains or home configuration, or a tool not welded to the flange."""
    station = scenario.task.station
    try:
        arm = plant.GetModelInstanceByName(station.arm.model)
    except Exception:
        raise ScenarioError(f"task.station.arm.model: the cell has no model instance {station.arm.model!r}") from None
    actuated = actuated_joints(plant, arm)
    if station.arm.joints:
        joints = []
        for name in station.arm.joints:
            if not plant.HasJointNamed(name, arm):
                raise ScenarioError(f"task.station.arm.joints: the model {station.arm.model!r} has no joint {name!r}")
            joints.append(plant.GetJointByName(name, arm))
        extra = [j.name() for j in actuated if j.name() not in station.arm.joints]
        if extra:
            raise ScenarioError(
                f"task.station.arm.joints must list every actuated joint of {station.arm.model!r}; missing {extra}"
            )
    else:
        joints = actuated
    if not joints:
        raise ScenarioError(f"task.station.arm.model {station.arm.model!r} has no actuated joints")
    for joint in joints:
        if joint.num_positions() != 1 or joint.num_velocities() != 1:
            raise ScenarioError(f"task.station.arm: joint {joint.name()!r} is not a one-degree-of-freedom joint")
        if joint.name() not in [j.name() for j in actuated]:
            raise ScenarioError(f"task.station.arm: joint {joint.name()!r} has no actuator")
    n = len(joints)
    for name, values in (("gains", station.arm.gains), ("home", station.arm.home)):
        if values and len(values) != n:
            raise ScenarioError(
                f"task.station.arm.{name} has {len(values)} entries but the arm {station.arm.model!r} has {n} joints"
            )
    tip = _frame(plant, station.tool.tip, "task.station.tool.tip")
    flange = _frame(plant, station.tool.flange, "task.station.tool.flange")
    tool_body = _frame(plant, station.tool.body, "task.station.tool.body").body()
    welds = [
        plant.get_joint(JointIndex(i))
        for i in range(plant.num_joints())
        if plant.get_joint(JointIndex(i)).child_body().index() == tool_body.index()
        and plant.get_joint(JointIndex(i)).num_velocities() == 0
    ]
    if len(welds) != 1 or welds[0].parent_body().index() != flange.body().index():
        raise ScenarioError(
            f"task.station.tool: the tool's body {station.tool.body!r} must be welded to the flange's body "
            f"{flange.body().scoped_name().get_full()!r} (the wrist sensor's weld, e.g. add_weld {{parent: "
            f"{station.tool.flange}, child: {station.tool.body}}})"
        )
    if tip.body().index() != tool_body.index():
        raise ScenarioError(
            f"task.station.tool.tip {station.tool.tip!r} must be a frame of the tool's body {station.tool.body!r}"
        )
    try:
        table_joint = plant.GetJointByName(
            station.table.joint.rpartition("::")[2], plant.GetModelInstanceByName(station.table.joint.rpartition("::")[0])
        )
    except Exception:
        raise ScenarioError(f"task.station.table.joint: the cell has no joint {station.table.joint!r}") from None
    if table_joint.type_name() != "revolute":
        raise ScenarioError(f"task.station.table.joint {station.table.joint!r} must be a revolute joint")
    mouth = _frame(plant, station.part.mouth, "task.station.part.mouth") if station.part.generate is False else None
    return CellModels(
        plant=plant,
        arm=arm,
        joints=joints,
        tool_body=tool_body,
        tool_bodies=_tool_subtree(plant, tool_body, welds[0]),
        tip_frame=tip,
        flange_frame=flange,
        weld=welds[0],
        part_body=mouth.body() if mouth is not None else None,
        mouth_frame=mouth,
        table_joint=table_joint,
        mount_frame=_frame(plant, station.table.mount, "task.station.table.mount"),
        tool_axis=np.asarray(station.tool.axis, float) / np.linalg.norm(station.tool.axis),
    )


def add_cell_models(plant, scenario, params, parser=None, camera_copy=False, illustrated=True, X_MC=None):
    """The cell's models in ``plant``: the station's frames, the directives, the generated pipe
    (``task.station.part.generate``) and, with ``X_MC`` (the camera in its mount frame), the
    camera body welded to the mount. Called for the plant, for the camera's kinematic copy of it
    (``camera_copy``: the pipe's perception shapes only, no camera housing) and for the
    controller's own plant (no scene graph), so that all have the same bodies, in the same
    order: the same indices, hence the same render labels (:mod:`partial_servo.cell.station`).
    ``illustrated``: the plant's pipe has illustration shapes (:func:`_add_pipe`).

    Returns:
        :class:`CellModels` (ScenarioError, one line, for a directive or name that fails).
    """
    station = scenario.task.station
    parser = parser if parser is not None else Parser(plant)
    configure_package_map(parser.package_map(), station)
    add_anchor_frames(plant, params)
    from pydrake.multibody.parsing import ModelDirectives

    try:
        ProcessModelDirectives(ModelDirectives(directives=cell_directives(scenario)), plant, parser)
    except ScenarioError:
        raise
    except Exception as error:  # Drake's message names the file, model or frame
        raise ScenarioError(f"task.station.directives: {_one_line(error)}") from None
    models = resolve_cell(plant, scenario)
    if station.part.generate:
        models.part_body = _add_pipe(plant, params, station.part.colour, camera_copy, illustrated)
        models.mouth_frame = plant.GetFrameByName("mouth", models.part_body.model_instance())
    if X_MC is not None:
        mount = models.mount_frame
        camera = plant.AddRigidBody(
            "camera",
            models.table,
            SpatialInertia(0.2, np.zeros(3), UnitInertia.SolidBox(0.05, 0.05, 0.05)),
        )
        plant.WeldFrames(mount, camera.body_frame(), X_MC)
        models.camera_body = camera
    return models


def control_plant(scenario):
    """(plant, CellModels): a finalised MultibodyPlant of the cell's models with no scene graph
    (the directives and the generated pipe's body): the kinematics and the dynamics the
    controller knows (the robot's own model), the start's checks and the camera's mount."""
    plant = MultibodyPlant(0.0)
    models = add_cell_models(plant, scenario, CellGeometry.of(scenario))
    plant.Finalize()
    return plant, models


def check_mount(scenario, plant, models, params):
    """The camera's mount frame (in a finalised ``plant`` of the cell) at table angle 0 (X_WM),
    after checking that the mount turns the camera on the paper's circle: at
    :data:`MOUNT_CHECK_ANGLE` the camera welded at :func:`camera_mount` must stand at
    :func:`partial_servo.maths.frames.camera_pose_in_world` (ScenarioError otherwise: the table
    joint's axis is not the vertical through the frame ``table_axis``, or its sign is reversed)."""
    context = plant.CreateDefaultContext()
    models.table_joint.set_angle(context, 0.0)
    X_WM = models.mount_frame.CalcPoseInWorld(context)
    X_MC = camera_mount(params, X_WM)
    models.table_joint.set_angle(context, MOUNT_CHECK_ANGLE)
    X_WC = models.mount_frame.CalcPoseInWorld(context) @ X_MC
    R_WC, p_WC = vector_to_pose(camera_pose_in_world(MOUNT_CHECK_ANGLE, params.r, params.axis_offset, params.p_WT))
    off = float(np.linalg.norm(X_WC.translation() - p_WC))
    if off > MOUNT_TOLERANCE or not np.allclose(X_WC.rotation().matrix(), R_WC, atol=MOUNT_TOLERANCE):
        raise ScenarioError(
            f"task.station.table.mount {scenario.task.station.table.mount!r} does not carry the camera on the "
            f"paper's circle: at a table angle of {MOUNT_CHECK_ANGLE} rad the camera stands {1000 * off:.1f} mm from "
            "it (the joint task.station.table.joint must turn the mount about the vertical through the frame "
            "table_axis, its angle the camera angle theta: axis -z)"
        )
    return X_WM


def check_mouth(scenario, plant, models, params):
    """A part of the directives (``part.generate: false``) must have its mouth frame at the
    station's frame ``goal`` (ScenarioError naming how far off it is)."""
    if scenario.task.station.part.generate:
        return
    context = plant.CreateDefaultContext()
    X_WP = models.mouth_frame.CalcPoseInWorld(context)
    X_goal = goal_pose(params)
    off = float(np.linalg.norm(X_WP.translation() - X_goal.translation()))
    angle = float(np.arccos(np.clip(X_WP.rotation().matrix()[:, 2] @ X_goal.rotation().matrix()[:, 2], -1.0, 1.0)))
    if off > MOUTH_TOLERANCE or angle > MOUTH_TOLERANCE:
        raise ScenarioError(
            f"task.station.part.mouth {scenario.task.station.part.mouth!r} stands {1000 * off:.2f} mm and {angle:.4g} "
            "rad from the frame goal (the pipe top at task.pipe_top_height, z along (task.alpha_d, 1, task.beta_d)): "
            f"weld it there (add_weld {{parent: goal, child: {scenario.task.station.part.mouth}}}) or set the task's "
            "geometry to the part's"
        )


def gravity_feedforward(plant, context, q):
    """The actuation u_ff (num_actuators,) [N m] that holds the plant still at positions ``q``
    against gravity: u_ff = -B^T tau_g(q), with tau_g Drake's ``CalcGravityGeneralizedForces``
    (generalized forces on the right-hand side of M v' + C v = tau_g + B u) and B the actuation
    matrix (one actuator per joint, reduction 1). ``context`` is a scratch context of ``plant``.
    """
    plant.SetPositions(context, q)
    return -plant.MakeActuationMatrix().T @ plant.CalcGravityGeneralizedForces(context)
