"""The crossing points from the colour image: synthetic images with known sub-pixel edges, and
the rendered cell against the label image (the ground truth) and the analytic projection."""

import numpy as np
import pytest
from pydrake.geometry import Role

from conftest import analytic_uv, pose_cell, scenario_path
from partial_servo.cell.colour_image import (
    NoisyImage,
    colour_crossing_points,
    covered_mask,
    fit_colour_segment,
    gather,
    longest_runs,
    measure_colour,
    noisy_image,
    object_mask,
    run_edges,
    runs_edges,
)
from partial_servo.cell.crossing_points import (
    ALIGNMENT,
    INSERTION,
    crossing_points,
    fit_segment,
    longest_run_centres,
    measure,
    median,
)
from partial_servo.cell.diagram import build_cell_diagram
from partial_servo.cell.model import pipe_rotation_W, principal_point
from partial_servo.maths import imperfect_truth
from partial_servo.scenario import ScenarioError, load_scenario
from partial_servo.scenario.tasks.station import default_station

# The shipped cell's tool and part colours (models/arm6_station.yaml), and its arm's home.
ROD_COLOUR = tuple(default_station().tool.colour)
PIPE_COLOUR = tuple(default_station().part.colour)
NOMINAL_ARM = np.array(default_station().arm.home)

H, W = 120, 160
BACKGROUND = np.array([204.0, 229.0, 255.0])


def band_image(left, right, colour=ROD_COLOUR, shade=True, height=H, width=W, background=BACKGROUND):
    """(height, width, 4) uint8: a vertical band [left, right) [px] of ``colour``, shaded like a
    lit cylinder (brightest in the middle), each pixel box-filtered (the covered fraction of
    it is the object's)."""
    edges = np.arange(width + 1, dtype=float)
    covered = np.clip(np.minimum(edges[1:], right) - np.maximum(edges[:-1], left), 0.0, 1.0)
    centres = edges[:-1] + 0.5
    s = np.sqrt(np.clip(1.0 - ((centres - 0.5 * (left + right)) / (0.5 * (right - left))) ** 2, 0.3**2, 1.0))
    s = s if shade else np.ones(width)
    row = covered[:, None] * (s[:, None] * 255.0 * np.asarray(colour)) + (1.0 - covered[:, None]) * background
    image = np.empty((height, width, 4), np.uint8)
    image[:, :, :3] = np.rint(row)[None, :, :]
    image[:, :, 3] = 255
    return image


@pytest.mark.parametrize("left, right", [(40.3, 52.8), (70.0, 81.0), (101.62, 130.17)])
def test_sub_pixel_edges_of_a_blended_band(left, right):
    image = band_image(left, right)
    mask = object_mask(image, ROD_COLOUR)
    points, widths = colour_crossing_points(image, ROD_COLOUR, spacing=20, first_line=10)
    assert points.shape == (6, 2)
    np.testing.assert_allclose(points[:, 1], 0.5 * (left + right), atol=0.02)
    # The widths are a little wide: an edge pixel's object part is darker (the limb) than the
    # run's end pixel that stands for it, which overstates its coverage on both sides alike.
    np.testing.assert_allclose(widths, right - left, atol=0.15)
    # The label image's measurement of the same band: pixel boundaries only (its centre within
    # half a pixel, not better).
    labels_points, _ = crossing_points(covered_mask(image, mask))
    assert np.all(np.abs(labels_points[:, 1] - 0.5 * (left + right)) <= 0.5 + 1e-9)


def test_a_sampled_band_gives_the_label_images_crossing_points():
    # No blending (each pixel sampled at its centre, as the renderer does away from steps):
    # the colour measurement is the label measurement.
    image = band_image(40.3, 52.8)
    hard = band_image(40.0, 53.0)  # the pixels whose centres lie in [40.3, 52.8)
    assert np.array_equal(covered_mask(image, object_mask(image, ROD_COLOUR)), object_mask(hard, ROD_COLOUR))
    points, widths = colour_crossing_points(hard, ROD_COLOUR)
    np.testing.assert_allclose(points[:, 1], 46.5, atol=1e-12)
    np.testing.assert_allclose(widths, 13.0, atol=1e-12)


