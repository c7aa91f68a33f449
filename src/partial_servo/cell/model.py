"""The simulated robot cell of paper sec. 5: a 6-DOF arm holding a rod, a hollow tilted pipe, a
turntable carrying the camera (an RgbdSensor rendered by RenderEngineVtk).

Frame letters: W world (z up), T task frame (origin at the pipe's upper endpoint, y up; see
:mod:`partial_servo.maths.frames`), B the arm's base, E the arm's flange (link6), R the rod body,
C the camera (Drake's camera frame), P the turntable's platter.

Models: ``arm6.urdf`` and ``turntable.urdf`` of the package ``partial_servo_models`` (the
top-level ``models/`` folder, installed as package data; loaded by ``package://`` URL);
the pipe is built here from the scenario's tilt, length and radii (a ring of boxes around a
bore), welded to the world as its own body so that it has its own render label.

Contact: the rod, the distal arm links (forearm, wrist, flange), the pipe's wall boxes and the
platter carry collision geometry; MultibodyPlant's discrete contact solver (SAP, Drake's
``discrete_contact_approximation``) resolves it with Coulomb friction mu = 0.3. The bore is
free: its wall is the ring of boxes (a 16-gon of inradius ``bore_radius``). Point contact is the
default (``task.plant.contact_model``; the choice is argued in docs/ROBOT_CELL.md); the rod is
also a compliant hydroelastic cylinder and the wall boxes rigid hydroelastic, for
``hydroelastic_with_fallback``. The arm's own bodies never collide with each other.

The camera renders from its own scene graph: a kinematic copy of the cell (the same models,
bodies and render labels, in a plant that is never simulated) posed from the plant's state by
Drake's ``MultibodyPositionToGeometryPose``. SceneGraph re-poses every dynamic geometry of its
render engines whenever its query is evaluated; on the plant's scene graph that is every plant
step (the contact query), on the camera's only when the sensor renders, once per look.

Gravity is on. The arm and the table are position-controlled industrial joints: the plant's
implicit joint PD (``set_controller_gains``) towards the desired state, plus a gravity
feed-forward on the actuation input (:func:`gravity_feedforward`), the sum clamped by the
plant to the URDF's effort limits.
"""

import importlib.resources
from dataclasses import dataclass, replace

import numpy as np
from pydrake.geometry import (
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    CollisionFilterDeclaration,
    GeometryInstance,
    IllustrationProperties,
    MakeRenderEngineVtk,
    PerceptionProperties,
    ProximityProperties,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, PdControllerGains, SpatialInertia, UnitInertia
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.systems.sensors import CameraConfig, RgbdSensor

from partial_servo.maths.frames import R_WT, camera_pose_in_world, vector_to_pose

MODELS_PACKAGE = "partial_servo_models"
ARM_URL = f"package://{MODELS_PACKAGE}/arm6.urdf"
TURNTABLE_URL = f"package://{MODELS_PACKAGE}/turntable.urdf"
RENDERER = "vtk"
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 7))
# The rod in its own frame R: from 0.03 m to 0.13 m along +x (task.rod_length, fixed by the
# model); its far end is controlled. R is the flange frame E turned by task.tool_tilt about E's
# z axis (the weld ``rod_weld``; R = E for the default straight tool).
ROD_TIP_R = np.array([0.13, 0.0, 0.0])
ROD_AXIS_R = np.array([1.0, 0.0, 0.0])
# models/arm6.urdf's flange-to-rod weld, as written there (the tilted tool rewrites its origin).
ROD_WELD = '<joint name="rod_weld" type="fixed"><parent link="link6"/><child link="rod"/><origin xyz="0 0 0"/>'

# The joints' position servos (the plant's implicit PD) [N m / rad, N m s / rad].
# Shoulder and elbow joints (1-3) and wrist joints (4-6): each near or above critical damping
# for its inertia without being overdamped, so that every joint settles within a look (the
# wrist's former d = 40 was 45 times critical: a 10 1/s pole, 2.6 mrad left after 0.4 s).
ARM_GAINS = (PdControllerGains(p=1000.0, d=60.0),) * 3 + (PdControllerGains(p=200.0, d=4.0),) * 3
# The table: near critical damping for its inertia (about 0.13 kg m^2: zeta 1.04, slowest pole
# 42 1/s), so that it has settled at every image (docs/ROBOT_CELL.md).
TABLE_GAINS = PdControllerGains(p=400.0, d=15.0)
# Contact: the wall's point-contact stiffness [N/m] (1 N presses it 10 um), Hunt-Crossley
# dissipation [s/m] and Coulomb friction; the URDFs carry the same values for their shapes.
CONTACT_STIFFNESS = 1.0e5
CONTACT_DISSIPATION = 10.0
FRICTION = CoulombFriction(0.3, 0.3)
# The wall pieces of the pipe the camera renders (camera_pipe_params): the default pipe's.
CAMERA_BORE_SEGMENTS = 16
# The two rods' diffuse colours (RGB in [0, 1]): the rod's is models/arm6.urdf's ``rod_red``;
# the colour-image measurement finds them by these (partial_servo.cell.colour_image).
ROD_COLOUR = (0.85, 0.10, 0.10)
PIPE_COLOUR = (0.15, 0.45, 0.85)


