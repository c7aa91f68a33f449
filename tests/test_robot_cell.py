"""The robot cell: models, camera mount, IK, rendered measurements, the closed loop."""

import numpy as np
import pytest
from dataclasses import replace
from pydrake.systems.framework import DiagramBuilder

from conftest import scenario_path
from partial_servo.arm_kinematics import ArmKinematics
from partial_servo.cell_diagram import NOMINAL_ARM, cell_parameters, run_insertion
from partial_servo.cli import main
from partial_servo.crossing_points import ALIGNMENT, measure
from partial_servo.frames import camera_pose_in_world, points_in_camera_frame
from partial_servo.robot_cell import build_cell, principal_point, pipe_rotation_W
from partial_servo.scenario import ScenarioError, load_scenario

SCENARIO = load_scenario(scenario_path("rod_insertion.yaml"))


@pytest.fixture(scope="module")
def cell():
    builder = DiagramBuilder()
    params = cell_parameters(SCENARIO)
    built = build_cell(builder, params)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    kinematics = ArmKinematics(built.plant, built.arm, params.p_WT)
    return built, diagram, context, kinematics, params


def set_state(cell, q_arm, theta):
    built, diagram, context, kinematics, params = cell
    plant_context = built.plant.GetMyMutableContextFromRoot(context)
    q = built.plant.GetPositions(plant_context)
    q[:6] = q_arm
    q[6] = theta
    built.plant.SetPositions(plant_context, q)
    return plant_context


def test_no_drake_models_package_and_the_arm_has_six_joints(cell):
    built = cell[0]
    assert built.plant.num_positions(built.arm) == 6
    assert built.plant.num_actuated_dofs() == 7  # six arm joints and the table


@pytest.mark.parametrize("theta", [0.0, 0.9, -2.3])
def test_the_camera_on_the_turntable_has_the_pose_of_eq_11(cell, theta):
    built, _, _, _, params = cell
    plant_context = set_state(cell, NOMINAL_ARM, theta)
    X_WC = built.plant.EvalBodyPoseInWorld(plant_context, built.camera_body)
    np.testing.assert_allclose(X_WC.GetAsMatrix34().reshape(-1),
                               camera_pose_in_world(theta, params.r, params.axis_offset, params.p_WT), atol=1e-12)


