"""The colour image rendered in the rod's and the pipe's window (cell/render_window.py): the
window's geometry, and the rendered cell against the whole render, with the view partly hidden."""

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, GeometryInstance, PerceptionProperties, RenderLabel, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from conftest import analytic_uv, pose_cell, scenario_path
from partial_servo.cell.colour_image import measure_colour, noisy_image
from partial_servo.cell.crossing_points import ALIGNMENT, INSERTION, measure
from partial_servo.cell.diagram import build_cell_diagram
from partial_servo.cell.model import principal_point
from partial_servo.cell.render_window import WINDOW_MARGIN, WindowedColourCamera, hull_points, pixel_window
from partial_servo.scenario import load_scenario
from partial_servo.scenario.tasks.station import default_station

# The shipped cell's tool and part colours (models/arm6_station.yaml), and its arm's home.
ROD_COLOUR = tuple(default_station().tool.colour)
PIPE_COLOUR = tuple(default_station().part.colour)
NOMINAL_ARM = np.array(default_station().arm.home)

SCENARIO = load_scenario(scenario_path("rod_insertion.yaml"))


def test_hull_points_hold_the_shape():
    X = RigidTransform(RotationMatrix.MakeXRotation(0.3), [0.1, -0.2, 0.3])
    corners = hull_points(Box(0.2, 0.4, 0.6), X)
    assert corners.shape == (8, 3)
    local = (X.inverse() @ corners.T).T
    np.testing.assert_allclose(np.sort(np.abs(local), axis=0)[0], [0.1, 0.2, 0.3], atol=1e-12)
    ring = (X.inverse() @ hull_points(Cylinder(0.05, 0.2), X).T).T
    assert ring.shape == (32, 3)
    np.testing.assert_allclose(np.abs(ring[:, 2]), 0.1, atol=1e-12)
    # The polygon is circumscribed: its edges' midpoints are on the circle, its corners beyond.
    radius = np.hypot(ring[:16, 0], ring[:16, 1])
    midpoints = 0.5 * (ring[:16, :2] + np.roll(ring[:16, :2], -1, axis=0))
    np.testing.assert_allclose(np.hypot(midpoints[:, 0], midpoints[:, 1]), 0.05, rtol=1e-12)
    assert np.all(radius > 0.05)
    assert hull_points(Sphere(0.1), X) is None


def test_pixel_window():
    points = np.array([[0.0, 0.0, 1.0], [0.1, 0.05, 1.0]])  # (320, 240) and (370, 265) at f = 500
    assert pixel_window(points, 640, 480, (500.0, 500.0), (320.0, 240.0), 0.01) == (312, 232, 378, 273)
    assert pixel_window(points, 640, 480, (500.0, 500.0), (320.0, 240.0), 0.01, margin=0) == (320, 240, 370, 265)
    # Clipped to the image; all outside it: an empty window; behind the near plane: the full image.
    shifted = points + [0.6, 0.0, 0.0]
    assert pixel_window(shifted, 640, 480, (500.0, 500.0), (320.0, 240.0), 0.01) == (612, 232, 640, 273)
    assert pixel_window(points + [2.0, 0.0, 0.0], 640, 480, (500.0, 500.0), (320.0, 240.0), 0.01) == (0, 0, 0, 0)
    assert pixel_window(points - [0.0, 0.0, 1.0], 640, 480, (500.0, 500.0), (320.0, 240.0), 0.01) is None


@pytest.fixture(scope="module")
def rendered():
    built = build_cell_diagram(SCENARIO)
    return built, built.diagram.CreateDefaultContext()


def images(rendered, q_arm, theta):
    """(windowed colour image, the sensor's whole colour image, its label image, the window)."""
    built, context = rendered
    cell = built.cell
    pose_cell(built, context, q_arm, theta)
    camera = built.systems["station"].GetSubsystemByName("windowed_colour_camera")
    camera_context = camera.GetMyContextFromRoot(context)
    windowed = np.array(camera.GetOutputPort("color_image").Eval(camera_context).data)
    window = camera.window(camera.get_input_port().Eval(camera_context))
    sensor_context = cell.sensor.GetMyContextFromRoot(context)
    whole = np.array(cell.sensor.color_image_output_port().Eval(sensor_context).data)
    labels = np.array(cell.sensor.label_image_output_port().Eval(sensor_context).data[:, :, 0])
    return windowed, whole, labels, window


