"""Image-based visual servoing of points (task IbvsPoints): the maths against independent
computations (finite differences of the projection under a small camera twist, the matrix
exponential's series, Drake's rotations), each system in isolation, the diagram against its numpy
twin and against ViSP's numbers (recorded in docs/IBVS.md), the partial-information variant, the
command line's outputs and bad input."""

import csv
import json
import math
import os
import re

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix

from conftest import ROOT, scenario_path
from partial_servo.analysis.linearization import one_period_jacobian
from partial_servo.cli import main
from partial_servo.diagrams.ibvs import build_ibvs_diagram
from partial_servo.maths import ibvs
from partial_servo.maths.frames import points_in_camera_frame
from partial_servo.maths.jacobians import ControllerParameters, controller_step
from partial_servo.pipeline import run
from partial_servo.report.outputs import summarise
from partial_servo.scenario import ScenarioError, load_scenario
from partial_servo.systems import FreeFlyingCamera, JacobianController, PointFeatureMeasurement

SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
cMo0 = np.array([0.15, -0.1, 1.0, 10 * math.pi / 180, -10 * math.pi / 180, 50 * math.pi / 180])
cdMo = np.array([0.0, 0.0, 0.75, 0.0, 0.0, 0.0])

# ViSP 3.5.0 (Debian's libvisp-dev), bench/peers/ibvs_4pts_visp.cpp: the number of velocity
# commands before |e| < 1e-4 and the first velocity (%.17g), per interaction choice; the two-point
# variant with CURRENT. The commands that printed them are in docs/IBVS.md.
VISP = {
    ("current", 4): (
        419,
        [
            0.010033090113674148,
            -0.044756702042687557,
            -0.063916707570586442,
            0.075123690197403503,
            0.0011638611444083624,
            0.51585368689532141,
        ],
    ),
    ("desired", 4): (
        439,
        [
            0.099784420917172545,
            -0.065508052958014928,
            0.20116637202056326,
            -0.035600562448125671,
            -0.057374870041341008,
            0.29080412080573087,
        ],
    ),
    ("mean", 4): (
        431,
        [
            0.18908099481896357,
            0.0023514233256118899,
            0.13424639566286797,
            0.094017085253920829,
            -0.15595807281235974,
            0.45171921991358455,
        ],
    ),
    ("current", 2): (
        406,
        [
            0.076764492418125579,
            -0.035436250691362498,
            -0.10071723836363689,
            0.075338993847197139,
            -0.067093693851162178,
            0.49202717554593328,
        ],
    ),
}


# ---------------------------------------------------------------------------------------------
# Independent computations (none of partial_servo.maths.ibvs).


def hat(twist):
    """4x4 matrix of the twist (v, w): [[ [w]x, v ], [0, 0]]."""
    v, w = twist[:3], twist[3:]
    return np.array(
        [[0.0, -w[2], w[1], v[0]], [w[2], 0.0, -w[0], v[1]], [-w[1], w[0], 0.0, v[2]], [0.0, 0.0, 0.0, 0.0]]
    )


def expm(M, terms=30, squarings=8):
    """Matrix exponential by scaling and squaring of the Taylor series."""
    A = M / 2.0**squarings
    result, term = np.eye(M.shape[0]), np.eye(M.shape[0])
    for k in range(1, terms):
        term = term @ A / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def drake_rotation(theta_u):
    angle = np.linalg.norm(theta_u)
    if angle == 0.0:
        return np.eye(3)
    return RotationMatrix(AngleAxis(angle, np.asarray(theta_u) / angle)).matrix()


def homogeneous(q):
    """4x4 X_CO of ViSP's pose vector q = (t, theta u), with Drake's rotation."""
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = drake_rotation(q[3:]), q[:3]
    return X


def features_of(X_CO, points):
    p_C = (X_CO[:3, :3] @ points.T).T + X_CO[:3, 3]
    return (p_C[:, :2] / p_C[:, 2:3]).reshape(-1), p_C[:, 2]


def finite_difference_interaction(X_CO, points, h=1e-6):
    """d s / d(twist) by central differences: the camera moves by exp(h e_k), so the points'
    camera coordinates become exp(h e_k)^-1 p_C."""
    columns = []
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        plus, _ = features_of(np.linalg.inv(expm(hat(e))) @ X_CO, points)
        minus, _ = features_of(np.linalg.inv(expm(hat(-e))) @ X_CO, points)
        columns.append((plus - minus) / (2.0 * h))
    return np.array(columns).T


