"""The one pipeline: every scenario file builds and runs through pipeline.run, the rows are
logged by Drake's loggers, and the cell's rules are pure functions."""

import glob
import os

import numpy as np
import pytest

from conftest import DIAGRAMS, scenario_path
from partial_servo.cell.crossing_points import ALIGNMENT, INSERTION, AlignmentRun, next_stage, push_along_rod
from partial_servo.pipeline import build, run
from partial_servo.scenario import Alignment, load_scenario


@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(DIAGRAMS, "*.yaml"))), ids=os.path.basename)
def test_every_scenario_runs_a_few_steps_through_the_one_pipeline(path):
    scenario = load_scenario(path, ["stop.max_steps=3"])
    record = run(scenario, stop_at_convergence=False)
    rows = record.step.size
    assert rows == 4  # max_steps moves, max_steps + 1 images
    assert record.pose.shape == (rows, scenario.task.maths.pose_size)
    assert record.theta.shape == (rows, len(scenario.camera_angles))
    assert record.valid.shape == record.theta.shape and record.valid.any(axis=1).sum() >= 2
    np.testing.assert_allclose(record.pose_error[0], scenario.task.p0, atol=1e-6)
    # The rows are consecutive looks: the pose moves by the logged move (exactly for the
    # ideal robot; the cell's arm moves in its believed task frame, turned by the calibration's
    # base-to-table error, and settles to within its servo error).
    step = np.linalg.norm(record.pose[1:] - record.pose[:-1] - record.move[:-1], axis=1)
    assert np.max(step) < (1e-12 if record.built.cell is None else 0.1 * np.max(np.abs(record.move)))
    assert set(record.built.loggers) >= {"image_error", "valid", "move", "camera_step"} - (
        set() if scenario.moving_camera else {"camera_step"}
    )


def test_the_monitor_stops_at_the_first_converged_row_and_the_logs_agree():
    scenario = load_scenario(scenario_path("rod_3d.yaml"))
    record = run(scenario)
    assert record.converged and record.steps == record.step.size - 1 == 26
    done = scenario.task.converged(record.pose, scenario.stop)
    assert done[-1] and not done[:-1].any()
    free = run(scenario, stop_at_convergence=False)
    assert free.step.size == scenario.stop.max_steps + 1 and free.steps == 26


def test_build_refuses_meshcat_for_a_kinematic_task():
    with pytest.raises(ValueError, match=r"only a task that draws in Meshcat can \(!InsertionCell\)"):
        build(load_scenario(scenario_path("rod_3d.yaml")), meshcat=object())


ALIGN = Alignment(px=1.5, slope=0.01, steps=3, span=0.3)


def test_the_stage_switch_needs_consecutive_aligned_views_spanning_the_angle():
    close, far = np.array([0.5, -0.5, 0.001]), np.array([3.0, 0.0, 0.0])
    run_ = AlignmentRun()
    for theta in (0.0, 0.2):
        run_ = next_stage(run_, close, True, theta, ALIGN)
    assert run_ == AlignmentRun(ALIGNMENT, 2, 0.0, 0.2)
    # A far image breaks the run; an unmeasurable one neither breaks nor extends it.
    assert next_stage(run_, far, True, 0.4, ALIGN).count == 0
    assert next_stage(run_, far, False, 0.4, ALIGN) == run_
    # Three aligned views within 0.2 rad are not enough; a third at 0.4 spans 0.4 >= 0.3.
    assert next_stage(run_, close, True, 0.1, ALIGN).stage == ALIGNMENT
    switched = next_stage(run_, close, True, 0.4, ALIGN)
    assert switched.stage == INSERTION and (switched.theta_low, switched.theta_high) == (0.0, 0.4)
    # The insertion stage is final.
    assert next_stage(switched, far, True, 1.0, ALIGN) is switched


def test_push_along_rod_moves_the_vertical_step_along_the_rods_axis():
    move = np.array([0.001, -0.004, 0.002, 0.01, -0.02])
    pushed = push_along_rod(move, (0.2, -0.1))
    np.testing.assert_allclose(pushed, [0.001 - 0.0008, -0.004, 0.002 + 0.0004, 0.01, -0.02])
    # The added part is parallel to the rod's direction (alpha, 1, beta).
    added = pushed[:3] - move[:3] + np.array([0.0, move[1], 0.0])
    np.testing.assert_allclose(np.cross(added, [0.2, 1.0, -0.1]), 0.0, atol=1e-15)
    np.testing.assert_array_equal(move, [0.001, -0.004, 0.002, 0.01, -0.02])  # not modified


def test_a_run_that_stops_early_ends_its_progress_bar_at_100_percent(capsys):
    record = run(load_scenario(scenario_path("rod_3d.yaml")), progress=True)
    err = capsys.readouterr().err
    assert record.steps == 26 and "100%" in err and "26/26" in err


def test_log_lines_go_through_the_progress_bar(monkeypatch):
    import contextlib

    import partial_servo.pipeline as pipeline

    entered = []

    @contextlib.contextmanager
    def spy():
        entered.append(True)
        yield

    monkeypatch.setattr(pipeline, "logging_redirect_tqdm", spy)
    run(load_scenario(scenario_path("point_2d.yaml")), progress=True)
    assert entered == [True]
    run(load_scenario(scenario_path("point_2d.yaml")), progress=False)
    assert entered == [True]