VIEWS = [
    (None, None, ALIGNMENT),
    (-0.4636, [0.015, 0.05, 0.0075, 0.3 * 0.8944, 0.3 * -0.4472], ALIGNMENT),
    (0.5, [0.001, -0.01, 0.001, 0.0, 0.0], INSERTION),
]


def arm_pose(built, P):
    if P is None:
        return built.extras["q0"]
    result = built.extras["kinematics"].solve(NOMINAL_ARM, SCENARIO.task.goal_pose() + np.array(P), max_iterations=200)
    assert result.success
    return result.q


@pytest.mark.parametrize("theta, P, stage", VIEWS)
def test_the_window_holds_the_rod_and_the_pipe_and_measures_as_the_whole_image(rendered, theta, P, stage):
    built, _ = rendered
    cell = built.cell
    theta = SCENARIO.camera.theta0 if theta is None else theta
    windowed, whole, labels, window = images(rendered, arm_pose(built, P), theta)
    assert window is not None
    u0, v0, u1, v1 = window
    height, width = labels.shape
    assert (u1 - u0) * (v1 - v0) < 0.5 * width * height  # the point of it
    # Every pixel of the rod and the pipe is inside, at least the margin less a pixel from its
    # edge (the hull points are exact to the renderer's sampling), where the image is not clipped.
    rows, cols = np.nonzero((labels == cell.rod_label()) | (labels == cell.pipe_label()))
    assert rows.size > 0
    assert cols.min() - u0 >= min(WINDOW_MARGIN - 1, cols.min()) and u1 - 1 - cols.max() >= min(
        WINDOW_MARGIN - 1, width - 1 - cols.max()
    )
    assert rows.min() - v0 >= min(WINDOW_MARGIN - 1, rows.min()) and v1 - 1 - rows.max() >= min(
        WINDOW_MARGIN - 1, height - 1 - rows.max()
    )
    # Outside the window: the renderer's clear colour (the whole render's background there).
    outside = np.ones((height, width), bool)
    outside[v0:v1, u0:u1] = False
    assert np.all(windowed[outside] == windowed[0, 0]) or not outside[0, 0]
    background = whole[(labels == 32766)]  # RenderLabel.kEmpty
    np.testing.assert_array_equal(np.median(background, axis=0), windowed[outside][0])
    # Inside: the whole render's pixels, but for a few edge pixels the renderer rounds the other way.
    differs = np.any(windowed[v0:v1, u0:u1] != whole[v0:v1, u0:u1], axis=2)
    assert differs.mean() < 0.01
    # The measurement: the same, to 0.1 px, noise-free and with the campaigns' noise.
    center, f = principal_point(cell.params), cell.params.f
    for noise in (0.0, 2.0):
        a = measure_colour(noisy_image(whole, noise, 0, 5), ROD_COLOUR, PIPE_COLOUR, stage, center, f)
        b = measure_colour(noisy_image(windowed, noise, 0, 5), ROD_COLOUR, PIPE_COLOUR, stage, center, f)
        assert a.valid and b.valid
        np.testing.assert_allclose(b.E, a.E, atol=0.1)


def test_nothing_watched_gets_the_whole_image(rendered):
    built, context = rendered
    cell = built.cell
    camera = WindowedColourCamera(
        cell.render_scene_graph,
        cell.sensor.default_color_render_camera(),
        cell.sensor.default_parent_frame_id(),
        cell.sensor.default_X_PB(),
        [],
    )
    query = cell.render_scene_graph.get_query_output_port().Eval(cell.render_scene_graph.GetMyContextFromRoot(context))
    assert camera.window(query) is None  # nothing watched: nothing to window