@dataclass(frozen=True)
class CellGeometry:
    """Where the cell's parts stand, derived once from the scenario [m, rad, px].

    ``p_WT``: the pipe's upper endpoint in W (the task frame's origin); ``X_WB_translation``:
    the arm's base; the camera's circle radius ``r``, ``axis_offset`` (x, z) in T, the image
    ``width``, ``height`` and focal length ``f`` are the scenario's camera block and task.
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

    @classmethod
    def of(cls, scenario):
        task, camera = scenario.task, scenario.camera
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
        )


def configure_package_map(package_map):
    """Register the installed ``partial_servo_models`` package (its package.xml) and drop
    ``drake_models``, so that a stray reference to it fails at once instead of downloading."""
    if package_map.Contains("drake_models"):
        package_map.Remove("drake_models")
    if not package_map.Contains(MODELS_PACKAGE):
        package_xml = importlib.resources.files(MODELS_PACKAGE).joinpath("package.xml")
        package_map.AddPackageXml(str(package_xml))


@dataclass
class Cell:
    """Handles of the built cell: the plant and its scene graph (contact, Meshcat), the sensor,
    and the camera's kinematic copy of the plant with its own scene graph (``render_plant``,
    ``render_scene_graph``: the renderer; see :func:`build_cell`)."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    sensor: RgbdSensor
    arm: object
    table: object
    rod_body: object
    pipe_body: object
    camera_body: object
    params: CellGeometry
    render_plant: MultibodyPlant = None
    render_scene_graph: SceneGraph = None

    def rod_label(self):
        return int(self.rod_body.index())

    def pipe_label(self):
        return int(self.pipe_body.index())


def pipe_rotation_W(alpha_d, beta_d):
    """R_WPipe: the pipe body's +z is the pipe axis (alpha_d, 1, beta_d) of T, pointing up."""
    d_T = np.array([alpha_d, 1.0, beta_d])
    d_W = R_WT @ (d_T / np.linalg.norm(d_T))
    return RotationMatrix.MakeFromOneVector(d_W, 2)


def camera_config(params):
    """Drake's CameraConfig of the cell's camera (no LCM, no compression: built by hand)."""
    return CameraConfig(
        width=params.width,
        height=params.height,
        focal=CameraConfig.FocalLength(x=params.f, y=params.f),
        center_x=params.width / 2.0,
        center_y=params.height / 2.0,
        clipping_near=0.01,
        clipping_far=5.0,
        z_near=0.01,
        z_far=5.0,
        renderer_name=RENDERER,
        name="camera_sensor",
    )


def principal_point(params):
    """(cx, cy) in Drake's continuous pixel coordinates (pixel i covers [i, i + 1))."""
    return (params.width / 2.0, params.height / 2.0)


def _register_visual(plant, body, X_BG, shape, name, color, label=None):
    """Visual geometry on ``body``: illustration (Meshcat) always; perception (the camera's
    renderer) only when a render ``label`` is given. Geometry the camera never needs to see
    stays out of the renderer, which re-poses every dynamic perception geometry whenever its
    scene graph is queried (the camera's own: once per render, see :func:`build_cell`)."""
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


def _add_pipe(plant, params, camera_copy=False, illustrated=True):
    """A hollow pipe: the wall boxes of :func:`pipe_wall_pieces` (a ring around the bore, a
    chamfer where ``params.chamfer`` > 0), top at p_WT. In the plant: collision shapes, and,
    where ``illustrated`` (a Meshcat draws the cell), illustration shapes. In the camera's copy
    of the cell (``camera_copy``): perception shapes only, of the wall of
    :func:`camera_pipe_params` (the pipe the camera renders). Each role only where something
    reads it: a campaign's trial builds its own cell and draws nothing, and the visuals of a
    chamfered tight pipe's 288 boxes cost each build time (docs/PERFORMANCE.md).

    The pipe is its own body (welded to the world; its index is its render label), but its
    shapes are registered on the world body: anchored geometry is never re-posed, neither by
    the broadphase nor by the renderer, at the plant's rate (on the pipe body, its 16 boxes
    more than doubled the plant's cost per look)."""
    instance = plant.AddModelInstance("pipe")
    pipe = plant.AddRigidBody("pipe", instance, SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.02, 0.02, 0.1)))
    X_WPipe = RigidTransform(pipe_rotation_W(params.alpha_d, params.beta_d), np.asarray(params.p_WT, float))
    plant.WeldFrames(plant.world_frame(), pipe.body_frame(), X_WPipe)
    color = np.array([*PIPE_COLOUR, 1.0])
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


