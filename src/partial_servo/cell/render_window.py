"""The cell camera's colour image rendered only in the window where the rod and the pipe are.

The colour measurement (:mod:`partial_servo.cell.colour_image`) reads the rod's and the pipe's
pixels and a few pixels around them; nothing else in the cell has their colours. The renderer's
cost grows with the pixels it draws (RenderEngineVtk on the CPU; docs/PERFORMANCE.md, "The
tight cell's campaign"), so :class:`WindowedColourCamera` renders only the
window of the image that holds them, a margin of :data:`WINDOW_MARGIN` pixels around it, with
the camera's own intrinsics shifted to the window (an ROI readout, as machine-vision cameras
do), and gives the full-size image with the renderer's clear colour elsewhere.

The window is exact, not a guess: it is the bounding box of the projections of points whose
convex hull holds each watched shape (:func:`hull_points`: a box's corners, a cylinder's two end
circles' circumscribed polygons), posed by the same query object the renderer draws from; a
convex shape's projection lies within the hull of its points' projections while the shape is in
front of the camera. A shape that reaches behind the camera's near plane, or one whose hull is
not known (a mesh), gets the full image.

What changes. Inside the window the pixels are the full render's, save where a silhouette edge
passes within rounding of a pixel centre: the renderer may then put that pixel on the other side
(seen on a vertical edge of the pipe, one column of edge pixels). tests/test_render_window.py
bounds what that does to the image error. Outside the window the arm and
the platter are not drawn: the measurement does not read them, as neither has the rod's or the
pipe's colour (see :mod:`partial_servo.cell.colour_image`); with image noise, a dark platter pixel
there can no longer pass for the pipe's.

Pixels: u right, v down, pixel i covering [i, i + 1) (Drake's camera frame: +x right, +y down,
+z out of the lens).
"""

import copy
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    Cylinder,
    QueryObject,
    RenderCameraCore,
    RenderEngineVtkParams,
    RenderLabel,
    Role,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageRgba8U

from partial_servo.systems.caching import weakly

# Pixels of margin around the watched shapes' projections (the measurement reads up to 3 beyond
# an object's run, the renderer's edge smoothing spreads over 1 to 2).
WINDOW_MARGIN = 8
# The sides of the polygon circumscribed about a cylinder's end circles.
CIRCLE_SIDES = 16


def hull_points(shape, X_FG):
    """(n, 3) points in frame F whose convex hull holds ``shape`` posed at X_FG (its geometry
    frame G in F): a Box's 8 corners; a Cylinder's two end circles as polygons of
    :data:`CIRCLE_SIDES` sides circumscribed about them (2 x 16 points). None for any other
    shape (its window is the full image)."""
    if isinstance(shape, Box):
        half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        points_G = signs * half
    elif isinstance(shape, Cylinder):
        angles = 2.0 * np.pi * np.arange(CIRCLE_SIDES) / CIRCLE_SIDES
        reach = shape.radius() / math.cos(math.pi / CIRCLE_SIDES)
        ring = np.stack([reach * np.cos(angles), reach * np.sin(angles)], axis=1)
        half = 0.5 * shape.length()
        points_G = np.vstack([np.column_stack([ring, np.full(CIRCLE_SIDES, z)]) for z in (-half, half)])
    else:
        return None
    return (X_FG.rotation().matrix() @ points_G.T).T + X_FG.translation()


def pixel_window(points_C, width, height, focal, center, near, margin=WINDOW_MARGIN):
    """The window (u0, v0, u1, v1) [px, integers; columns u0..u1 - 1, rows v0..v1 - 1] of a
    ``width`` x ``height`` image that holds the projections of ``points_C`` (n, 3) (camera
    frame: z forward) with ``margin`` pixels around them, clipped to the image; (0, 0, 0, 0)
    where they all project outside it; None (the full image) where a point is not beyond the
    ``near`` plane. ``focal`` (fx, fy) and ``center`` (cx, cy) [px]: the camera's intrinsics."""
    points_C = np.asarray(points_C, dtype=float)
    z = points_C[:, 2]
    if np.any(z <= near):
        return None
    u = focal[0] * points_C[:, 0] / z + center[0]
    v = focal[1] * points_C[:, 1] / z + center[1]
    u0 = max(math.floor(u.min()) - margin, 0)
    v0 = max(math.floor(v.min()) - margin, 0)
    u1 = min(math.ceil(u.max()) + margin, width)
    v1 = min(math.ceil(v.max()) + margin, height)
    if u0 >= u1 or v0 >= v1:
        return (0, 0, 0, 0)
    return (u0, v0, u1, v1)


def window_camera(camera, window):
    """The ColorRenderCamera of ``camera``'s pixels ``window`` (u0, v0, u1, v1): its intrinsics
    with the window's size and the principal point moved by (-u0, -v0)."""
    core = camera.core()
    intrinsics = core.intrinsics()
    u0, v0, u1, v1 = window
    info = CameraInfo(
        u1 - u0,
        v1 - v0,
        intrinsics.focal_x(),
        intrinsics.focal_y(),
        intrinsics.center_x() - u0,
        intrinsics.center_y() - v0,
    )
    clipping = ClippingRange(core.clipping().near(), core.clipping().far())
    return ColorRenderCamera(
        RenderCameraCore(core.renderer_name(), info, clipping, core.sensor_pose_in_camera_body()), False
    )