def test_the_arm_partly_hiding_the_rod():
    """A grey occluder (the arm's colour) between the camera and the rod's upper half, in the
    start view: the colour measurement (windowed) agrees with the label image's, which sees the
    rod's visible part only, and with the whole render's."""
    built = build_cell_diagram(SCENARIO)
    cell, context = built.cell, built.diagram.CreateDefaultContext()
    plant_context = cell.plant.GetMyContextFromRoot(context)
    q0 = built.extras["q0"]
    tip_W, axis_W = built.extras["kinematics"].tip_and_axis_W(q0)
    X_WC = cell.plant.EvalBodyPoseInWorld(plant_context, cell.camera_body)
    rod_middle = tip_W - 0.07 * axis_W  # 7 cm up the 10 cm rod
    towards = X_WC.translation() - rod_middle
    centre = rod_middle + 0.4 * towards  # 40 % of the way to the camera
    occluder = GeometryInstance(
        RigidTransform(RotationMatrix.MakeFromOneVector(towards / np.linalg.norm(towards), 2), centre),
        Box(0.04, 0.04, 0.002),
        "occluder",
    )
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", Rgba(0.6, 0.6, 0.62, 1.0))
    perception.AddProperty("label", "id", RenderLabel(7777))
    occluder.set_perception_properties(perception)
    scene_graph = cell.render_scene_graph
    scene_graph.RegisterGeometry(
        scene_graph.GetMyMutableContextFromRoot(context),
        cell.render_plant.get_source_id(),
        scene_graph.model_inspector().world_frame_id(),
        occluder,
    )
    windowed, whole, labels, _ = images((built, context), q0, SCENARIO.camera.theta0)
    assert np.any(labels == 7777)
    rod = labels == cell.rod_label()
    hidden_rows = np.flatnonzero(np.any(labels == 7777, axis=1) & ~np.any(rod, axis=1))
    rod_rows = np.flatnonzero(np.any(rod, axis=1))
    assert hidden_rows.size > 10 and rod_rows.size > 20  # the rod is partly hidden, partly seen
    assert hidden_rows.min() < rod_rows.max()  # a gap within the rod's rows, not beyond them
    center, f = principal_point(cell.params), cell.params.f
    label = measure(labels, cell.rod_label(), cell.pipe_label(), ALIGNMENT, center, f)
    for image in (windowed, whole):
        colour = measure_colour(noisy_image(image, 2.0, 0, 3), ROD_COLOUR, PIPE_COLOUR, ALIGNMENT, center, f)
        assert label.valid and colour.valid
        assert colour.E[0] == pytest.approx(label.E[0], abs=0.5)
        assert colour.E[1] == pytest.approx(label.E[1], abs=1.0)
        # i_alpha from fewer crossing points: within 0.01 of the label image's (whose points are
        # pixel boundaries), the rod's line within 0.01 in slope of the analytic projection's.
        assert colour.E[2] == pytest.approx(label.E[2], abs=0.01)
        assert abs(colour.rod.first_row - label.rod.first_row) <= 1
        ua, ub = (analytic_uv(X_WC, p, cell.params) for p in (tip_W, tip_W - 0.05 * axis_W))
        assert colour.rod.slope == pytest.approx((ub[0] - ua[0]) / (ub[1] - ua[1]), abs=0.01)
        np.testing.assert_allclose(colour.rod.lower_end(f, center[1]), ua, atol=1.0)


def test_the_loop_measures_the_windowed_image_and_the_whole_one_stays_selectable(rendered):
    built, context = rendered
    measurement = built.systems["measurement"]
    windowed, _, labels, _ = images(rendered, built.extras["q0"], SCENARIO.camera.theta0)
    state = measurement.EvalUniquePeriodicDiscreteUpdate(measurement.GetMyContextFromRoot(context))
    expected = measurement.measure_image(measurement.measured_image(windowed, labels, 0), ALIGNMENT)
    np.testing.assert_allclose(state.get_vector().CopyToVector()[:3], expected.E, atol=1e-12)
    whole = build_cell_diagram(SCENARIO, render_window=False)
    names = {system.get_name() for system in whole.systems["station"].GetSystems()}
    assert "windowed_colour_camera" not in names and "windowed_colour_camera" in {
        system.get_name() for system in built.systems["station"].GetSystems()
    }
