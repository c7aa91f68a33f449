"""A user's failure paths in the model and the figures: scenarios that cannot converge by
construction are warned about (Theorem 1), occluded views are not drawn as measured, and the
figures explain what they show (legends, units, marks of non-converged runs)."""

import logging
import math
import types

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from conftest import scenario_path  # noqa: E402
from partial_servo.pipeline import run  # noqa: E402
from partial_servo.report.cell_figures import plot_views  # noqa: E402
from partial_servo.report.plotting import plot_image_error, plot_rows, plot_subtask_errors, plot_sweep  # noqa: E402
from partial_servo.scenario import load_scenario  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _load_stereo(caplog, overrides):
    with caplog.at_level(logging.WARNING):
        return load_scenario(scenario_path("stereo_occluded.yaml"), overrides)


@pytest.mark.parametrize("pattern", ["[[1,0]]", "[[0,0]]", "[[0,1],[0,0]]"])
def test_a_stereo_pattern_that_never_spans_the_pose_space_is_warned_about(caplog, pattern):
    _load_stereo(caplog, [f"task.occlusion.pattern={pattern}"])
    assert "Theorem 1" in caplog.text and "cannot converge" in caplog.text
    assert "task.occlusion.pattern" in caplog.text


@pytest.mark.parametrize("angles", [[0.3, 0.3], [0.3, 0.3 + math.pi], [0.7]])
def test_stereo_cameras_that_see_the_same_rows_are_warned_about(caplog, angles):
    _load_stereo(caplog, [f"task.camera_angles=[{', '.join(repr(a) for a in angles)}]"])
    assert "Theorem 1" in caplog.text and "cannot converge" in caplog.text
    assert "task.camera_angles" in caplog.text
    assert "rank 3 < 5" in caplog.text


@pytest.mark.parametrize(
    "overrides", [[], ["task.occlusion.pattern=[[1,0],[0,1]]"], ["task.occlusion.pattern=[[1,1]]"]]
)
def test_a_stereo_pair_that_spans_the_pose_space_is_not_warned_about(caplog, overrides):
    _load_stereo(caplog, overrides)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def _stereo_record():
    scenario = load_scenario(
        scenario_path("stereo_occluded.yaml"), ["task.occlusion.pattern=[[1,0],[1,1],[0,1]]", "stop.max_steps=9"]
    )
    return run(scenario)


def test_image_error_leaves_the_occluded_cameras_points_out():
    record = _stereo_record()
    valid = record.valid.reshape(record.step.size, -1)
    assert not np.all(valid)
    fig = plot_image_error(record)
    error_size = record.scenario.task.maths.error_size
    for column, axis in enumerate(fig.axes):
        camera = column // error_size
        y = np.asarray(axis.lines[0].get_ydata(), dtype=float)
        assert y.size == record.step.size
        assert np.all(np.isnan(y[~valid[:, camera]]))
        np.testing.assert_allclose(y[valid[:, camera]], record.image_error[valid[:, camera], column])
    # The occluded steps are marked and named.
    labels = [text.get_text() for text in fig.axes[0].get_legend().get_texts()]
    assert any("occluded" in label for label in labels)


def _point_records(lams=(0.5, 0.2)):
    return [
        run(load_scenario(scenario_path("point_2d.yaml"), [f"controller.lam={lam}", "stop.max_steps=15"]))
        for lam in lams
    ]


def test_fig5_has_a_legend():
    fig = plot_rows(_point_records(), lambda r: f"lam = {r.scenario.controller.lam:g}")
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert legends
    labels = [text.get_text() for legend in legends for text in legend.get_texts()]
    assert any("goal" in label for label in labels) and any("start" in label for label in labels)


def test_fig4_marks_non_converged_runs_in_both_panels():
    values = [0.1, 0.2, 0.3, 0.4]
    converged = [True, False, True, False]
    fig = plot_sweep("controller.lam", values, [30, 50, 20, 50], [1.0, 2.0, 1.5, 3.0], converged, 50)
    ax_travel, ax_steps = fig.axes
    for ax in (ax_travel, ax_steps):
        marks = [line for line in ax.lines if line.get_marker() == "x"]
        assert len(marks) == 1
        np.testing.assert_allclose(marks[0].get_xdata(), [0.2, 0.4])
        assert ax.get_legend() is not None
    travel_marks = [line for line in ax_travel.lines if line.get_marker() == "x"][0]
    np.testing.assert_allclose(travel_marks.get_ydata(), [2.0, 3.0])