def random_pose(rng):
    theta_u = rng.normal(size=3)
    theta_u *= rng.uniform(0.0, 1.2) / np.linalg.norm(theta_u)
    return np.concatenate([rng.uniform(-0.1, 0.1, 2), [rng.uniform(0.5, 1.5)], theta_u])


# ---------------------------------------------------------------------------------------------
# The maths.


def test_the_interaction_matrix_is_the_derivative_of_the_projection(rng):
    for _ in range(20):
        q = random_pose(rng)
        X_CO = homogeneous(q)
        s, Z = features_of(X_CO, SQUARE)
        L = ibvs.point_interaction_matrix(s, Z)
        np.testing.assert_allclose(L, finite_difference_interaction(X_CO, SQUARE), rtol=0, atol=2e-8)


def test_the_interaction_matrix_by_autodiff_of_the_camera_motion():
    # The same derivative through the project's own exponential map and projection (AD route).
    X_WC = ibvs.camera_pose_vector(cMo0)
    twist = InitializeAutoDiff(np.zeros(6))[:, 0]
    s, Z, _ = ibvs.project_points(ibvs.integrate_camera(X_WC, twist, 1.0), SQUARE)
    L = ibvs.point_interaction_matrix(ExtractValue(s)[:, 0], ExtractValue(Z)[:, 0])
    np.testing.assert_allclose(ExtractGradient(s), L, atol=1e-13)


@pytest.mark.parametrize("scale", [0.0, 1e-10, 1e-6, 1e-4, 0.3, 2.0])
def test_the_exponential_map_is_the_matrix_exponential(rng, scale):
    for _ in range(5):
        twist = rng.normal(size=6) * scale if scale else np.concatenate([rng.normal(size=3), np.zeros(3)])
        R, p = ibvs.twist_exponential(twist)
        expected = expm(hat(twist))
        np.testing.assert_allclose(R, expected[:3, :3], atol=1e-14)
        np.testing.assert_allclose(p, expected[:3, 3], atol=1e-14)


def test_theta_u_against_drakes_rotations_and_round_trips(rng):
    cases = [rng.normal(size=3) * rng.uniform(0.0, 3.0) for _ in range(20)]
    cases += [
        np.zeros(3),
        np.array([1e-12, 0.0, 0.0]),
        np.array([0.0, math.pi - 1e-7, 0.0]),
        np.array([math.pi, 0.0, 0.0]),
        np.array([1.0, -2.0, 2.0]) / 3.0 * (math.pi - 1e-3),
    ]
    for theta_u in cases:
        R = ibvs.rotation_from_theta_u(theta_u)
        np.testing.assert_allclose(R, drake_rotation(theta_u), atol=1e-14)
        recovered = ibvs.theta_u_from_rotation(R)
        np.testing.assert_allclose(ibvs.rotation_from_theta_u(recovered), R, atol=1e-12)
        if np.linalg.norm(theta_u) < math.pi - 1e-6:
            np.testing.assert_allclose(recovered, theta_u, atol=1e-12)


def test_pose_vectors_and_the_camera_pose_error():
    X_WC = ibvs.camera_pose_vector(cMo0)
    np.testing.assert_allclose(ibvs.object_pose_vector(X_WC), cMo0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.inv(homogeneous(cMo0))[:3].reshape(-1), X_WC, atol=1e-15)
    translation, rotation = ibvs.camera_pose_error(cMo0, cMo0)
    assert translation < 1e-15 and rotation < 1e-7
    # A camera 0.1 m behind the goal along its optical axis, turned by 0.2 rad about it.
    translation, rotation = ibvs.camera_pose_error([0.0, 0.0, 0.85, 0.0, 0.0, 0.2], cdMo)
    assert translation == pytest.approx(0.1) and rotation == pytest.approx(0.2)
    np.testing.assert_allclose(ibvs.drake_spatial_velocity([1, 2, 3, 4, 5, 6]), [4, 5, 6, 1, 2, 3])


def test_the_first_velocity_against_an_independent_computation():
    X_CO = homogeneous(cMo0)
    s, _ = features_of(X_CO, SQUARE)
    s_star, _ = features_of(homogeneous(cdMo), SQUARE)
    L = finite_difference_interaction(X_CO, SQUARE)
    expected = -0.5 * np.linalg.lstsq(L, s - s_star, rcond=None)[0]
    record = run(load_scenario(scenario_path("ibvs_4points.yaml"), ["stop.max_steps=1"]), stop_at_convergence=False)
    velocity = [record.extra[label][0] for label in ibvs.VELOCITY_LABELS]
    np.testing.assert_allclose(velocity, expected, atol=1e-8)
    np.testing.assert_allclose(velocity, VISP[("current", 4)][1], rtol=0, atol=1e-14)