def test_the_background_the_grey_arm_and_the_dark_platter_are_neither_rod_nor_pipe():
    image = np.zeros((4, 4, 3))
    image[0] = BACKGROUND
    image[1] = 255.0 * np.array([0.55, 0.57, 0.60])  # the arm's grey
    image[2] = 255.0 * np.array([0.20, 0.30, 0.55])  # the platter's blue
    image[3] = 255.0 * np.array([0.25, 0.26, 0.28])  # the arm's dark grey
    for colour in (ROD_COLOUR, PIPE_COLOUR):
        assert not object_mask(image, colour).any()
    shades = np.array(
        [[[s * 255.0 * c for c in colour] for s in (0.3, 0.6, 1.0)] for colour in (ROD_COLOUR, PIPE_COLOUR)]
    )
    assert object_mask(shades[:1], ROD_COLOUR).all() and not object_mask(shades[:1], PIPE_COLOUR).any()
    assert object_mask(shades[1:], PIPE_COLOUR).all() and not object_mask(shades[1:], ROD_COLOUR).any()


def test_a_tilted_blended_rod_gives_its_line():
    # A rod u = 60 + 0.3 (v - 0) of half width 5.4 px, box-filtered on a 4 x 4 sub-grid.
    height, width, sub = 200, 160, 4
    v = (np.arange(height * sub) + 0.5) / sub
    u = (np.arange(width * sub) + 0.5) / sub
    inside = np.abs(u[None, :] - (60.0 + 0.3 * v[:, None])) <= 5.4
    inside &= (v[:, None] >= 20.0) & (v[:, None] <= 180.0)
    covered = inside.reshape(height, sub, width, sub).mean(axis=(1, 3))
    colour = covered[:, :, None] * 200.0 * np.asarray(ROD_COLOUR) + (1.0 - covered[:, :, None]) * BACKGROUND
    segment = fit_colour_segment(np.rint(colour).astype(np.uint8), ROD_COLOUR)
    assert segment.slope == pytest.approx(0.3, abs=0.002)
    assert segment.u_at(100.0) == pytest.approx(90.0, abs=0.05)
    assert segment.first_row == 20 and segment.last_row == 179


def test_a_partly_hidden_rod_is_measured_on_its_visible_part():
    # A grey occluder (the arm) hides the upper half of the rod, and a blue pipe stands beside
    # it: the colour measurement is the one of the label image of what is visible.
    image = band_image(70.3, 81.8, height=200)
    image[:, 110:130, :3] = np.rint(0.8 * 255.0 * np.asarray(PIPE_COLOUR))
    image[:60, 50:100, :3] = np.rint(0.6 * 255.0 * np.array([0.55, 0.57, 0.60]))
    labels = np.zeros((200, W), np.int32)
    labels[60:, 71:82] = 1  # centres in [70.3, 81.8), below the occluder
    labels[:, 110:130] = 2
    colour = measure_colour(image, ROD_COLOUR, PIPE_COLOUR, INSERTION, (80.0, 100.0), 500.0)
    label = measure(labels, 1, 2, INSERTION, (80.0, 100.0), 500.0)
    assert colour.valid and label.valid
    assert colour.rod.first_row == label.rod.first_row == 60
    assert colour.rod.points[:, 0].min() == label.rod.points[:, 0].min() == 70.5
    np.testing.assert_allclose(colour.rod.points[:, 1], 0.5 * (70.3 + 81.8), atol=0.02)
    np.testing.assert_allclose(colour.E, label.E, atol=0.6)


