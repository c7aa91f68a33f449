"""The cell's camera: Drake's CameraConfig of the scenario (``task.station.camera``, or the
task's image size and focal length), and its mount on the turntable on the paper's circle.

Frame letters: W world, M the camera's mount (the turntable's platter), C the camera (Drake's
camera frame: +x right, +y down, +z out of the lens). Pixels: Drake's, pixel i covering [i, i + 1).
"""

import copy
import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraConfig

from partial_servo.maths.frames import camera_pose_in_world, vector_to_pose
from partial_servo.scenario import ScenarioError

# The renderer of the default camera (RenderEngineVtk: no display needed).
RENDERER = "vtk"
# The camera's mount is checked against the paper's circle at this table angle [rad], to this [m].
MOUNT_CHECK_ANGLE = 0.7
MOUNT_TOLERANCE = 1e-6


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
    if not given.rgb:
        raise ScenarioError(f"{where}.rgb must stay true: the measurement reads the colour image")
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
    config = copy.deepcopy(given)
    config.focal = CameraConfig.FocalLength(x=focal_x, y=focal_y)
    config.center_x, config.center_y = cx, cy
    config.renderer_name = given.renderer_name if given.renderer_name != "default" else RENDERER
    config.name = "camera_sensor"
    return config


def camera_mount(params, X_WM):
    """X_MC: the camera in its mount frame M (posed at X_WM when the table's angle is 0), so that
    at table angle theta the camera pose is :func:`partial_servo.maths.frames.camera_pose_in_world`
    (theta, r, axis_offset, p_WT)."""
    R_WC, p_WC = vector_to_pose(camera_pose_in_world(0.0, params.r, params.axis_offset, params.p_WT))
    return X_WM.inverse() @ RigidTransform(RotationMatrix(R_WC), p_WC)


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