def test_line_of_sight_twists_are_the_null_space_of_two_points(rng):
    for _ in range(5):
        X_WC = ibvs.camera_pose_vector(random_pose(rng))
        p_C = points_in_camera_frame(SQUARE[:2], X_WC)
        s, Z, _ = ibvs.project_points(X_WC, SQUARE[:2])
        L = ibvs.point_interaction_matrix(s, Z)
        N, T = ibvs.null_space(L), ibvs.line_of_sight_twists(p_C)
        assert N.shape == T.shape == (6, 2)
        np.testing.assert_allclose(np.linalg.svd(N.T @ T, compute_uv=False), 1.0, atol=1e-9)
        w = (p_C[1] - p_C[0]) / np.linalg.norm(p_C[1] - p_C[0])  # rotation about the baseline
        np.testing.assert_allclose(L @ np.concatenate([-np.cross(w, p_C[0]), w]), 0.0, atol=1e-13)
    # The orbit on the circle through the camera centre and the two points (centre c), the
    # camera turning at half the orbit's rate: v = -2 w x c, w normal to the circle's plane.
    p_C = points_in_camera_frame(SQUARE[:2], ibvs.camera_pose_vector(cdMo))
    normal = np.cross(p_C[0], p_C[1])
    centre = np.linalg.solve(np.array([2 * p_C[0], 2 * p_C[1], normal]), [p_C[0] @ p_C[0], p_C[1] @ p_C[1], 0.0])
    s, Z, _ = ibvs.project_points(ibvs.camera_pose_vector(cdMo), SQUARE[:2])
    orbit = np.concatenate([-2.0 * np.cross(normal, centre), normal])
    np.testing.assert_allclose(ibvs.point_interaction_matrix(s, Z) @ orbit, 0.0, atol=1e-15)
    # Four points: no null space.
    s, Z, _ = ibvs.project_points(ibvs.camera_pose_vector(cMo0), SQUARE)
    assert ibvs.null_space(ibvs.point_interaction_matrix(s, Z)).shape == (6, 0)


@pytest.mark.parametrize("points, eigenvalues", [(SQUARE, [0.98] * 6), (SQUARE[:2], [0.98] * 4 + [1.0] * 2)])
def test_at_the_goal_the_loop_contracts_by_one_minus_lam_dt_and_not_along_the_null_space(points, eigenvalues):
    # The paper's fixed-camera statement for IBVS: the one-period map of the pose vector q at the
    # goal has eigenvalues 1 - lam dt on L's row space and exactly 1 on its null space.
    s_star, Z_star, _ = ibvs.project_points(ibvs.camera_pose_vector(cdMo), points)
    q = InitializeAutoDiff(cdMo)[:, 0]
    X_WC = ibvs.camera_pose_vector(q)
    s, Z, _ = ibvs.project_points(X_WC, points)
    V = ibvs.camera_velocity(ibvs.point_interaction_matrix(s, Z), s - s_star, 0.5)
    A = ExtractGradient(ibvs.object_pose_vector(ibvs.integrate_camera(X_WC, V, 0.04)))
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A).real), eigenvalues, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# The systems in isolation.


def test_free_flying_camera_integrates_the_exponential_map():
    X_WC0 = ibvs.camera_pose_vector(cMo0)
    system = FreeFlyingCamera(X_WC0, 0.04)
    context = system.CreateDefaultContext()
    V = np.array([0.1, -0.2, 0.05, 0.3, 0.0, -0.4])
    system.GetInputPort("velocity").FixValue(context, V)
    np.testing.assert_array_equal(system.GetOutputPort("X_WC").Eval(context), X_WC0)
    np.testing.assert_allclose(system.GetOutputPort("pose").Eval(context), cMo0, atol=1e-15)
    updated = np.array(system.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value())
    X = np.vstack([X_WC0.reshape(3, 4), [0, 0, 0, 1]]) @ expm(hat(V * 0.04))
    np.testing.assert_allclose(updated, X[:3].reshape(-1), atol=1e-15)