def camera_mount(params):
    """X_PC: the camera in the platter frame, so that at table angle theta the camera pose is
    :func:`partial_servo.maths.frames.camera_pose_in_world` (theta, r, axis_offset, p_WT)."""
    R_WC, p_WC = vector_to_pose(camera_pose_in_world(0.0, params.r, params.axis_offset, params.p_WT))
    X_WC = RigidTransform(RotationMatrix(R_WC), p_WC)
    X_WP = RigidTransform(table_position(params))
    return X_WP.inverse() @ X_WC


def table_position(params):
    """The turntable axis in W: below the pipe top, shifted by axis_offset (x_T, z_T)."""
    ox, oz = params.axis_offset
    offset_W = R_WT @ np.array([ox, 0.0, oz])
    return np.array([params.p_WT[0] + offset_W[0], params.p_WT[1] + offset_W[1], 0.0])


def _add_arm(plant, parser, params):
    """The arm (models/arm6.urdf) with the rod, its base welded at ``params.base_position``, the
    rod welded along the flange's axis or, with ``params.tool_tilt``, turned by that angle about
    the flange's z axis; its model instance."""
    if params.tool_tilt == 0.0:
        arm = parser.AddModelsFromUrl(ARM_URL)[0]
    else:  # the rod welded at an angle to the flange's axis (task.tool_tilt)
        urdf = importlib.resources.files(MODELS_PACKAGE).joinpath("arm6.urdf").read_text(encoding="utf-8")
        if ROD_WELD not in urdf:
            raise RuntimeError("models/arm6.urdf's rod_weld is not the one the tilted tool rewrites")
        tilted = ROD_WELD.replace('xyz="0 0 0"', f'xyz="0 0 0" rpy="0 0 {params.tool_tilt!r}"')
        arm = parser.AddModelsFromString(urdf.replace(ROD_WELD, tilted), "urdf")[0]
    X_WB = RigidTransform(np.asarray(params.base_position, float))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm), X_WB)
    return arm


def arm_plant(scenario):
    """(plant, arm): a finalised MultibodyPlant of the cell's arm alone, for its kinematics before
    the cell is built (the start's checks; the kinematics are the cell plant's: the same chain)."""
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    configure_package_map(parser.package_map())
    arm = _add_arm(plant, parser, CellGeometry.of(scenario))
    plant.Finalize()
    return plant, arm


def _add_bodies(plant, params, camera_copy=False, illustrated=True):
    """The cell's models in ``plant``: the arm, the turntable, the pipe, the camera body welded
    to the platter; returns (arm, table, pipe body, camera body). Called for the plant and for
    the camera's kinematic copy of it (``camera_copy``: without the pipe's collision shapes and
    the illustration-only camera housing, post and bar), so both have the same bodies, in the
    same order: the same indices, hence the same render labels (:func:`build_cell`).
    ``illustrated``: the plant's pipe has illustration shapes (:func:`_add_pipe`)."""
    parser = Parser(plant)
    configure_package_map(parser.package_map())
    arm = _add_arm(plant, parser, params)
    table = parser.AddModelsFromUrl(TURNTABLE_URL)[0]
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName("table_base", table), RigidTransform(table_position(params))
    )
    pipe = _add_pipe(plant, params, camera_copy, illustrated)

    platter = plant.GetBodyByName("platter", table)
    camera = plant.AddRigidBody(
        "camera", table, SpatialInertia(0.2, np.zeros(3), UnitInertia.SolidBox(0.05, 0.05, 0.05))
    )
    X_PC = camera_mount(params)
    plant.WeldFrames(platter.body_frame(), camera.body_frame(), X_PC)
    if not camera_copy:  # Meshcat's (illustration only)
        black = np.array([0.05, 0.05, 0.05, 1.0])
        _register_visual(
            plant, camera, RigidTransform([0.0, 0.0, -0.04]), Box(0.05, 0.04, 0.05), "camera_housing", black
        )
        # Post and bar from the platter up to the camera, behind it (outside its view: Meshcat only).
        p_PC = X_PC.translation()
        radial = np.array([p_PC[0], p_PC[1], 0.0]) / max(np.hypot(p_PC[0], p_PC[1]), 1e-9)
        post_xy = p_PC[:2] + 0.06 * radial[:2]
        post_height = p_PC[2] - 0.03
        _register_visual(
            plant,
            platter,
            RigidTransform([post_xy[0], post_xy[1], 0.02 + post_height / 2]),
            Box(0.03, 0.03, post_height),
            "post",
            np.array([0.3, 0.3, 0.32, 1.0]),
        )
        _register_visual(
            plant,
            platter,
            RigidTransform([post_xy[0] - 0.03 * radial[0], post_xy[1] - 0.03 * radial[1], post_height + 0.01]),
            Box(0.06, 0.06, 0.02),
            "bar",
            np.array([0.3, 0.3, 0.32, 1.0]),
        )
    return arm, table, pipe, camera