class WindowedColourCamera(LeafSystem):
    """The colour image of a camera, rendered in the window of the watched shapes only (see the
    module's docstring).

    .. pydrake_system::

        name: WindowedColourCamera
        input_ports:
        - geometry_query
        output_ports:
        - color_image

    ``color_image``: ImageRgba8U of the camera's full size, the render of :func:`pixel_window`'s
    window of the shapes ``watched`` and the renderer's clear colour elsewhere.

    Args:
        scene_graph: the SceneGraph the camera renders from (its model inspector gives the
            watched shapes and their frames).
        camera: the full image's ColorRenderCamera (the RgbdSensor's).
        parent_frame: the FrameId the camera is mounted on; X_PB: the camera body in it.
        watched: the GeometryIds of the shapes the window must hold (the rod's and the pipe's).
        clear_colour: the renderer's background (RGB in [0, 1]; RenderEngineVtkParams' default).
        margin: :data:`WINDOW_MARGIN`.
    """

    def __init__(self, scene_graph, camera, parent_frame, X_PB, watched, clear_colour=None, margin=WINDOW_MARGIN):
        super().__init__()
        inspector = scene_graph.model_inspector()
        # Copies: the sensor's own camera and pose would keep the sensor, and the diagram, alive.
        self.camera, self.parent_frame, self.X_PB = copy.copy(camera), parent_frame, RigidTransform(X_PB)
        self.margin = int(margin)
        intrinsics = camera.core().intrinsics()
        self.size = (intrinsics.width(), intrinsics.height())
        self.focal = (intrinsics.focal_x(), intrinsics.focal_y())
        self.center = (intrinsics.center_x(), intrinsics.center_y())
        self.near = camera.core().clipping().near()
        self.X_BC = camera.core().sensor_pose_in_camera_body()
        # The watched shapes' hull points, grouped by the frame they move with.
        by_frame = {}
        self.full_image_only = False
        for geometry in watched:
            points = hull_points(inspector.GetShape(geometry), inspector.GetPoseInFrame(geometry))
            if points is None:
                self.full_image_only = True
                continue
            by_frame.setdefault(inspector.GetFrameId(geometry), []).append(points)
        self.hulls = [(frame, np.vstack(points)) for frame, points in by_frame.items()]
        rgb = RenderEngineVtkParams().default_clear_color if clear_colour is None else clear_colour
        self.clear = np.append(np.rint(255.0 * np.asarray(rgb, dtype=float)[:3]), 255).astype(np.uint8)
        self._query = self.DeclareAbstractInputPort("geometry_query", AbstractValue.Make(QueryObject()))
        width, height = self.size
        self.DeclareAbstractOutputPort(  # (weakly: a bound method here would keep the diagram alive)
            "color_image",
            lambda: AbstractValue.Make(ImageRgba8U(width, height)),
            weakly(self._calc),
            {self._query.ticket()},
        )

    def window(self, query):
        """The pixel window (u0, v0, u1, v1) to render at the query's poses, or None (all)."""
        if self.full_image_only or not self.hulls:
            return None
        X_CW = (query.GetPoseInWorld(self.parent_frame) @ self.X_PB @ self.X_BC).inverse()
        points_W = [(query.GetPoseInWorld(frame) @ points.T).T for frame, points in self.hulls]
        points_C = (X_CW @ np.vstack(points_W).T).T
        return pixel_window(points_C, *self.size, self.focal, self.center, self.near, self.margin)

    def _calc(self, context, output):
        query = self._query.Eval(context)
        window = self.window(query)
        image = output.get_mutable_value()
        if window is None:
            image.mutable_data[:] = query.RenderColorImage(self.camera, self.parent_frame, self.X_PB).data
            return
        image.mutable_data[:] = self.clear
        u0, v0, u1, v1 = window
        if u1 > u0:
            render = query.RenderColorImage(window_camera(self.camera, window), self.parent_frame, self.X_PB)
            image.mutable_data[v0:v1, u0:u1] = render.data


def add_windowed_camera(builder, cell, name="windowed_colour_camera"):
    """Add a :class:`WindowedColourCamera` of the cell's camera (its RgbdSensor's colour camera,
    mount and scene graph) watching the tool and the part (the render copy's perception shapes
    of the tool's bodies and of the part's label) to ``builder``, its query input connected;
    returns it (connect its ``color_image`` where the sensor's would go)."""
    inspector = cell.render_scene_graph.model_inspector()
    tool_frames = {cell.render_plant.GetBodyFrameIdOrThrow(body.index()) for body in cell.models.tool_bodies}
    pipe_label = RenderLabel(int(cell.pipe_body.index()))
    watched = [
        geometry
        for geometry in inspector.GetAllGeometryIds(Role.kPerception)
        if inspector.GetFrameId(geometry) in tool_frames
        or inspector.GetPerceptionProperties(geometry).GetPropertyOrDefault("label", "id", RenderLabel.kDontCare)
        == pipe_label
    ]
    camera = WindowedColourCamera(
        cell.render_scene_graph,
        cell.sensor.default_color_render_camera(),
        cell.sensor.default_parent_frame_id(),
        cell.sensor.default_X_PB(),
        watched,
        clear_colour=cell.clear_colour(),
    )
    builder.AddNamedSystem(name, camera)
    builder.Connect(cell.render_scene_graph.get_query_output_port(), camera.get_input_port())
    return camera