def test_point_feature_measurement_outputs():
    s_star, Z_star, _ = ibvs.project_points(ibvs.camera_pose_vector(cdMo), SQUARE)
    for choice in ibvs.INTERACTIONS:
        system = PointFeatureMeasurement(SQUARE, s_star, Z_star, choice)
        context = system.CreateDefaultContext()
        system.GetInputPort("X_WC").FixValue(context, ibvs.camera_pose_vector(cMo0))
        s, Z = features_of(homogeneous(cMo0), SQUARE)
        np.testing.assert_allclose(system.GetOutputPort("features").Eval(context), s, atol=1e-15)
        np.testing.assert_allclose(system.GetOutputPort("depth").Eval(context), Z, atol=1e-15)
        np.testing.assert_allclose(system.GetOutputPort("image_error").Eval(context), s - s_star, atol=1e-15)
        L, L_star = ibvs.point_interaction_matrix(s, Z), ibvs.point_interaction_matrix(s_star, Z_star)
        expected = {"current": L, "desired": L_star, "mean": 0.5 * (L + L_star)}[choice]
        np.testing.assert_allclose(system.GetOutputPort("jacobian").Eval(context), expected.reshape(-1), atol=1e-14)
        assert system.GetOutputPort("valid").Eval(context)[0] == 1.0
    # A camera beyond the object, looking away: the points are behind it.
    system.GetInputPort("X_WC").FixValue(context, ibvs.camera_pose_vector([0, 0, -1.0, 0, 0, 0]))
    assert system.GetOutputPort("valid").Eval(context)[0] == 0.0
    assert not np.any(system.GetOutputPort("jacobian").Eval(context))
    with pytest.raises(ValueError, match="interaction must be one of"):
        PointFeatureMeasurement(SQUARE, s_star, Z_star, "median")


def test_the_jacobian_controller_fed_its_jacobian():
    params = ControllerParameters(task=ibvs.point_feature_task(4), lam=0.5, k=1.0)
    controller = JacobianController(params, jacobian_input=True)
    assert [controller.get_input_port(i).get_name() for i in range(controller.num_input_ports())] == [
        "image_error",
        "jacobian",
        "valid",
    ]
    context = controller.CreateDefaultContext()
    s, Z = features_of(homogeneous(cMo0), SQUARE)
    L, E = ibvs.point_interaction_matrix(s, Z), np.linspace(-0.2, 0.3, 8)
    controller.GetInputPort("image_error").FixValue(context, E)
    controller.GetInputPort("jacobian").FixValue(context, L.reshape(-1))
    controller.GetInputPort("valid").FixValue(context, [1.0])
    np.testing.assert_allclose(controller.GetOutputPort("move").Eval(context), -0.5 * np.linalg.pinv(L) @ E, atol=1e-14)
    controller.GetInputPort("valid").FixValue(context, [0.0])
    np.testing.assert_array_equal(controller.GetOutputPort("move").Eval(context), np.zeros(6))
    # AutoDiffXd: the move's derivative with respect to E is -lam pinv(L).
    converted = controller.ToAutoDiffXd()
    context = converted.CreateDefaultContext()
    converted.GetInputPort("image_error").FixValue(context, InitializeAutoDiff(E)[:, 0])
    converted.GetInputPort("jacobian").FixValue(context, L.reshape(-1))
    converted.GetInputPort("valid").FixValue(context, [1.0])
    gradient = ExtractGradient(converted.GetOutputPort("move").Eval(context))
    np.testing.assert_allclose(gradient, -0.5 * np.linalg.pinv(L), atol=1e-13)
    # The default controller keeps its ports.
    default = JacobianController(ControllerParameters(task=ibvs.point_feature_task(1), lam=0.5, k=1.0))
    assert [default.get_input_port(i).get_name() for i in range(default.num_input_ports())] == [
        "image_error",
        "theta",
        "valid",
    ]


# ---------------------------------------------------------------------------------------------
# The diagram and the pipeline.