def test_task_jacobian_matches_finite_differences_and_ik_reaches_targets(cell):
    kinematics = cell[3]
    q = NOMINAL_ARM + 0.05
    J = kinematics.task_jacobian(q)
    h = 1e-6
    fd = np.stack([(kinematics.task(q + h * e) - kinematics.task(q - h * e)) / (2 * h) for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(J, fd, atol=1e-7)
    goal = np.array([0.0, 0.0, 0.0, SCENARIO.alpha_d, SCENARIO.beta_d])
    for target in (goal + [0.02, 0.06, -0.02, 0.1, 0.1], goal + [0.0, 0.0, 0.0, 0.0, 0.0]):
        result = kinematics.solve(NOMINAL_ARM, target, max_iterations=200)
        assert result.success
        np.testing.assert_allclose(kinematics.task(result.q), target, atol=1e-6)
    unreachable = kinematics.solve(NOMINAL_ARM, goal + [0.0, 1.5, 0.0, 0.0, 0.0], max_iterations=100)
    assert not unreachable.success and unreachable.reason
    np.testing.assert_array_equal(unreachable.q, NOMINAL_ARM)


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
    goal = np.array([0.0, 0.0, 0.0, SCENARIO.alpha_d, SCENARIO.beta_d])
    result = kinematics.solve(NOMINAL_ARM, goal + np.array(P), max_iterations=200)
    assert result.success
    plant_context = set_state(cell, result.q, theta)
    labels = built.sensor.label_image_output_port().Eval(built.sensor.GetMyContextFromRoot(context)).data[:, :, 0]
    m = measure(labels, built.rod_label(), built.pipe_label(), ALIGNMENT, principal_point(params), params.f)
    assert m.valid
    X_WC = built.plant.EvalBodyPoseInWorld(plant_context, built.camera_body)
    tip_W, axis_W = kinematics.tip_and_axis_W(result.q)
    top_W = np.array(params.p_WT)
    np.testing.assert_allclose(m.rod.lower_end(params.f, principal_point(params)[1]), analytic_uv(X_WC, tip_W, params), atol=1.0)
    np.testing.assert_allclose(m.pipe.upper_end(params.f, principal_point(params)[1]), analytic_uv(X_WC, top_W, params), atol=1.0)
    # Slopes du/dv of both rods' images against their projected axes.
    for segment, a, b in ((m.rod, tip_W, tip_W - 0.05 * axis_W),
                          (m.pipe, top_W, top_W - 0.05 * pipe_rotation_W(params.alpha_d, params.beta_d).matrix()[:, 2])):
        ua, ub = analytic_uv(X_WC, a, params), analytic_uv(X_WC, b, params)
        assert segment.slope == pytest.approx((ub[0] - ua[0]) / (ub[1] - ua[1]), abs=0.01)


@pytest.fixture(scope="module")
def insertion():
    return run_insertion(SCENARIO, progress=False)


def test_the_default_insertion_succeeds(insertion):
    record, _ = insertion
    s = record.summary
    assert s["inserted"] and s["converged"]
    assert s["insertion_depth_mm"] >= 1000 * SCENARIO.insertion_depth
    assert s["final_angle_error_deg"] < 1.0
    assert 0.0 < s["max_axis_offset_mm"] < s["clearance_mm"]
    # The true rod never leaves the bore while inside (checked on every recorded step).
    inside = record.depth > 0
    assert np.all(record.axis_offset[inside] < SCENARIO.bore_radius - 0.005)
    assert s["renders"] == record.step.size  # one render per look-and-move step
    assert s["ik_failures"] == 0 and np.all(np.isfinite(record.image_error))
    assert s["max_settling_error_rad"] < 0.01  # the plant settles between images


def test_stage_switch_happens_once_with_a_jump_in_iy(insertion):
    record, _ = insertion
    start = record.summary["insertion_step"]
    assert np.all(record.stage[:start] == 0) and np.all(record.stage[start:] == 1)
    assert record.image_error[start, 1] - record.image_error[start - 1, 1] > 10.0
    # Before the switch the last images were aligned; after it iy stays near one line spacing.
    assert abs(record.image_error[start - 1, 0]) < SCENARIO.aligned_px
    assert np.all(np.abs(record.image_error[-3:, 1] - SCENARIO.line_spacing) < 1.0)


def test_a_short_closed_loop_reduces_the_image_error():
    record, _ = run_insertion(replace(SCENARIO, max_steps=12), progress=False)
    E = record.image_error
    assert np.all(record.valid)
    assert np.abs(E[-1, 0]) < 0.7 * np.abs(E[0, 0]) and np.abs(E[-1, 1]) < 0.2 * np.abs(E[0, 1])
    assert np.abs(E[-1, 2]) < 0.7 * np.abs(E[0, 2])


def test_unmeasurable_images_hold_the_arm_and_keep_the_camera_turning():
    # The rod starts high above the pipe, out of view: nothing is measurable.
    high = replace(SCENARIO, p0=[0.0, 0.25, 0.0, 0.0, 0.0], max_steps=5)
    record, _ = run_insertion(high, progress=False)
    assert record.summary["unmeasurable_steps"] == 5
    np.testing.assert_allclose(record.q_arm[-1], record.q_arm[0], atol=1e-4)
    assert np.all(np.diff(record.theta) != 0.0)
    assert np.all(np.isfinite(record.image_error)) and np.all(record.move == 0.0)


@pytest.mark.parametrize("overrides, message", [
    (["r=0.03"], "inside or against the pipe"),
    (["p0=[0.0, 1.5, 0.0, 0.0, 0.0]"], "unreachable"),
    (["bore_radius=0.004"], "bore_radius"),
    (["insertion_depth=0.5"], "insertion_depth"),
])
def test_bad_cell_scenarios_give_clear_messages(overrides, message, capsys):
    assert main(["simulate", scenario_path("rod_insertion.yaml")] + sum((["--set", o] for o in overrides), [])) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
