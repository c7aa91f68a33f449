"""The robot cell: models, camera mount, IK, rendered measurements, the closed loop."""

import csv
import json
import os

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from conftest import ROOT, build_station_alone, home, pose_cell, scenario_path
from partial_servo.cell.crossing_points import ALIGNMENT, INSERTION, measure
from partial_servo.cell.model import (
    MODELS_PACKAGE,
    configure_package_map,
    pipe_rotation_W,
    principal_point,
)
from partial_servo.cell.outcome import SETTLED, insertion_goal_W
from partial_servo.cli import main
from partial_servo.maths.frames import camera_pose_in_world, points_in_camera_frame
from partial_servo.pipeline import run
from partial_servo.report.outputs import summarise, trajectory_columns
from partial_servo.scenario import load_scenario, variant

SCENARIO = load_scenario(scenario_path("rod_insertion.yaml"))
TASK = SCENARIO.task
HOME = home(SCENARIO)
ARM_URL = "package://partial_servo_models/arm6.urdf"


@pytest.fixture(scope="module")
def cell():
    return build_station_alone(SCENARIO)


def set_state(cell, q_arm, theta):
    built, diagram, context, kinematics, params = cell
    return pose_cell(built, context, q_arm, theta)


def test_the_models_load_without_the_drake_models_package(tmp_path):
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    package_map = parser.package_map()
    configure_package_map(package_map)
    assert not package_map.Contains("drake_models")
    assert package_map.Contains(MODELS_PACKAGE)
    assert parser.AddModelsFromUrl(ARM_URL)
    # A stray reference to drake_models fails at once (no download).
    stray = tmp_path / "stray.sdf"
    stray.write_text(
        '<?xml version="1.0"?><sdf version="1.7"><model name="stray"><include>'
        "<uri>package://drake_models/iiwa_description/sdf/iiwa14_no_collision.sdf</uri>"
        "</include></model></sdf>"
    )
    with pytest.raises(Exception, match="drake_models"):
        parser.AddModels(str(stray))
    with pytest.raises(Exception, match="drake_models"):
        parser.AddModelsFromUrl("package://drake_models/iiwa_description/sdf/iiwa14_no_collision.sdf")
    # And no model or source file names a drake_models URL.
    mentions = []
    for top in ("models", os.path.join("src", "partial_servo")):
        for folder, _, names in os.walk(os.path.join(ROOT, top)):
            for name in names:
                path = os.path.join(folder, name)
                with open(path, "rb") as stream:
                    if b"package://drake_models" in stream.read():
                        mentions.append(os.path.relpath(path, ROOT))
    assert not mentions


def test_the_arm_has_six_joints(cell):
    built = cell[0]
    assert built.plant.num_positions(built.arm) == 6
    assert built.plant.num_actuated_dofs() == 7  # six arm joints and the table
    assert [joint.name() for joint in built.models.joints] == [f"joint{i}" for i in range(1, 7)]


@pytest.mark.parametrize("theta", [0.0, 0.9, -2.3])
def test_the_camera_on_the_turntable_has_the_pose_of_eq_11(cell, theta):
    built, _, _, _, params = cell
    plant_context = set_state(cell, HOME, theta)
    X_WC = built.plant.EvalBodyPoseInWorld(plant_context, built.camera_body)
    np.testing.assert_allclose(
        X_WC.GetAsMatrix34().reshape(-1),
        camera_pose_in_world(theta, params.r, params.axis_offset, params.p_WT),
        atol=1e-12,
    )