def test_the_diagram_is_its_numpy_twin_step_by_step():
    scenario = load_scenario(scenario_path("ibvs_4points.yaml"), ["task.interaction=mean"])
    record = run(scenario)
    twin = ibvs.servo_loop(SQUARE, cMo0, cdMo, 0.5, 0.04, "mean", 1e-4, 2000)
    assert record.steps == twin["steps"] and record.step.size == twin["steps"] + 1
    velocity = np.stack([record.extra[label] for label in ibvs.VELOCITY_LABELS], axis=1)
    np.testing.assert_allclose(velocity, twin["velocity"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(record.image_error, twin["image_error"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(record.extra["jacobian"], twin["jacobian"].reshape(len(velocity), -1), atol=1e-14)


@pytest.mark.parametrize("choice, points", sorted(VISP))
def test_iteration_counts_and_first_velocity_agree_with_visp(choice, points):
    name = "ibvs_4points.yaml" if points == 4 else "ibvs_2points.yaml"
    record = run(load_scenario(scenario_path(name), [f"task.interaction={choice}"]))
    steps, first = VISP[(choice, points)]
    assert record.converged and record.steps == steps
    # steps is the index of the first step under the tolerance (that many commands were applied).
    assert record.extra["err_norm"][steps] < 1e-4 <= np.min(record.extra["err_norm"][:steps])
    np.testing.assert_allclose(record.summary["first_velocity"], first, rtol=0, atol=1e-14)


def test_four_points_converge_to_the_desired_pose_with_theorem_1_at_n_1():
    record = run(load_scenario(scenario_path("ibvs_4points.yaml")))
    summary = summarise(record)
    assert summary["theorem1"]["holds"] and summary["theorem1"]["block_length"] == 1
    assert summary["theorem1"]["min_margin"] == pytest.approx(1.0) and summary["theorem1"]["view_rank"] == 6
    assert "observable" not in summary["theorem1"] and "reason" not in summary["theorem1"]
    assert summary["interaction_rank"] == 6 and "partial_information" not in summary
    assert summary["final_translation_error_m"] < 2e-4 and summary["final_rotation_error_rad"] < 2e-4
    assert summary["features_in_image"]


def test_two_points_the_features_converge_the_pose_does_not(caplog):
    scenario = load_scenario(scenario_path("ibvs_2points.yaml"))
    assert "rank at most 4 < 6" in caplog.text
    record = run(scenario)
    summary = summarise(record)
    assert record.converged and summary["final_error_norm"] < 1e-4 and summary["interaction_rank"] == 4
    # The camera stops at another pose with the same image of the two points.
    assert summary["final_translation_error_m"] > 0.05 and summary["final_rotation_error_rad"] > 0.05
    final_X_WC = ibvs.camera_pose_vector(record.pose[-1])
    null = np.array(summary["partial_information"]["null_space_of_final_L"]).T
    twists = ibvs.line_of_sight_twists(points_in_camera_frame(SQUARE[:2], final_X_WC))
    np.testing.assert_allclose(np.linalg.svd(null.T @ twists, compute_uv=False), 1.0, atol=1e-8)
    # ... and that pose sees the two points where the desired pose does.
    s, _, _ = ibvs.project_points(final_X_WC, SQUARE[:2])
    s_star, _, _ = ibvs.project_points(ibvs.camera_pose_vector(cdMo), SQUARE[:2])
    assert np.linalg.norm(s - s_star) < 1e-4
    # Theorem 1 is not claimed: no L_j has full rank, and the blocks of two span R^6 only through
    # the camera's own motion, at the tolerance; the pose is not observed.
    theorem1 = summary["theorem1"]
    assert theorem1["holds"] is False and theorem1["observable"] is False and theorem1["view_rank"] == 4
    assert theorem1["min_margin"] < 1e-5 and theorem1["margin_tolerance"] == 1e-6
    assert "rank at most 4 < 6" in theorem1["reason"] and "own motion" in theorem1["reason"]


def test_the_diagram_linearises_by_autodiff():
    built = build_ibvs_diagram(load_scenario(scenario_path("ibvs_4points.yaml")), log=False)
    context = built.diagram.CreateDefaultContext()
    jacobian, x_next, blocks = one_period_jacobian(built.diagram, context)
    X_WC = ibvs.camera_pose_vector(cMo0)
    s_star, Z_star, _ = ibvs.project_points(ibvs.camera_pose_vector(cdMo), SQUARE)

    def step(X):
        s, Z, _ = ibvs.project_points(X, SQUARE)
        return ibvs.integrate_camera(X, controller_step(ibvs.point_interaction_matrix(s, Z), s - s_star, 0.5), 0.04)

    np.testing.assert_allclose(x_next, step(X_WC), atol=1e-15)
    h = 1e-6
    fd = np.array([(step(X_WC + h * e) - step(X_WC - h * e)) / (2 * h) for e in np.eye(12)]).T
    np.testing.assert_allclose(jacobian, fd, atol=1e-8)


def test_simulate_writes_the_ibvs_outputs(tmp_path):
    out = tmp_path / "ibvs"
    assert (
        main(["simulate", scenario_path("ibvs_4points.yaml"), "--set", "task.interaction=desired", "--out", str(out)])
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task"] == "IbvsPoints" and summary["converged"] and summary["steps"] == 439
    assert summary["interaction"] == "desired" and summary["scenario"]["task"]["interaction"] == "desired"
    assert summary["final_translation_error_m"] < 1e-3 and summary["final_rotation_error_rad"] < 1e-3
    with open(out / "trajectory.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == summary["steps"] + 1 and "theta" not in rows[0] and "camera_step" not in rows[0]
    first = [float(rows[0][label]) for label in ibvs.VELOCITY_LABELS]
    assert first == summary["first_velocity"]  # full precision: the CSV's text is repr(float)
    np.testing.assert_allclose(first, VISP[("desired", 4)][1], rtol=0, atol=1e-14)
    assert float(rows[-1]["err_norm"]) < 1e-4 <= float(rows[-2]["err_norm"])
    for name in ("features", "feature_error", "velocity", "camera_path"):
        assert (out / f"{name}.png").stat().st_size > 10_000


def test_the_documented_gain_range_is_the_checked_one():
    # The scenario contract (docs/USING.md): lam in (0, 2), and for IBVS, a gain [1/s], lam x camera.period in (0, 2).
    readme = open(os.path.join(ROOT, "docs", "USING.md"), encoding="utf-8").read()
    row = next(line for line in readme.splitlines() if line.startswith("| `controller.lam` |"))
    assert "in (0, 2)" in row and "IBVS" in row and "`controller.lam` x `camera.period` in (0, 2)" in row
    ibvs_file, point_file = scenario_path("ibvs_4points.yaml"), scenario_path("point_2d.yaml")
    period = load_scenario(ibvs_file).camera.period
    for lam in (3.0, 1.99 / period):
        assert load_scenario(ibvs_file, [f"controller.lam={lam!r}"]).controller.lam == lam
    with pytest.raises(ScenarioError, match=r"controller.lam \* camera.period .* must lie in \(0, 2\)"):
        load_scenario(ibvs_file, [f"controller.lam={2.0 / period!r}"])
    assert load_scenario(point_file, ["controller.lam=1.99"]).controller.lam == 1.99
    for lam in (2.0, 3.0):
        with pytest.raises(ScenarioError, match=r"controller.lam must lie in \(0, 2\)"):
            load_scenario(point_file, [f"controller.lam={lam}"])


@pytest.mark.parametrize(
    "override, message",
    [
        ("task.interaction=median", "task.interaction must be one of current, desired, mean"),
        ("task.points=[[0, 0]]", "task.points\\[0\\] must have 3 entries"),
        ("task.points=[]", "task.points must list between 1 and 1000 points"),
        ("task.p0=[0, 0, -0.75, 0, 0, 0]", "task.p0 .*a point is behind the camera"),
        (
            "task.desired_pose=[0, 0, 0.75, 0, 0, .inf]",
            re.escape("task.desired_pose must be a finite number and lie in [-100, 100] (each entry); got inf"),
        ),
        ("task.image_size=[0, 480]", re.escape("task.image_size must lie in [16, 16384] (each entry); got 0")),
        ("controller.lam=50", "controller.lam \\* camera.period .* must lie in \\(0, 2\\)"),
        ("controller.lam=-1", "controller.lam must be positive"),
        ("camera.theta0=0.3", "camera.theta0 does not apply to an IbvsPoints scenario"),
        ("camera.pixel_noise=0.5", "camera.pixel_noise does not apply"),
        ("policy.name=paper", "policy does not apply"),
        ("controller.name=estimating", "controller.name does not apply"),
    ],
)
def test_bad_input_is_one_clear_line(override, message):
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(scenario_path("ibvs_4points.yaml"), [override])
    assert "\n" not in str(info.value)


def test_a_run_that_loses_its_features_stops_and_says_so():
    # Rotated by 3.1 rad about the optical axis (the classic IBVS failure): the camera retreats
    # through the object plane and every point ends behind it.
    from partial_servo.pipeline import run
    from partial_servo.scenario import load_scenario

    scenario = load_scenario(scenario_path("ibvs_4points.yaml"), ["task.p0=[0, 0, 0, 0, 0, 3.1]"])
    record = run(scenario, progress=False)
    s = record.summary
    assert not record.converged and s["features_lost_step"] == record.steps < 100
    assert s["final_error_norm"] is not None and np.isnan(record.extra["err_norm"][record.steps])
