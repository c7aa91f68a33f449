"""Stability analysis: Drake's linearisation against independent computations."""

import json

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.analysis import appendix_a
from partial_servo.analysis.calibration import axis_offset_study, calibration_study, effective_gains
from partial_servo.analysis.cycle import CycleAnalyser, policy_angles
from partial_servo.analysis.linearization import FixedCameraLinearizer, one_period_jacobian
from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.analysis.study import analyse, cycle_policies, parse_pose
from partial_servo.analysis.theorem1 import block_margin, block_margins, spanning_block_length, theorem1_report
from partial_servo.cli import main
from partial_servo.diagrams.kinematic import build_fixed_camera_diagram, build_kinematic_diagram
from partial_servo.maths.jacobians import pinv, weak_jacobian_2d, weak_jacobian_3d
from partial_servo.pipeline import controller_jacobians, run
from partial_servo.scenario import ScenarioError, load_scenario, variant

ROD = load_scenario(scenario_path("rod_3d.yaml"))
POINT = load_scenario(scenario_path("point_2d.yaml"))


@pytest.mark.parametrize("theta", [0.0, 0.4, -1.7, 3.0])
def test_fixed_camera_linearisation_is_I_minus_lam_pinvJ_J(theta):
    for scenario, J in (
        (ROD, weak_jacobian_3d(theta, ROD.camera.f / ROD.camera.r)),
        (POINT, weak_jacobian_2d(theta, POINT.camera.f / POINT.camera.r)),
    ):
        lam = scenario.controller.lam
        A = FixedCameraLinearizer(scenario).A(theta)
        np.testing.assert_allclose(A, np.eye(J.shape[1]) - lam * pinv(J) @ J, atol=1e-9)
        eig = np.sort(np.real(np.linalg.eigvals(A)))
        m, p = J.shape
        expected = np.sort([1.0 - lam] * m + [1.0] * (p - m))
        np.testing.assert_allclose(eig, expected, atol=1e-9)  # marginal: exactly 1 on the null space


def test_only_the_fixed_camera_diagram_is_a_difference_equation_system():
    assert build_fixed_camera_diagram(ROD, 0.3).diagram.IsDifferenceEquationSystem()[0]
    assert not build_kinematic_diagram(ROD, log=False).diagram.IsDifferenceEquationSystem()[0]


@pytest.mark.parametrize("measurement", ["weak", "perspective"])
def test_linearize_and_autodiff_routes_agree_and_match_finite_differences(measurement):
    scenario = variant(ROD, {"camera.measurement": measurement})
    linearizer = FixedCameraLinearizer(scenario)
    P = np.array([0.02, 0.01, -0.03, 0.1, 0.05])
    A = linearizer.A(0.3, P)
    np.testing.assert_allclose(A, linearizer.A_autodiff(0.3, P), atol=1e-12)
    # Oracle: finite differences of one step of the plain numpy loop (static camera, one step).
    fixed = variant(scenario, {"policy.name": "static", "camera.theta0": 0.3})

    def step(x):
        return run_batch(fixed, p0=x[None], steps=1).final_pose[0]

    h = 1e-7
    fd = np.stack([(step(P + h * e) - step(P - h * e)) / (2 * h) for e in np.eye(5)], axis=1)
    np.testing.assert_allclose(A, fd, atol=1e-6)


def test_whole_diagram_one_period_map_contains_the_fixed_camera_map():
    built = build_kinematic_diagram(variant(ROD, {"camera.theta0": 0.7, "task.p0": [0.0] * 5}), log=False)
    jacobian, _, blocks = one_period_jacobian(built.diagram, built.diagram.CreateDefaultContext())
    robot = dict(blocks)["robot"]
    np.testing.assert_allclose(jacobian[robot, robot], FixedCameraLinearizer(ROD).A(0.7), atol=1e-12)
    camera = dict(blocks)["camera"]
    # The camera step is piecewise constant in the state: the turntable's row is the identity.
    np.testing.assert_allclose(jacobian[camera, camera], [[1.0]])


