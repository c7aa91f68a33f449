"""Crossing-point extraction on synthetic label images with known lines."""

import numpy as np
import pytest

from partial_servo.cell.crossing_points import (
    ALIGNMENT,
    INSERTION,
    CrossingMeasurement,
    crossing_points,
    fit_segment,
    longest_run_centres,
    measure,
    to_paper,
)

H, W = 480, 640
ROD, PIPE = 7, 9


def draw_rod(labels, label, u0, v0, v1, slope, half_width):
    """Fill pixels whose centres lie within half_width (horizontally) of u = u0 + slope (v - v0)."""
    rows = np.arange(H)[:, None] + 0.5
    cols = np.arange(W)[None, :] + 0.5
    inside = (np.abs(cols - (u0 + slope * (rows - v0))) <= half_width) & (rows >= v0) & (rows <= v1)
    labels[inside] = label
    return labels


def test_longest_run_centre_uses_pixel_extents():
    row = np.zeros(20, dtype=bool)
    row[3:5] = True
    row[10:16] = True
    assert longest_run_centres(row) == (13.0, 6.0)  # pixels 10..15 cover [10, 16)
    assert longest_run_centres(np.zeros(5, dtype=bool)) is None


@pytest.mark.parametrize("slope", [0.0, 0.15, -0.3])
def test_crossing_points_and_fitted_line_recover_a_known_rod(slope):
    labels = draw_rod(np.zeros((H, W), np.int32), ROD, 300.0, 50.0, 350.0, slope, 6.0)
    points, lengths = crossing_points(labels == ROD, spacing=20, first_line=10)
    assert points.shape[0] == 15  # rows 50..350 hold the lines 50, 70, ..., 330 (+0.5)
    np.testing.assert_allclose(points[:, 1], 300.0 + slope * (points[:, 0] - 50.0), atol=0.51)
    segment = fit_segment(labels == ROD)
    assert segment.slope == pytest.approx(slope, abs=0.005)
    assert segment.u_at(200.0) == pytest.approx(300.0 + slope * 150.0, abs=0.5)
    assert segment.radius == pytest.approx(6.0, abs=1.0)


def test_noise_specks_do_not_move_the_crossing_points():
    rng = np.random.default_rng(0)
    labels = draw_rod(np.zeros((H, W), np.int32), ROD, 320.0, 60.0, 400.0, 0.1, 5.0)
    clean = fit_segment(labels == ROD)
    specks = rng.random((H, W)) < 0.002
    labels[specks] = ROD
    noisy = fit_segment(labels == ROD)
    assert noisy.slope == pytest.approx(clean.slope, abs=0.01)
    assert noisy.u_at(200.0) == pytest.approx(clean.u_at(200.0), abs=0.5)


def scene(rod_v1=300.0, rod_v0=100.0, pipe_v0=330.0):
    labels = draw_rod(np.zeros((H, W), np.int32), ROD, 310.0, rod_v0, rod_v1, 0.05, 5.0)
    return draw_rod(labels, PIPE, 325.0, pipe_v0, 460.0, 0.1, 9.0)


def test_alignment_measurement_signs_and_goal():
    m = measure(scene(), ROD, PIPE, ALIGNMENT, center=(320.0, 240.0), focal=500.0)
    assert isinstance(m, CrossingMeasurement) and m.valid
    # Goal 80 px above the pipe's top on its axis; the rod's end is above and left of it.
    assert m.goal[1] == pytest.approx(m.pipe.upper_end(500.0, 240.0)[1] - 80.0)
    assert m.goal[0] == pytest.approx(m.pipe.u_at(m.goal[1]))
    ix_m, iy_m = to_paper(m.moving, (320.0, 240.0))
    ix_g, iy_g = to_paper(m.goal, (320.0, 240.0))
    assert m.E[0] == pytest.approx(ix_m - ix_g) and m.E[1] == pytest.approx(iy_m - iy_g)
    assert m.E[2] == pytest.approx(0.05 - 0.1, abs=0.01)


def test_insertion_measurement_pushes_by_about_one_line_and_reads_ix_on_the_rods_line():
    m = measure(scene(rod_v1=340.0, pipe_v0=345.0), ROD, PIPE, INSERTION, center=(320.0, 240.0), focal=500.0)
    assert m.valid
    assert 0.0 < m.E[1] <= 20.0 + 1e-9  # the pipe's uppermost line is one line below the rod's lowest
    assert m.goal[0] == pytest.approx(m.pipe.u_at(m.moving[1]))


def test_unmeasurable_images():
    empty = np.zeros((H, W), np.int32)
    assert not measure(empty, ROD, PIPE, ALIGNMENT, (320.0, 240.0), 500.0).valid
    one_line = draw_rod(np.zeros((H, W), np.int32), ROD, 300.0, 205.0, 215.0, 0.0, 5.0)
    one_line = draw_rod(one_line, PIPE, 300.0, 330.0, 460.0, 0.0, 9.0)
    m = measure(one_line, ROD, PIPE, ALIGNMENT, (320.0, 240.0), 500.0)
    assert not m.valid and "fewer than two" in m.reason
    # The rod runs out of the bottom of the image: its lower end is not seen.
    out = draw_rod(np.zeros((H, W), np.int32), ROD, 150.0, 100.0, 480.0, 0.0, 5.0)
    out = draw_rod(out, PIPE, 325.0, 330.0, 460.0, 0.1, 9.0)
    m = measure(out, ROD, PIPE, ALIGNMENT, (320.0, 240.0), 500.0)
    assert not m.valid and "out of view" in m.reason
    assert np.all(m.E == 0.0)
