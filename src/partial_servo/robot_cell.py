"""The simulated robot cell of seed sec. 5: a 6-DOF arm holding a rod, a hollow tilted pipe, a
turntable carrying the camera (an RgbdSensor rendered by RenderEngineVtk).

Frame letters: W world (z up), T task frame (origin at the pipe's upper endpoint, y up; see
:mod:`partial_servo.frames`), B the arm's base, E the arm's flange (link6), R the rod body,
C the camera (Drake's camera frame), P the turntable's platter.

Models: ``models/arm6.urdf`` and ``models/turntable.urdf`` (package ``partial_servo_models``);
the pipe is built here from the scenario's tilt, length and radii (a ring of boxes around a
bore), welded to the world as its own body so that it has its own render label. The cell has
no collision geometry: insertion is checked geometrically on the true state, never by contact.
Gravity is off: the arm and the table are ideal position-controlled servos (the plant's implicit
PD on every joint); an industrial controller compensates gravity.
"""

import os
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (Box, ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera,
                              MakeRenderEngineVtk, RenderCameraCore, RenderEngineVtkParams, Rgba,
                              SceneGraph)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import PdControllerGains, SpatialInertia, UnitInertia
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from partial_servo.frames import R_WT, camera_pose_in_world, vector_to_pose

MODELS = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "models")
RENDERER = "vtk"
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 7))
# The rod in the flange frame E: from 0.03 m to 0.13 m along +x; its far end is controlled.
ROD_START_E = np.array([0.03, 0.0, 0.0])
ROD_TIP_E = np.array([0.13, 0.0, 0.0])
ROD_AXIS_E = np.array([1.0, 0.0, 0.0])
ROD_RADIUS = 0.005
ROD_LENGTH = 0.10


@dataclass
class CellParameters:
    """Geometry of the cell [m, rad, px]. ``p_WT``: the pipe's upper endpoint in W."""
    r: float = 0.35
    p_WT: tuple = (0.0, 0.0, 0.30)
    axis_offset: tuple = (0.0, 0.0)
    base_position: tuple = (-0.65, 0.0, 0.0)
    base_yaw: float = 0.0
    alpha_d: float = 0.2
    beta_d: float = -0.1
    pipe_length: float = 0.12
    bore_radius: float = 0.007
    outer_radius: float = 0.010
    width: int = 640
    height: int = 480
    f: float = 600.0
    time_step: float = 0.002
    arm_kp: float = 400.0
    arm_kd: float = 40.0
    table_kp: float = 200.0
    table_kd: float = 30.0


@dataclass
class Cell:
    """Handles of the built cell."""
    plant: MultibodyPlant
    scene_graph: SceneGraph
    sensor: RgbdSensor
    arm: object
    table: object
    rod_body: object
    pipe_body: object
    camera_body: object
    params: CellParameters

    def rod_label(self):
        return int(self.rod_body.index())

    def pipe_label(self):
        return int(self.pipe_body.index())


def pipe_rotation_W(alpha_d, beta_d):
    """R_WPipe: the pipe body's +z is the pipe axis (alpha_d, 1, beta_d) of T, pointing up."""
    d_T = np.array([alpha_d, 1.0, beta_d])
    d_W = R_WT @ (d_T / np.linalg.norm(d_T))
    return RotationMatrix.MakeFromOneVector(d_W, 2)


def camera_info(params):
    return CameraInfo(width=params.width, height=params.height, focal_x=params.f, focal_y=params.f,
                      center_x=params.width / 2.0, center_y=params.height / 2.0)


def principal_point(params):
    """(cx, cy) in Drake's continuous pixel coordinates (pixel i covers [i, i + 1))."""
    return (params.width / 2.0, params.height / 2.0)


def _add_pipe(plant, params):
    """A hollow pipe: a ring of boxes between the bore and the outer radius, top at p_WT."""
    instance = plant.AddModelInstance("pipe")
    pipe = plant.AddRigidBody("pipe", instance, SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.02, 0.02, 0.1)))
    X_WPipe = RigidTransform(pipe_rotation_W(params.alpha_d, params.beta_d), np.asarray(params.p_WT, float))
    plant.WeldFrames(plant.world_frame(), pipe.body_frame(), X_WPipe)
    segments = 16
    mid = 0.5 * (params.bore_radius + params.outer_radius)
    thickness = params.outer_radius - params.bore_radius
    width = 2.0 * np.pi * params.outer_radius / segments * 1.05
    color = np.array([0.15, 0.45, 0.85, 1.0])
    for k in range(segments):
        angle = 2.0 * np.pi * k / segments
        X = RigidTransform(RotationMatrix.MakeZRotation(angle),
                           [mid * np.cos(angle), mid * np.sin(angle), -0.5 * params.pipe_length])
        plant.RegisterVisualGeometry(pipe, X, Box(thickness, width, params.pipe_length), f"pipe_wall_{k}", color)
    return pipe