def test_perspective_loop_eigenvalues_are_one_minus_lam_eig_Jpers_pinvJweak():
    scenario = variant(ROD, {"camera.measurement": "perspective"})
    for P in (np.zeros(5), np.array([0.05, 0.08, -0.04, 0.3, -0.2])):
        theta = 0.5
        A = FixedCameraLinearizer(scenario).A(theta, P)
        _, mu = appendix_a.pers_times_pinv_weak(scenario, P, theta)
        expected = np.sort(np.concatenate([1.0 - scenario.controller.lam * np.real(mu), [1.0, 1.0]]))
        np.testing.assert_allclose(np.sort(np.real(np.linalg.eigvals(A))), expected, atol=1e-9)


def test_appendix_a_closed_form_against_automatic_differentiation():
    rng = np.random.default_rng(7)
    for _ in range(25):
        P = rng.uniform(-1, 1, 5) * [0.15, 0.15, 0.15, 0.8, 0.8]
        theta = rng.uniform(-np.pi, np.pi)
        J_ad = appendix_a.measurement_jacobian(ROD, P, theta, "perspective")
        np.testing.assert_allclose(
            appendix_a.perspective_jacobian_closed_form(ROD, P, theta), J_ad, rtol=1e-9, atol=1e-9
        )
        M, mu = appendix_a.pers_times_pinv_weak(ROD, P, theta)
        w_H, w_J = appendix_a.depths(ROD, P, theta)
        # Lower-triangular with a11 = a22 = r / w_H, a33 = w_H / w_J: a12 = 0, not the paper's.
        np.testing.assert_allclose(M[0, 1:], 0.0, atol=1e-9)
        np.testing.assert_allclose(M[1, 2], 0.0, atol=1e-9)
        r = ROD.camera.r
        np.testing.assert_allclose(np.diag(M), [r / w_H, r / w_H, w_H / w_J], rtol=1e-9)
        np.testing.assert_allclose(
            np.sort(np.real(mu)), np.sort(appendix_a.predicted_eigenvalues(ROD, P, theta)), rtol=1e-9
        )


def test_seed_printed_a22_disagrees_when_the_rod_is_raised():
    P = np.array([0.0, 0.1, 0.0, 0.0, 0.0])
    M, _ = appendix_a.pers_times_pinv_weak(ROD, P, 0.0)
    w_H, _ = appendix_a.depths(ROD, P, 0.0)
    seed_a22 = ROD.camera.r / w_H * (1.0 - 0.1 / w_H)
    assert M[1, 1] == pytest.approx(ROD.camera.r / w_H)
    assert abs(M[1, 1] - seed_a22) > 0.2


def test_w_H_greater_than_Y_is_not_needed():
    """A raised rod with Y > w_H still has positive eigenvalues (the paper says it must not)."""
    P = np.array([0.0, 0.5, 0.0, 0.0, 0.0])  # Y = 0.5 > w_H = 0.35
    _, mu = appendix_a.pers_times_pinv_weak(ROD, P, 0.0)
    assert np.all(np.real(mu) > 0)


def test_a_pose_behind_the_camera_is_a_clear_error():
    with pytest.raises(appendix_a.AppendixAError, match="w_H <= 0"):
        appendix_a.measurement_jacobian(ROD, np.array([0.0, 0.0, -0.5, 0.0, 0.0]), 0.0, "perspective")


def test_cycle_product_predicts_the_simulated_pose():
    """Under weak perspective the pose after N steps is exactly prod A(theta_j) p0."""
    steps = 30
    lam = ROD.controller.lam
    thetas = policy_angles(ROD, lam, steps, scale=1.0)
    assert thetas.shape == (steps,)
    product = CycleAnalyser(ROD).product(thetas, lam)
    simulated = run_batch(ROD, steps=steps).final_pose[0] - ROD.task.goal_pose()
    np.testing.assert_allclose(product @ np.array(ROD.task.p0), simulated, atol=1e-12)


def test_contraction_per_step_by_policy_and_gain():
    analyser = CycleAnalyser(ROD)
    for policy in ("paper", "time_sharing", "fixed_rotation"):
        assert analyser.contraction_per_step(policy_angles(ROD, 0.3, 100, policy), 0.3) < 0.97
    static = policy_angles(ROD, 0.3, 100, "static")
    assert analyser.contraction_per_step(static, 0.3) == pytest.approx(1.0, abs=1e-9)
    assert analyser.contraction_per_step(policy_angles(ROD, 2.1, 100, "time_sharing"), 2.1) > 1.05
    point = CycleAnalyser(POINT)
    assert point.contraction_per_step(policy_angles(POINT, 0.3, 100, "paper"), 0.3) < 0.97


