"""The fewest-looks estimator, controller and policy: exact recovery, shrinking covariance, the
image scale from a known move, the fallback on an inconsistent image, the policy's choice, and
the linearised loop against finite differences."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from conftest import scenario_path
from partial_servo.analysis.estimating import estimating_study, mean_block, operating_context
from partial_servo.analysis.linearization import one_period_jacobian, one_period_map, stacked_state
from partial_servo.maths import estimating as mv
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.pipeline import build, run
from partial_servo.scenario import load_scenario, variant

ROD = scenario_path("rod_3d_fewest_looks.yaml")
POINT = scenario_path("point_2d_fewest_looks.yaml")


def views(scenario, P, thetas, moves=None):
    """Noise-free images of pose error P at the angles ``thetas``, the robot moving by ``moves``
    between them; returns the estimator's posterior after each and the true poses."""
    model = scenario.estimator_model()
    x, sigma = mv.initial_belief(model, 1)
    q = scenario.task.goal_pose() + np.asarray(P, float)
    out, count = [], 0
    for j, theta in enumerate(thetas):
        E, valid = scenario.task.image_error(q, camera_pose_in_world(theta, scenario.camera.r), scenario.camera)
        post = mv.update(model, x, sigma, E[None], [theta], [valid])
        count += int(post["fused"][0])
        out.append((post, q - scenario.task.goal_pose()))
        move = np.asarray(moves[j], float) if moves is not None and j < len(moves) else np.zeros(len(P))
        x, sigma = mv.predict(model, post["x"], post["sigma"], move[None])
        q = q + move
    return model, out


def test_two_noise_free_weak_views_recover_the_pose_error_exactly():
    # A weak-perspective camera and estimator, the calibration believed exactly.
    rod = variant(
        load_scenario(ROD),
        {
            "camera.measurement": "weak",
            "estimator.model": "weak",
            "estimator.pixel_noise": 1e-4,
            "estimator.calibration_std": 1e-6,
        },
    )
    P = np.array([0.03, -0.02, 0.05, 0.2, -0.15])
    _, out = views(rod, P, [0.3, 0.5])
    (first, _), (second, truth) = out
    # One view leaves the null space at the prior; two views determine all five components.
    assert np.abs(first["x"][0, :5] - P).max() > 0.01
    np.testing.assert_allclose(second["x"][0, :5], truth, atol=1e-6)


def test_the_covariance_shrinks_with_every_view():
    rod = load_scenario(ROD)
    model, out = views(rod, [0.03, -0.02, 0.05, 0.2, -0.15], [0.0, 0.2, 0.4, 0.6, 0.8])
    weights = mv.tolerance_weights(model, rod.stop)
    spread = [mv.pose_spread(model, post["sigma"], weights)[0] for post, _ in out]
    traces = [np.trace(post["sigma"][0, :5, :5]) for post, _ in out]
    assert all(b < a for a, b in zip(spread, spread[1:])) and all(b < a for a, b in zip(traces, traces[1:]))
    assert spread[-1] < 0.05 * spread[0]  # without moves the image scale stays uncertain


def test_the_image_scale_is_learnt_from_a_known_move():
    # The controller believes r 15 % too long: k_hat = f / r_hat is 13 % too small. A known
    # vertical move seen from one angle gives k (the iy row sees Y fully).
    rod = variant(
        load_scenario(ROD),
        {
            "calibration.r_error": 0.15,
            "camera.measurement": "weak",
            "estimator.model": "weak",
            "estimator.pixel_noise": 1e-3,
            "estimator.move_noise_abs": 1e-4,  # the move known to 2 % + 0.1 mm (the file's 0.3 mm: k to 0.12 %)
        },
    )
    model, out = views(rod, [0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0], moves=[[0.0, 0.05, 0.0, 0.0, 0.0]])
    post, _ = out[-1]
    k_true = rod.camera.f / rod.camera.r
    k_estimated = model.f_hat * np.exp(post["x"][0, 6]) / (model.r_hat * np.exp(post["x"][0, 5]))
    assert abs(k_estimated / k_true - 1.0) < 1e-3
    assert abs(model.f_hat / model.r_hat / k_true - 1.0) > 0.1