def camera_mount(params):
    """X_PC: the camera in the platter frame, so that at table angle theta the camera pose is
    :func:`partial_servo.frames.camera_pose_in_world` (theta, r, axis_offset, p_WT)."""
    R_WC, p_WC = vector_to_pose(camera_pose_in_world(0.0, params.r, params.axis_offset, params.p_WT))
    X_WC = RigidTransform(RotationMatrix(R_WC), p_WC)
    X_WP = RigidTransform(table_position(params))
    return X_WP.inverse() @ X_WC


def table_position(params):
    """The turntable axis in W: below the pipe top, shifted by axis_offset (x_T, z_T)."""
    ox, oz = params.axis_offset
    offset_W = R_WT @ np.array([ox, 0.0, oz])
    return np.array([params.p_WT[0] + offset_W[0], params.p_WT[1] + offset_W[1], 0.0])


def build_cell(builder, params):
    """Add the plant, scene graph, renderer and camera of the cell to ``builder``.

    Returns:
        :class:`Cell`. The plant is finalised; arm and table joints have implicit PD gains.
    """
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=params.time_step)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    parser = Parser(plant)
    package_map = parser.package_map()
    if package_map.Contains("drake_models"):
        package_map.Remove("drake_models")  # a stray reference fails at once, offline
    package_map.Add("partial_servo_models", MODELS)
    arm = parser.AddModels(os.path.join(MODELS, "arm6.urdf"))[0]
    table = parser.AddModels(os.path.join(MODELS, "turntable.urdf"))[0]
    X_WB = RigidTransform(RotationMatrix.MakeZRotation(params.base_yaw), np.asarray(params.base_position, float))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm), X_WB)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_base", table),
                     RigidTransform(table_position(params)))
    pipe = _add_pipe(plant, params)

    platter = plant.GetBodyByName("platter", table)
    camera = plant.AddRigidBody("camera", table, SpatialInertia(0.2, np.zeros(3), UnitInertia.SolidBox(0.05, 0.05, 0.05)))
    X_PC = camera_mount(params)
    plant.WeldFrames(platter.body_frame(), camera.body_frame(), X_PC)
    black = np.array([0.05, 0.05, 0.05, 1.0])
    plant.RegisterVisualGeometry(camera, RigidTransform([0.0, 0.0, -0.04]), Box(0.05, 0.04, 0.05), "camera_housing", black)
    # Post and bar from the platter up to the camera, behind it (outside its view).
    p_PC = X_PC.translation()
    radial = np.array([p_PC[0], p_PC[1], 0.0]) / max(np.hypot(p_PC[0], p_PC[1]), 1e-9)
    post_xy = p_PC[:2] + 0.06 * radial[:2]
    post_height = p_PC[2] - 0.03
    plant.RegisterVisualGeometry(platter, RigidTransform([post_xy[0], post_xy[1], 0.02 + post_height / 2]),
                                 Box(0.03, 0.03, post_height), "post", np.array([0.3, 0.3, 0.32, 1.0]))
    plant.RegisterVisualGeometry(platter, RigidTransform([post_xy[0] - 0.03 * radial[0], post_xy[1] - 0.03 * radial[1],
                                                          post_height + 0.01]),
                                 Box(0.06, 0.06, 0.02), "bar", np.array([0.3, 0.3, 0.32, 1.0]))

    for joint_name in ARM_JOINTS:
        actuator = plant.get_mutable_joint_actuator(plant.GetJointActuatorByName(f"a{joint_name[-1]}", arm).index())
        actuator.set_controller_gains(PdControllerGains(p=params.arm_kp, d=params.arm_kd))
    table_actuator = plant.GetJointActuatorByName("table_motor", table)
    plant.get_mutable_joint_actuator(table_actuator.index()).set_controller_gains(
        PdControllerGains(p=params.table_kp, d=params.table_kd))
    plant.Finalize()

    scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    core = RenderCameraCore(RENDERER, camera_info(params), ClippingRange(0.01, 5.0), RigidTransform())
    sensor = RgbdSensor(plant.GetBodyFrameIdOrThrow(camera.index()), RigidTransform(),
                        ColorRenderCamera(core, False), DepthRenderCamera(core, DepthRange(0.01, 5.0)))
    sensor.set_name("camera_sensor")
    builder.AddSystem(sensor)
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return Cell(plant=plant, scene_graph=scene_graph, sensor=sensor, arm=arm, table=table,
                rod_body=plant.GetBodyByName("rod", arm), pipe_body=pipe, camera_body=camera, params=params)