def test_theorem1_margin_of_two_views():
    for delta in (0.2, 0.7, np.pi / 2):
        J = [weak_jacobian_2d(0.0, 40.0), weak_jacobian_2d(delta, 40.0)]
        assert block_margin(J, 2) == pytest.approx(np.sqrt(1 - abs(np.cos(delta))))
        assert block_margin([40 * J[0], J[1]], 2) == pytest.approx(block_margin(J, 2))  # scale-free
    assert spanning_block_length([weak_jacobian_2d(0.0, 40.0)] * 10, 2)[0] is None
    rows = [weak_jacobian_3d(0.1 * j, 1000.0) for j in range(12)]
    assert spanning_block_length(rows, 5)[0] == 2
    # A step with no measurement contributes no rows.
    N, _ = spanning_block_length([np.zeros((0, 2)), weak_jacobian_2d(0.0, 1.0), weak_jacobian_2d(1.0, 1.0)] * 4, 2)
    assert N == 3


def test_theorem1_block_margins_agree_with_the_stacked_bases_definition(rng):
    # The linear-time margins (the projectors' summed least eigenvalue) against the direct
    # definition (the stacked row-space bases' p-th singular value), on random views and gaps.
    jacobians = [
        weak_jacobian_3d(theta, 1000.0) if theta > -2.5 else np.zeros((0, 5)) for theta in rng.uniform(-3.0, 3.0, 40)
    ]
    for N in (2, 3, 5, 8):
        direct = [block_margin(jacobians[i * N : (i + 1) * N], 5) for i in range(len(jacobians) // N)]
        np.testing.assert_allclose(block_margins(jacobians, N, 5), direct, atol=1e-9)


def test_theorem1_of_the_runs_moves():
    record = run(ROD)
    report = theorem1_report(controller_jacobians(record), ROD.task.maths.pose_size)
    assert report["holds"] and report["block_length"] == 2
    assert len(controller_jacobians(record)) == record.steps
    static = run(variant(ROD, {"policy.name": "static", "stop.max_steps": 50}))
    report = theorem1_report(controller_jacobians(static), ROD.task.maths.pose_size)
    assert report["holds"] is False and report["block_length"] is None
    assert report["view_rank"] == 3 and "no block length N up to 25" in report["reason"]


def test_calibration_gain_and_predicted_stable_range():
    scenario = variant(ROD, {"calibration.r_error": 0.5, "calibration.f_error": -0.2})
    gains = effective_gains(scenario, 0.3)
    np.testing.assert_allclose(gains, np.sort([0.3, 0.3 * 1.5 / 0.8, 0.3 * 1.5 / 0.8]), atol=1e-9)
    study = calibration_study(ROD, [1.0, 6.0, 7.0], steps=400)
    assert study["stable_ratio_limit"] == pytest.approx(2 / 0.3)
    for row in study["rows"]:
        assert row["predicted_stable"] == row["decays"]
        assert row["linearised_position_gain"] == pytest.approx(0.3 * row["ratio"], rel=1e-9)


def test_axis_offset_gain_range():
    study = axis_offset_study(ROD, (0.03, 0.0), np.linspace(0, 2 * np.pi, 25))
    low, high = study["predicted_range"]
    assert min(study["position_gain"]) == pytest.approx(low, rel=1e-6)
    assert max(study["position_gain"]) == pytest.approx(high, rel=1e-6)


def test_analyse_writes_the_output_contract(tmp_path):
    out = tmp_path / "a"
    assert (
        main(
            [
                "analyse",
                scenario_path("rod_3d.yaml"),
                "--pose",
                "0.02,0.01,-0.03,0.1,0.05",
                "--theta",
                "0.3",
                "--quick",
                "--compare",
                scenario_path("point_2d.yaml"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    result = json.loads((out / "analysis.json").read_text())
    assert result["theta"] == 0.3 and result["pose"] == [0.02, 0.01, -0.03, 0.1, 0.05]
    for key in ("r", "f", "lam", "alpha_d", "beta_d"):
        assert isinstance(result[key], float)
    assert np.shape(result["J_weak"]) == (3, 5) and np.shape(result["J_pers"]) == (3, 5)
    assert np.shape(result["A"]) == (5, 5) and len(result["eig_A"]) == 5
    assert len(result["eig_Jpers_pinvJweak"]) == 3
    assert result["checks"]["A_linearize_vs_autodiff_max_abs"] < 1e-12
    assert result["compare_cycle"]["task"] == "point_2d"
    assert result["compare_cycle"]["at_scenario"]["paper"] < 1.0
    for name in ("cycle_lambda", "cycle_camera_step", "calibration", "region"):
        assert (out / f"{name}.png").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--pose", "0,0,-0.5,0,0"], "behind the camera"),
        (["--pose", "1,2"], "needs 5"),
        (["--set", "controller.lam=2.5"], "lam must lie in (0, 2)"),
        (["--set", "camera.measurement=fisheye"], "measurement must be one of"),
    ],
)
def test_analyse_bad_input(args, message, capsys, tmp_path):
    assert main(["analyse", scenario_path("rod_3d.yaml"), "--quick", "--out", str(tmp_path)] + args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_analyse_returns_the_result_and_the_region_arrays():
    result, region = analyse(
        ROD, np.array([0.02, 0.01, -0.03, 0.1, 0.05]), 0.3, quick=True, progress=False, compare=POINT
    )
    json.dumps(result)  # plain JSON: the arrays are in ``region`` only
    assert result["task"] == "rod_3d" and result["compare_cycle"]["task"] == "point_2d"
    np.testing.assert_allclose(result["eig_Jpers_pinvJweak"], [0.995694, 1.109598, 1.109598], atol=1e-6)
    assert set(result["cycle"]["at_scenario"]) == {"paper", "time_sharing", "fixed_rotation", "static"}
    assert set(result["compare_cycle"]["at_scenario"]) == {"paper", "fixed_rotation", "static"}
    assert result["region"] == {key: value for key, value in region.items() if key != "arrays"}
    assert region["arrays"]["xz"].shape == (15, 15)
    point, no_region = analyse(POINT, quick=True, progress=False)
    assert no_region is None and "region" not in point and "appendix_a" not in point


def test_analyse_at_the_goal_and_its_cycle_baseline():
    result, _ = analyse(ROD, quick=True, progress=False)
    np.testing.assert_allclose(result["eig_A"], [0.7, 0.7, 0.7, 1.0, 1.0], atol=1e-9)
    assert result["checks"]["A_linearize_vs_autodiff_max_abs"] < 1e-12
    at = result["cycle"]["at_scenario"]
    # lam 0.3, 40 steps near the goal (the baseline of the 100-step study: 0.9382, 0.8673, 0.8367, 1).
    assert at["static"] == pytest.approx(1.0, abs=1e-9)
    assert max(at["paper"], at["time_sharing"], at["fixed_rotation"]) < 0.97


def test_cycle_contraction_baseline_at_lam_0_3():
    analyser = CycleAnalyser(ROD)
    expected = {"paper": 0.9273, "time_sharing": 0.8673, "fixed_rotation": 0.8367, "static": 1.0}
    for policy in cycle_policies(ROD.task):
        # The paper's endpoint rule: from step 79 on its subtask's error is at round-off (1e-14 m
        # beside a slope error of 1e-7), and round-off picks the direction (MATHEMATICS.md); its
        # baseline is taken over the 78 steps before that.
        steps = 78 if policy == "paper" else 100
        value = analyser.contraction_per_step(policy_angles(ROD, 0.3, steps, policy), 0.3)
        assert value == pytest.approx(expected[policy], abs=5e-5), policy
    assert 0.93 < analyser.contraction_per_step(policy_angles(ROD, 0.3, 100, "paper"), 0.3) < 0.95


def test_parse_pose_uses_the_tasks_pose_size():
    np.testing.assert_allclose(parse_pose("1,2", POINT.task), [1.0, 2.0])
    with pytest.raises(ScenarioError, match="needs 5"):
        parse_pose("1,2", ROD.task)
    with pytest.raises(ScenarioError, match="comma-separated"):
        parse_pose("a,b", POINT.task)


def test_analyse_refuses_the_stereo_pair_and_the_cell():
    for name in ("stereo_occluded.yaml", "rod_insertion.yaml"):
        with pytest.raises(ScenarioError, match="analyse covers"):
            analyse(load_scenario(scenario_path(name)), quick=True, progress=False)