def test_an_image_that_disagrees_is_flagged_and_the_run_still_converges():
    # The robot is bumped 3 cm after the estimate became confident: the next image disagrees.
    # It is flagged and fused as a possible outlier (a Student-t weight), so the estimate stays
    # trusted and the run goes on; the images after it re-localise the rod.
    scenario = variant(load_scenario(ROD), {"stop.max_steps": 40})
    built = build(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    period = scenario.camera.period
    simulator.AdvanceTo(2 * period)
    estimator, controller = built.systems["estimator"], built.systems["controller"]

    def read(name, system=estimator):
        return system.GetOutputPort(name).Eval(system.GetMyContextFromRoot(context))[0]

    assert read("confident") == 1.0
    robot = built.systems["robot"].GetMyMutableContextFromRoot(context)
    robot.SetDiscreteState(robot.get_discrete_state_vector().CopyToVector() + [0.03, 0.0, 0.0, 0.0, 0.0])
    assert read("consistent") == 0.0 and read("innovation") > 100.0
    assert read("confident") == 1.0 and read("law", controller) == 1.0
    converged = False
    for j in range(3, 40):
        simulator.AdvanceTo(j * period)
        q = built.systems["robot"].GetMyContextFromRoot(context).get_discrete_state_vector().CopyToVector()
        if scenario.task.converged(q, scenario.stop):
            converged = True
            break
    assert converged and j < 10


def test_the_active_policy_looks_where_the_least_known_direction_is_seen():
    point = load_scenario(POINT)
    model = point.estimator_model()
    weights = mv.tolerance_weights(model, point.stop)
    theta = 0.4
    x = np.zeros((1, 4))
    for target in (theta - 0.2, theta + 0.2):
        u = np.array([np.cos(target), np.sin(target)])  # the direction a view at `target` sees
        sigma = np.diag([1e-6, 1e-6, 1e-10, 1e-10])[None].copy()
        sigma[0, :2, :2] += 4.0 * np.outer(u, u)
        step, _ = mv.choose_camera_step(model, x, sigma, np.zeros((1, 2)), [theta], 0.2, 1.0, weights)
        assert step[0] == pytest.approx(target - theta)
    # Nothing to learn anywhere (both candidates equal): it goes on in the last direction.
    sigma = np.diag([1e-6, 1e-6, 1e-10, 1e-10])[None]
    for direction in (1.0, -1.0):
        step, _ = mv.choose_camera_step(model, x, sigma, np.zeros((1, 2)), [theta], 0.2, direction, weights)
        assert step[0] == 0.2 * direction


def test_a_lost_estimate_lets_the_camera_go_round():
    """Once the estimate's spread has been beyond the confidence threshold for lost_looks looks
    in a row (the point: ceil(4 / 1) + 1 = 5; the rod: ceil(7 / 3) + 1 = 4), the active camera
    goes on in its direction, whatever the choice says; a confident look ends the run."""
    point = load_scenario(POINT)
    model = point.estimator_model()
    weights = mv.tolerance_weights(model, point.stop)
    confident_std = point.estimator.confident_std
    wide = np.diag([1.0, 1.0, 1e-10, 1e-10])[None]
    narrow = np.diag([1e-12, 1e-12, 1e-10, 1e-10])[None]
    run_length, lost_at = np.zeros(1), []
    for sigma in [wide] * 7 + [narrow] + [wide]:
        lost, run_length = mv.is_lost(model, sigma, weights, confident_std, run_length)
        lost_at.append(bool(lost[0]))
    assert lost_at == [False] * 4 + [True] * 3 + [False, False]
    assert mv.lost_looks(load_scenario(ROD).estimator_model()) == 4
    # The choice would turn back (the least known direction is seen from theta - 0.2) ...
    theta, target = 0.4, 0.2
    u = np.array([np.cos(target), np.sin(target)])
    sigma = np.diag([1e-6, 1e-6, 1e-10, 1e-10])[None].copy()
    sigma[0, :2, :2] += 4.0 * np.outer(u, u)
    args = (model, np.zeros((1, 4)), sigma, np.zeros((1, 2)), [theta], 0.2, 1.0, weights)
    assert mv.choose_camera_step(*args)[0][0] == pytest.approx(-0.2)
    assert mv.choose_camera_step(*args, go_on=np.array([False]))[0][0] == pytest.approx(-0.2)
    # ... a lost estimate goes on.
    assert mv.choose_camera_step(*args, go_on=np.array([True]))[0][0] == pytest.approx(0.2)


def test_a_far_start_whose_camera_alternated_converges():
    """A far start (+-25 cm, slopes near 1) where the greedy next view alternated between two
    angles while the estimate was lost: the paper's law, which moved, crept along at 0.6 mm a
    look and had not converged in 500. Going round once lost, it converges."""
    far = {
        # (a chaotic start: rounded to 4 digits it converges either way)
        "task.p0": [
            0.09089511682721729,
            -0.2250373373358362,
            -0.22579047098851773,
            0.21826330145098605,
            0.9538366583226507,
        ],
        "camera.theta0": 0.6790808808685314,
        "calibration.r_error": 0.027943148208538354,
        "calibration.f_error": -0.009695870594684353,
        "camera.pixel_noise": 0.5,
        "camera.seed": 198943337,
        "stop.max_steps": 200,
    }
    record = run(variant(load_scenario(ROD), far))
    assert record.converged and record.steps < 100


@pytest.mark.parametrize("path", [ROD, POINT])
def test_the_estimating_scenarios_converge_in_a_few_looks(path):
    record = run(load_scenario(path))
    assert record.converged and record.steps <= 5
    assert np.all(np.abs(record.camera_step) <= load_scenario(path).camera.step + 1e-12)
    assert record.extra["law"][0] == 0 and record.extra["law"][record.steps - 1] == 1


def test_the_linearised_loop_matches_finite_differences_of_the_diagram():
    scenario = load_scenario(ROD)
    built, context = operating_context(scenario, 3)
    jacobian, _, blocks = one_period_jacobian(built.diagram, context)
    A, indices = mean_block(jacobian, blocks, 5)
    x = stacked_state(built.diagram, context)
    h = 1e-7
    columns = []
    for i in indices:
        step = np.zeros_like(x)
        step[i] = h
        columns.append(
            (one_period_map(built.diagram, context, x + step) - one_period_map(built.diagram, context, x - step))[
                indices
            ]
            / (2 * h)
        )
    np.testing.assert_allclose(A, np.array(columns).T, atol=1e-5)
    study = estimating_study(scenario)
    # The estimating law removes the known error in one look: the pose modes are zero.
    assert sum(abs(v) < 1e-9 for v in study["estimating"]["eig"]) >= 5
    assert max(abs(v) for v in study["estimating"]["eig"]) <= 1.0 + 1e-9
    # The fallback is the paper's loop: 1 - lam on the observed directions.
    assert sum(abs(v - 0.7) < 1e-9 for v in study["fallback"]["eig"]) == 3


def test_simulate_writes_the_estimators_columns_and_figure(tmp_path):
    import csv

    from partial_servo.cli import main

    out = tmp_path / "fewest"
    assert main(["simulate", ROD, "--set", "camera.pixel_noise=0.5", "--out", str(out)]) == 0
    with open(out / "trajectory.csv") as stream:
        rows = list(csv.DictReader(stream))
    for column in ("Phat_X", "Phat_dbeta", "covariance_trace", "innovation", "consistent", "confident", "law"):
        assert column in rows[0]
    assert rows[0]["law"] == "0" and rows[-2]["law"] == "1"
    assert float(rows[-1]["covariance_trace"]) < float(rows[0]["covariance_trace"])
    assert (out / "estimate.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "path, theta, P",
    [
        (ROD, 0.3, [0.03, -0.02, 0.05, 0.2, -0.15]),
        (ROD, -1.1, [-0.06, 0.07, 0.02, -0.3, 0.25]),
        (POINT, 0.4, [3.0, -2.0]),
    ],
)
def test_the_measurement_noise_model_matches_monte_carlo(path, theta, P):
    # R = sigma^2 G G^T against the sample covariance of E under iid pixel noise of sigma.
    scenario = load_scenario(path)
    model = scenario.estimator_model()
    x = np.concatenate([P, [0.0, 0.0]])[None]
    _, _, R, valid = mv.linearize_measurement(model, x, [theta])
    rng = np.random.default_rng(3)
    samples = 20000
    noise = model.pixel_noise * rng.standard_normal((samples, scenario.task.maths.noise_size))
    E, ok = mv.predict_measurement(model, np.repeat(x, samples, axis=0), np.full(samples, theta), noise)
    assert valid[0] and ok.all()
    sample = np.cov(E.T).reshape(R.shape[1:])
    np.testing.assert_allclose(
        sample, R[0], rtol=0.05, atol=1e-9 + 0.05 * np.sqrt(np.outer(np.diag(R[0]), np.diag(R[0]))).max()
    )


def test_a_large_start_still_converges():
    # 30 cm off and 2 rad of slope error: the first Gauss-Newton steps leave the measurable region.
    scenario = load_scenario(ROD, ["task.p0=[0.3, -0.3, 0.3, 2.0, -2.0]", "stop.max_steps=800"])
    record = run(scenario)
    assert record.converged, record.steps
    assert np.all(np.abs(record.camera_step) == scenario.camera.step)


def test_move_counts_tell_the_three_laws_apart():
    # The robot cell logs its insertion pushes as a third law: they are moves on the estimate, so
    # a run of seed moves and pushes alone is not one that Theorem 1 covers.
    from types import SimpleNamespace

    from partial_servo.analysis.theorem1 import move_counts, run_report
    from partial_servo.systems.estimating import ESTIMATE_LAW, PUSH_LAW, SEED_LAW

    law = np.array([SEED_LAW, SEED_LAW, ESTIMATE_LAW, PUSH_LAW, PUSH_LAW, PUSH_LAW, SEED_LAW])
    record = SimpleNamespace(extra={"law": law}, steps=6, step=np.arange(7), scenario=None)
    assert move_counts(record) == {"moves_by_paper_law": 2, "moves_on_estimate": 1, "insertion_pushes": 3}
    assert move_counts(SimpleNamespace(extra={}, steps=3, step=np.arange(3))) is None
    pushes_only = SimpleNamespace(
        extra={"law": np.array([SEED_LAW, PUSH_LAW, PUSH_LAW])}, steps=3, step=np.arange(3), scenario=None
    )
    report, margins = run_report(pushes_only)
    assert report["applies"] is False and report["insertion_pushes"] == 2 and margins.size == 0
    assert "2 of the run's 3 moves" in report["reason"]


def test_without_robust_weights_a_disagreeing_image_inflates_the_prior_and_the_paper_law_moves():
    # robust_dof 0, the noise as told: the earlier gate (the image believed over the prior).
    scenario = variant(
        load_scenario(ROD), {"stop.max_steps": 40, "estimator.robust_dof": 0.0, "estimator.learn_noise": False}
    )
    built = build(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    simulator.AdvanceTo(2 * scenario.camera.period)
    estimator, controller = built.systems["estimator"], built.systems["controller"]

    def read(name, system=estimator):
        return system.GetOutputPort(name).Eval(system.GetMyContextFromRoot(context))[0]

    assert read("confident") == 1.0
    robot = built.systems["robot"].GetMyMutableContextFromRoot(context)
    robot.SetDiscreteState(robot.get_discrete_state_vector().CopyToVector() + [0.03, 0.0, 0.0, 0.0, 0.0])
    assert read("consistent") == 0.0 and read("confident") == 0.0
    assert read("law", controller) == 0.0  # the paper's law moves this step