@pytest.mark.parametrize("theta", [0.0, -2.3])
def test_the_camera_renders_a_copy_of_the_cell_posed_from_the_plant(cell, theta):
    # The renderer is on the camera's own scene graph (not re-posed at every plant step); the
    # copy's bodies sit where the plant's are: the sensor's frame, the rod (its render label).
    built, _, context, _, _ = cell
    assert not built.scene_graph.HasRenderer("vtk") and built.render_scene_graph.HasRenderer("vtk")
    plant_context = set_state(cell, HOME + 0.1, theta)
    render_scene_graph = built.render_scene_graph
    query = render_scene_graph.get_query_output_port().Eval(render_scene_graph.GetMyContextFromRoot(context))
    render_plant = built.render_plant
    for body in (built.camera_body, built.rod_body):
        copy = render_plant.get_body(body.index())
        assert copy.name() == body.name()
        X_WF = query.GetPoseInWorld(render_plant.GetBodyFrameIdOrThrow(copy.index()))
        X_WB = built.plant.EvalBodyPoseInWorld(plant_context, body)
        np.testing.assert_allclose(X_WF.GetAsMatrix4(), X_WB.GetAsMatrix4(), atol=1e-12)


def test_task_jacobian_matches_finite_differences_and_ik_reaches_targets(cell):
    kinematics = cell[3]
    q = HOME + 0.05
    J = kinematics.task_jacobian(q)
    h = 1e-6
    fd = np.stack([(kinematics.task(q + h * e) - kinematics.task(q - h * e)) / (2 * h) for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(J, fd, atol=1e-7)
    goal = TASK.goal_pose()
    for target in (goal + [0.02, 0.06, -0.02, 0.1, 0.1], goal + [0.0, 0.0, 0.0, 0.0, 0.0]):
        result = kinematics.solve(HOME, target, max_iterations=200)
        assert result.success
        np.testing.assert_allclose(kinematics.task(result.q), target, atol=1e-6)
    unreachable = kinematics.solve(HOME, goal + [0.0, 1.5, 0.0, 0.0, 0.0], max_iterations=100)
    assert not unreachable.success and unreachable.reason
    np.testing.assert_array_equal(unreachable.q, HOME)


def analytic_uv(X_WC, p_W, params):
    p = points_in_camera_frame(np.array([p_W]), X_WC.GetAsMatrix34().reshape(-1))[0]
    cx, cy = principal_point(params)
    return np.array([params.f * p[0] / p[2] + cx, params.f * p[1] / p[2] + cy])


# Poses and camera angles at which neither rod leans towards or away from the camera by more
# than a degree (the one direction a single image cannot see; see crossing_points).
POSES = [
    (-0.4636, [0.0, 0.06, 0.0, 0.0, 0.0]),
    (-0.4636, [0.015, 0.05, 0.0075, 0.3 * 0.8944, 0.3 * -0.4472]),
    (2.6779, [-0.01, 0.07, -0.005, -0.2 * 0.8944, -0.2 * -0.4472]),
]


@pytest.mark.parametrize("theta, P", POSES)
def test_rendered_measurements_agree_with_the_analytic_projection(cell, theta, P):
    built, diagram, context, kinematics, params = cell
    result = kinematics.solve(HOME, TASK.goal_pose() + np.array(P), max_iterations=200)
    assert result.success
    plant_context = set_state(cell, result.q, theta)
    labels = built.sensor.label_image_output_port().Eval(built.sensor.GetMyContextFromRoot(context)).data[:, :, 0]
    m = measure(labels, built.rod_label(), built.pipe_label(), ALIGNMENT, principal_point(params), params.f)
    assert m.valid
    X_WC = built.plant.EvalBodyPoseInWorld(plant_context, built.camera_body)
    tip_W, axis_W = kinematics.tip_and_axis_W(result.q)
    top_W = np.array(params.p_WT)
    cy = principal_point(params)[1]
    np.testing.assert_allclose(m.rod.lower_end(params.f, cy), analytic_uv(X_WC, tip_W, params), atol=1.0)
    np.testing.assert_allclose(m.pipe.upper_end(params.f, cy), analytic_uv(X_WC, top_W, params), atol=1.0)
    # Slopes du/dv of both rods' images against their projected axes.
    for segment, a, b in (
        (m.rod, tip_W, tip_W - 0.05 * axis_W),
        (m.pipe, top_W, top_W - 0.05 * pipe_rotation_W(params.alpha_d, params.beta_d).matrix()[:, 2]),
    ):
        ua, ub = analytic_uv(X_WC, a, params), analytic_uv(X_WC, b, params)
        assert segment.slope == pytest.approx((ub[0] - ua[0]) / (ub[1] - ua[1]), abs=0.01)


@pytest.fixture(scope="module")
def insertion():
    return run(SCENARIO, progress=False)


def test_the_default_insertion_succeeds(insertion):
    record = insertion
    s = record.summary
    assert record.converged and s["inserted"]
    assert s["insertion_depth_mm"] >= 1000 * TASK.insertion_depth
    assert s["final_angle_error_deg"] < 1.0
    assert 0.0 < s["max_axis_offset_mm"] < s["clearance_mm"]
    # The true rod never leaves the bore while inside (checked on every recorded step).
    inside = record.extra["depth"] > 0
    assert np.all(record.extra["axis_offset"][inside] < TASK.clearance)
    assert s["renders"] == record.step.size  # one render per look-and-move step
    assert s["ik_failures"] == 0 and np.all(np.isfinite(record.image_error))
    # The plant settles between images: every joint within SETTLED of its command at every image.
    assert s["max_settling_error_rad"] < SETTLED and s["unsettled_images"] == 0
    # The baseline of diagrams/rod_insertion.yaml (contact physics, gravity, the camera's sweep;
    # the plant's 20 ms step; the colour image measured, without noise, rendered in the rod's and
    # the pipe's window: the whole image gave angle 0.0141 deg, the same steps, offset and depth to
    # 1e-3; each run renders with an engine registered afresh, Cell.fresh_renderer: the first
    # clone of the model's engine gave angle 0.0200 deg, the rest the same to 1e-3). The label
    # image's is test_the_label_image_baseline_is_unchanged's.
    assert record.steps == 46 and record.step.size == 47 and s["insertion_step"] == 37
    assert s["final_angle_error_deg"] == pytest.approx(0.0137, abs=1e-3)
    assert s["max_axis_offset_mm"] == pytest.approx(0.2005, abs=1e-3)
    assert s["insertion_depth_mm"] == pytest.approx(24.5830, abs=1e-3)


def test_the_label_image_baseline_is_unchanged():
    # camera.cell_image: label, the measurement before the colour image's (the plant's 20 ms
    # step; with 2 ms: the same 58 steps and switch at 49, angle 0.1227 deg, offset 0.3227 mm,
    # depth 24.3675 mm, docs/ROBOT_CELL.md).
    record = run(variant(SCENARIO, {"camera.cell_image": "label"}), progress=False)
    s = record.summary
    assert s["inserted"] and record.steps == 58 and s["insertion_step"] == 49
    assert s["final_angle_error_deg"] == pytest.approx(0.0366, abs=1e-3)
    assert s["max_axis_offset_mm"] == pytest.approx(0.4429, abs=1e-3)
    assert s["insertion_depth_mm"] == pytest.approx(24.3391, abs=1e-3)


def test_the_final_position_error_is_from_the_insertion_goal(insertion):
    summary = summarise(insertion)
    tip_W = insertion.extra["tip_W"][-1]
    assert summary["final_position_error_m"] == pytest.approx(np.linalg.norm(tip_W - insertion_goal_W(TASK)), abs=1e-12)
    # 24.3 mm deep for a goal 20 mm down the axis: the last push's overshoot, not the 24 mm from
    # the pipe's upper end (the kinematic rod task's goal), which is reported apart.
    assert summary["final_position_error_m"] < 0.006
    assert summary["final_pipe_top_distance_m"] == pytest.approx(insertion.errors()["position"][-1], abs=1e-9)
    assert summary["final_pipe_top_distance_m"] > TASK.insertion_depth


def test_stage_switch_happens_once_with_a_jump_in_iy(insertion):
    record = insertion
    stage = record.extra["stage"]
    start = record.summary["insertion_step"]
    assert np.all(stage[:start] == ALIGNMENT) and np.all(stage[start:] == INSERTION)
    assert record.image_error[start, 1] - record.image_error[start - 1, 1] > 10.0
    # Before the switch the last images were aligned; after it iy stays near one line spacing.
    assert abs(record.image_error[start - 1, 0]) < TASK.alignment.px
    assert np.all(np.abs(record.image_error[-3:, 1] - TASK.line_spacing) < 1.0)


def test_fig11_marks_the_insertions_iy_of_one_line_spacing_as_its_goal(insertion):
    from partial_servo.report.cell_figures import plot_image_errors

    fig = plot_image_errors(insertion)
    iy = fig.axes[TASK.maths.error_labels.index("iy")]
    (goal,) = [c for c in iy.collections if "line spacing" in c.get_label()]
    (segment,) = goal.get_segments()
    np.testing.assert_allclose(segment, [[insertion.summary["insertion_step"], 20.0], [insertion.step[-1], 20.0]])
    assert "20 px" in goal.get_label() and "by design" in goal.get_label()
    assert goal.get_label() in [text.get_text() for text in iy.get_legend().get_texts()]


def test_the_one_writer_writes_the_cells_summary_trajectory_and_figures(insertion, tmp_path):
    from partial_servo.report.outputs import write_run

    summary = write_run(insertion, tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    for key in list(insertion.summary) + [
        "converged",
        "steps",
        "travel",
        "theorem1",
        "scenario",
        "wall_time_s",
        "simulated_time_s",
        "real_time_factor",
        "figure_renders",
    ]:
        assert key in summary
    assert summary["figure_renders"] == 2 and summary["scenario"]["task"]["kind"] == "InsertionCell"
    with open(tmp_path / "trajectory.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert list(rows[0]) == trajectory_columns(SCENARIO, insertion.extra)
    for column in ("table_angle", "stage", "depth_m", "axis_offset_m", "angle_deg"):
        assert column in rows[0]
    assert len(rows) == insertion.step.size
    assert float(rows[-1]["depth_m"]) == pytest.approx(insertion.extra["depth"][-1])
    for name in ("fig9_images", "fig10_trajectory", "fig11_image_errors"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000


def test_a_short_closed_loop_reduces_the_image_error():
    record = run(variant(SCENARIO, {"stop.max_steps": 12}), progress=False)
    E = record.image_error
    assert np.all(record.valid)
    assert np.abs(E[-1, 0]) < 0.7 * np.abs(E[0, 0]) and np.abs(E[-1, 1]) < 0.2 * np.abs(E[0, 1])
    assert np.abs(E[-1, 2]) < 0.7 * np.abs(E[0, 2])


def test_unmeasurable_images_hold_the_arm_and_keep_the_camera_turning():
    # The start is in view, but the crossing lines are 400 px apart: fewer than two cross the
    # rod, nothing is measurable. (A start out of view is refused: tests/test_cell_physics.py.)
    sparse = variant(SCENARIO, {"task.line_spacing": 400, "stop.max_steps": 5})
    record = run(sparse, progress=False)
    assert record.step.size == 6  # max_steps moves, max_steps + 1 images
    assert not np.any(record.valid) and not record.summary["inserted"]
    from partial_servo.report.outputs import summarise

    assert summarise(record)["unmeasurable_steps"] == 6
    q_arm = record.extra["q_arm"]
    np.testing.assert_allclose(q_arm[-1], q_arm[0], atol=1e-4)
    assert np.all(np.diff(record.theta[:, 0]) != 0.0)
    assert np.all(np.isfinite(record.image_error)) and np.all(record.move == 0.0)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["camera.r=0.03"], "inside or against the pipe"),
        (["task.p0=[0.0, 1.5, 0.0, 0.0, 0.0]"], "unreachable"),
        (["task.bore_radius=0.004"], "bore_radius"),
        (["task.insertion_depth=0.5"], "insertion_depth"),
    ],
)
def test_bad_cell_scenarios_give_clear_messages(overrides, message, capsys):
    assert main(["simulate", scenario_path("rod_insertion.yaml")] + sum((["--set", o] for o in overrides), [])) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