def build_cell(builder, scenario, illustrated=True):
    """Add the plant (``task.plant``: Drake's MultibodyPlantConfig), scene graph, renderer and
    camera of the cell of ``scenario`` (an InsertionCell) to ``builder``. ``illustrated``: the
    pipe has illustration shapes in the plant's scene graph (for a Meshcat; :func:`_add_pipe`).

    Returns:
        :class:`Cell`. The plant is finalised; arm and table joints have implicit PD gains.
    """
    params = CellGeometry.of(scenario)
    plant, scene_graph = AddMultibodyPlant(scenario.task.plant, builder)
    arm, table, pipe, camera = _add_bodies(plant, params, illustrated=illustrated)
    for joint_name, gains in zip(ARM_JOINTS, ARM_GAINS):
        actuator = plant.get_mutable_joint_actuator(plant.GetJointActuatorByName(f"a{joint_name[-1]}", arm).index())
        actuator.set_controller_gains(gains)
    table_actuator = plant.GetJointActuatorByName("table_motor", table)
    plant.get_mutable_joint_actuator(table_actuator.index()).set_controller_gains(TABLE_GAINS)
    plant.Finalize()
    arm_geometries = plant.CollectRegisteredGeometries([plant.get_body(i) for i in plant.GetBodyIndices(arm)])
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(arm_geometries))

    # The camera's own scene graph (see the module's docstring): a kinematic copy of the cell
    # posed from the plant's state only when it is queried, i.e. when the sensor renders.
    render_scene_graph = builder.AddNamedSystem("render_scene_graph", SceneGraph())
    render_plant = MultibodyPlant(0.0)
    render_plant.RegisterAsSourceForSceneGraph(render_scene_graph)
    render_camera = _add_bodies(render_plant, params, camera_copy=True)[3]
    render_plant.Finalize()
    same = (
        render_plant.num_positions() == plant.num_positions()
        and render_plant.num_bodies() == plant.num_bodies()
        and all(
            render_plant.get_body(BodyIndex(i)).scoped_name().get_full()
            == plant.get_body(BodyIndex(i)).scoped_name().get_full()
            for i in range(plant.num_bodies())
        )
    )
    if not same:
        raise RuntimeError("the camera's copy of the cell does not match the plant")  # a programming error
    render_scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    poses = builder.AddNamedSystem(
        "render_poses", MultibodyPositionToGeometryPose(render_plant, input_multibody_state=True)
    )
    builder.Connect(plant.get_state_output_port(), poses.get_input_port())
    builder.Connect(poses.get_output_port(), render_scene_graph.get_source_pose_port(render_plant.get_source_id()))
    color_camera, depth_camera = camera_config(params).MakeCameras()
    sensor = RgbdSensor(
        render_plant.GetBodyFrameIdOrThrow(render_camera.index()), RigidTransform(), color_camera, depth_camera
    )
    sensor.set_name("camera_sensor")
    builder.AddSystem(sensor)
    builder.Connect(render_scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return Cell(
        plant=plant,
        scene_graph=scene_graph,
        sensor=sensor,
        arm=arm,
        table=table,
        rod_body=plant.GetBodyByName("rod", arm),
        pipe_body=pipe,
        camera_body=camera,
        params=params,
        render_plant=render_plant,
        render_scene_graph=render_scene_graph,
    )


def gravity_feedforward(plant, context, q):
    """The actuation u_ff (num_actuators,) [N m] that holds the plant still at positions ``q``
    against gravity: u_ff = -B^T tau_g(q), with tau_g Drake's ``CalcGravityGeneralizedForces``
    (generalized forces on the right-hand side of M v' + C v = tau_g + B u) and B the actuation
    matrix (one actuator per joint, reduction 1). ``context`` is a scratch context of ``plant``.
    """
    plant.SetPositions(context, q)
    return -plant.MakeActuationMatrix().T @ plant.CalcGravityGeneralizedForces(context)