def test_subtask_errors_put_metres_and_slopes_on_two_axes():
    record = run(load_scenario(scenario_path("rod_3d.yaml"), ["stop.max_steps=8"]))
    fig = plot_subtask_errors(record)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert len(fig.axes) == 2 and labels[0] != labels[1]
    assert any("[m]" in label for label in labels)
    assert any("slope" in label and "[m]" not in label for label in labels)
    for ax in fig.axes:
        assert ax.get_yscale() == "log"


def test_fig9_with_an_unmeasurable_view_has_pixel_axes_and_no_empty_legend():
    scenario = load_scenario(scenario_path("rod_insertion.yaml"))
    task = scenario.task
    nothing = types.SimpleNamespace(rod=None, pipe=None, valid=False, E=np.zeros(3), goal=None, moving=None)
    image = np.zeros((task.height, task.width, 3), dtype=np.uint8)
    fig = plot_views([(0, image, nothing, 0)], scenario)
    ax = fig.axes[0]
    assert ax.get_legend() is None
    assert ax.get_xlabel() == "u [px]" and ax.get_ylabel() == "v [px]"


def test_fig9_says_that_the_insertions_iy_of_20_px_is_its_goal():
    scenario = load_scenario(scenario_path("rod_insertion.yaml"))
    task = scenario.task
    seen = types.SimpleNamespace(
        rod=None, pipe=None, valid=True, E=np.array([0.09, 20.0, -0.001]), goal=(320.0, 250.0), moving=(320.0, 230.0)
    )
    image = np.zeros((task.height, task.width, 3), dtype=np.uint8)
    fig = plot_views([(0, image, seen, 0), (58, image, seen, 1)], scenario)
    alignment, insertion = (ax.get_title() for ax in fig.axes)
    assert "E = [0.09, 20.0, -0.001]" in insertion
    assert "iy stays one line spacing (20 px) by design" in insertion and "line spacing" not in alignment


def test_region_explains_where_the_analysis_is_undefined():
    from partial_servo.report.analysis_figures import plot_region

    grid = np.linspace(-1.0, 1.0, 5)
    values = np.ones((5, 5))
    values[0] = np.nan  # behind the camera
    values[3, 2] = np.nan  # on w_J = 0
    region = {
        "theta": 0.0,
        "xz_height_Y": 0.1,
        "xz_tilt": [0.0, 2.0],
        "arrays": {
            "X": grid,
            "Z": grid,
            "xz": values,
            "w_H": np.add.outer(grid, 0.5 * np.ones(5)),
            "w_J": np.add.outer(grid, 0.3 * np.ones(5)),
            "heights": grid,
            "tilts": grid,
            "yt": values,
            "yt_w_J": np.add.outer(grid, 0.3 * np.ones(5)),
        },
    }
    fig = plot_region(region, 0.35)
    for ax in fig.axes:
        assert ax.get_facecolor()[:3] != (1.0, 1.0, 1.0)
        labels = " ".join(text.get_text() for text in ax.get_legend().get_texts())
        assert "undefined" in labels and "w_J = 0" in labels


def test_the_point_tasks_messages_do_not_mention_the_rod():
    from partial_servo.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError) as info:
        load_scenario(scenario_path("point_2d.yaml"), ["task.p0=[0, -25]"])
    assert "rod" not in str(info.value) and "the point is behind the camera" in str(info.value)
    with pytest.raises(ScenarioError, match="a rod is horizontal"):
        load_scenario(scenario_path("rod_3d.yaml"), ["camera.measurement=perspective", "task.p0=[0, 0, -0.5, 0, 0]"])


def test_the_cycle_studys_static_camera_is_not_warned_about(caplog):
    from partial_servo.analysis.cycle import policy_angles
    from partial_servo.scenario import load_scenario

    rod = load_scenario(scenario_path("rod_3d.yaml"))
    with caplog.at_level(logging.WARNING):
        angles = policy_angles(rod, 0.3, 5, "static")
    assert len(angles) == 5 and "cannot converge" not in caplog.text
    with caplog.at_level(logging.WARNING):
        load_scenario(scenario_path("rod_3d.yaml"), ["policy.name=static"])
    assert "cannot converge" in caplog.text  # a user's static camera still is