def test_the_lazy_noisy_image_is_the_noisy_image_where_it_is_read():
    image = band_image(40.3, 52.8)
    whole = noisy_image(image, 2.0, 7, 3)
    lazy = NoisyImage(image, 2.0, 7, 3)
    assert lazy.shape == whole.shape and lazy.ndim == 3
    np.testing.assert_array_equal(np.asarray(lazy), whole)
    rows = np.array([5, 17, 90])
    np.testing.assert_array_equal(lazy[rows, :, :3], whole[rows])
    np.testing.assert_array_equal(lazy[10:40, 30:60], whole[10:40, 30:60])
    flat = np.array([[0, 161, W * H - 1], [W * 7 + 3, 5, 6]])
    np.testing.assert_array_equal(lazy.gather(flat), whole[flat // W, flat % W])
    np.testing.assert_array_equal(gather(image, flat), image[flat // W, flat % W, :3])
    np.testing.assert_array_equal(gather(image[..., :3], flat), image[flat // W, flat % W, :3])  # not contiguous
    # The uniforms drawn as raw 64-bit outputs are numpy's bounded 16-bit integers of the stream.
    uniform, table = imperfect_truth.image_noise_draws(2.0, 7, 3, (H, W, 3))
    reference = np.random.default_rng([7, imperfect_truth.STREAMS["camera.image_noise"], 0, 3])
    np.testing.assert_array_equal(uniform, reference.integers(0, 2**16, (H, W, 3), dtype=np.uint16))
    np.testing.assert_array_equal(table[uniform], imperfect_truth.image_noise(2.0, 7, 3, (H, W, 3)))
    # The measurement reads the same numbers from either.
    a = measure_colour(whole, ROD_COLOUR, PIPE_COLOUR, ALIGNMENT, (80.0, 60.0), 500.0)
    b = measure_colour(lazy, ROD_COLOUR, PIPE_COLOUR, ALIGNMENT, (80.0, 60.0), 500.0)
    assert a.reason == b.reason
    np.testing.assert_array_equal(a.E, b.E)


def test_the_vectorised_runs_and_edges_are_the_per_line_ones():
    rng = np.random.default_rng(4)
    lines = rng.integers(0, 256, (30, 50, 3)).astype(np.float32)
    mask = rng.random((30, 50)) < 0.5
    mask[3] = False  # a line without a run
    mask[4] = [True, True, False] * 16 + [True, True]  # equal runs: the leftmost
    line, start, end = longest_runs(mask)
    assert 3 not in line and list(line) == sorted(line)
    for i, s, e in zip(line, start, end):
        centre, length = longest_run_centres(mask[i])
        assert (0.5 * (s + e), float(e - s)) == (centre, length)
    assert (start[line == 4][0], end[line == 4][0]) == (0, 2)
    left, right = runs_edges(lines, line, start, end)
    for i, s, e, low, high in zip(line, start, end, left, right):
        assert (low, high) == run_edges(lines[i], int(s), int(e))  # the same floats, not only close
    values = rng.random(12)
    assert median(values) == np.median(values) and median(values[:7]) == np.median(values[:7])


def test_the_noise_of_image_j_depends_only_on_the_seed_and_j():
    image = band_image(40.3, 52.8)
    a, b = noisy_image(image, 2.0, 7, 3), noisy_image(image, 2.0, 7, 3)
    assert a.dtype == np.uint8 and a.shape == (H, W, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, noisy_image(image, 2.0, 7, 4))
    assert not np.array_equal(a, noisy_image(image, 2.0, 8, 3))
    np.testing.assert_array_equal(noisy_image(image, 0.0, 7, 3), image[:, :, :3])
    noise = imperfect_truth.image_noise(2.0, 7, 3, (H, W, 3))
    np.testing.assert_array_equal(a, np.clip(np.rint(image[:, :, :3] + noise), 0, 255).astype(np.uint8))
    difference = a.astype(float) - image[:, :, :3]
    assert np.std(difference[image[:, :, :3] < 250]) == pytest.approx(2.0, rel=0.1)
    # Its own stream: not the pixel noise's.
    assert imperfect_truth.STREAMS["camera.image_noise"] not in {
        v for k, v in imperfect_truth.STREAMS.items() if k != "camera.image_noise"
    }


@pytest.mark.parametrize(
    "override, message",
    [
        ("camera.image_noise=-1", "camera.image_noise"),
        ("camera.image_noise=256", "camera.image_noise"),
        ("camera.cell_image=depth", "camera.cell_image"),
    ],
)
def test_bad_image_keys_are_refused(override, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(scenario_path("rod_insertion.yaml"), [override])
    with pytest.raises(ScenarioError, match="needs camera.cell_image: colour"):
        load_scenario(scenario_path("rod_insertion.yaml"), ["camera.image_noise=2", "camera.cell_image=label"])
    with pytest.raises(ScenarioError, match="does not apply"):
        load_scenario(scenario_path("rod_3d.yaml"), ["camera.image_noise=2"])


SCENARIO = load_scenario(scenario_path("rod_insertion.yaml"))


@pytest.fixture(scope="module")
def rendered():
    # The whole colour image measured (the sensor's, as rendered here); the loop's default, the
    # window of the rod and the pipe, is tests/test_render_window.py's.
    built = build_cell_diagram(SCENARIO, render_window=False)
    context = built.diagram.CreateDefaultContext()
    return built, context


def render(rendered, q_arm, theta):
    built, context = rendered
    cell = built.cell
    plant_context = pose_cell(built, context, q_arm, theta)
    sensor_context = cell.sensor.GetMyContextFromRoot(context)
    rgba = np.array(cell.sensor.color_image_output_port().Eval(sensor_context).data)
    labels = np.array(cell.sensor.label_image_output_port().Eval(sensor_context).data[:, :, 0])
    return rgba, labels, cell.plant.EvalBodyPoseInWorld(plant_context, cell.camera_body)


def test_the_rods_rendered_colour_is_the_measurements():
    built = build_cell_diagram(SCENARIO)
    cell = built.cell
    inspector = cell.render_scene_graph.model_inspector()
    rod = cell.render_plant.GetBodyFrameIdOrThrow(cell.rod_body.index())
    (geometry,) = inspector.GetGeometries(rod, Role.kPerception)
    diffuse = inspector.GetPerceptionProperties(geometry).GetProperty("phong", "diffuse")
    np.testing.assert_allclose([diffuse.r(), diffuse.g(), diffuse.b()], ROD_COLOUR, atol=1e-12)


# (camera angle, pose relative to the goal, stage): the start; two alignment views (the rods
# not leaning towards the camera, as tests/test_robot_cell.py's); the rod inside the pipe.
VIEWS = [
    (None, None, ALIGNMENT),
    (-0.4636, [0.015, 0.05, 0.0075, 0.3 * 0.8944, 0.3 * -0.4472], ALIGNMENT),
    (2.6779, [-0.01, 0.07, -0.005, -0.2 * 0.8944, -0.2 * -0.4472], ALIGNMENT),
    (0.5, [0.001, -0.01, 0.001, 0.0, 0.0], INSERTION),
    (2.0, [0.0, -0.01, 0.0, 0.0, 0.0], INSERTION),
]


@pytest.mark.parametrize("theta, P, stage", VIEWS)
@pytest.mark.parametrize("noise", [0.0, 2.0])
def test_rendered_colour_measurement_agrees_with_the_label_image_and_the_projection(rendered, theta, P, stage, noise):
    built, _ = rendered
    cell, kinematics = built.cell, built.extras["kinematics"]
    params = cell.params
    if P is None:
        q, theta = built.extras["q0"], SCENARIO.camera.theta0
    else:
        result = kinematics.solve(NOMINAL_ARM, SCENARIO.task.goal_pose() + np.array(P), max_iterations=200)
        assert result.success
        q = result.q
    rgba, labels, X_WC = render(rendered, q, theta)
    center, f = principal_point(params), params.f
    label = measure(labels, cell.rod_label(), cell.pipe_label(), stage, center, f)
    colour = measure_colour(noisy_image(rgba, noise, 0, 5), ROD_COLOUR, PIPE_COLOUR, stage, center, f)
    assert label.valid and colour.valid
    # Against the label image: ix within 0.5 px, iy within 1 px (in the alignment stage it reads
    # the segments' end rows, each within one row), i_alpha within 0.004; each fitted line
    # within 0.3 px over the rod's rows (the label image's crossing points are pixel boundaries).
    assert colour.E[0] == pytest.approx(label.E[0], abs=0.5)
    assert colour.E[1] == pytest.approx(label.E[1], abs=1.0)
    assert colour.E[2] == pytest.approx(label.E[2], abs=0.004)
    for ours, truth in ((colour.rod, label.rod), (colour.pipe, label.pipe)):
        rows = truth.points[:, 0]
        np.testing.assert_allclose(ours.u_at(rows), truth.u_at(rows), atol=0.3)
        assert abs(ours.first_row - truth.first_row) <= 1 and abs(ours.last_row - truth.last_row) <= 1
    # Against the analytic projection (the label image's own tolerances, tests/test_robot_cell.py).
    tip_W, axis_W = kinematics.tip_and_axis_W(q)
    top_W = np.array(params.p_WT)
    pipe_W = pipe_rotation_W(params.alpha_d, params.beta_d).matrix()[:, 2]
    for segment, a, b in ((colour.rod, tip_W, tip_W - 0.05 * axis_W), (colour.pipe, top_W, top_W - 0.05 * pipe_W)):
        ua, ub = analytic_uv(X_WC, a, params), analytic_uv(X_WC, b, params)
        assert segment.slope == pytest.approx((ub[0] - ua[0]) / (ub[1] - ua[1]), abs=0.01)
        assert segment.u_at(ua[1]) == pytest.approx(ua[0], abs=0.5)
    if stage == ALIGNMENT:
        np.testing.assert_allclose(colour.rod.lower_end(f, center[1]), analytic_uv(X_WC, tip_W, params), atol=1.0)
        np.testing.assert_allclose(colour.pipe.upper_end(f, center[1]), analytic_uv(X_WC, top_W, params), atol=1.0)


def test_the_cells_measurement_reads_the_noisy_colour_image(rendered):
    built, context = rendered
    measurement = built.systems["measurement"]
    assert measurement.params.cell_image == "colour"
    rgba, labels, _ = render(rendered, built.extras["q0"], SCENARIO.camera.theta0)
    measurement_context = measurement.GetMyContextFromRoot(context)
    state = measurement.EvalUniquePeriodicDiscreteUpdate(measurement_context).get_vector().CopyToVector()
    image = measurement.measured_image(rgba, labels, 0)
    expected = measurement.measure_image(image, ALIGNMENT)
    np.testing.assert_allclose(state[:3], expected.E, atol=1e-12)
    assert expected.valid and np.any(expected.E != 0.0)
    labelled = measure(
        labels, built.cell.rod_label(), built.cell.pipe_label(), ALIGNMENT, principal_point(built.cell.params), 500.0
    )
    assert np.abs(expected.E - labelled.E).max() < 0.5
    # The label image stays selectable, and image noise needs the colour image.
    built_label = build_cell_diagram(load_scenario(scenario_path("rod_insertion.yaml"), ["camera.cell_image=label"]))
    assert built_label.systems["measurement"].measure_image(labels, ALIGNMENT).E == pytest.approx(labelled.E)
    fit = fit_segment(labels == built.cell.rod_label())
    assert fit.slope == pytest.approx(expected.rod.slope, abs=0.004)
