"""The estimator's float path: the closed-form measurement derivatives against AutoDiffXd (rod,
weak and perspective, the robot cell's alignment model, the point), the dispatch of
linearize_measurement, Gauss-Newton's early stop, the next-view choice against its direct form,
and whole runs (the diagram, the numpy twin) against the AutoDiffXd route with every iteration."""

from dataclasses import dataclass, replace

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from conftest import scenario_path
from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.cell.estimating import CellAlignmentModel
from partial_servo.maths import estimating as mv
from partial_servo.maths import estimator_model
from partial_servo.maths.batched_algebra import solve
from partial_servo.pipeline import run
from partial_servo.scenario import load_scenario, variant
from partial_servo.scenario.tasks.rod import RodTask

ROD = scenario_path("rod_3d_fewest_looks.yaml")
POINT = scenario_path("point_2d_fewest_looks.yaml")
# Calibration errors, so that r_hat, f_hat are not the truth and rho, phi matter.
MISCALIBRATED = ["calibration.r_error=0.12", "calibration.f_error=-0.08"]


def autodiff_linearization(model, x, theta):
    """h, H = dh/dx, G = dh/dv and validity by AutoDiffXd of predict_measurement (the general
    projection code), one sample at a time: the reference of the closed forms."""
    count, n = x.shape
    m, k = model.error_size, model.noise_size
    H, G = np.zeros((count, m, n)), np.zeros((count, m, k))
    for i in range(count):
        seeded = InitializeAutoDiff(np.concatenate([x[i], np.zeros(k)]))[:, 0]
        E, valid = mv.predict_measurement(model, seeded[None, :n], theta[i : i + 1], seeded[None, n:])
        if valid[0]:
            gradient = ExtractGradient(E[0])
            H[i], G[i] = gradient[:, :n], gradient[:, n:]
    h, valid = mv.predict_measurement(model, x, theta)
    return h, H, G, np.asarray(valid)


def random_states(model, rng, count):
    """States (N, n) around the goal (P), with calibration log-errors rho, phi, and angles (N,)."""
    p = model.pose_size
    spread = np.array([0.08, 0.08, 0.08, 0.6, 0.6])[:p] if p == 5 else np.full(p, 5.0)
    x = np.concatenate([rng.uniform(-1.0, 1.0, (count, p)) * spread, rng.uniform(-0.3, 0.3, (count, 2))], axis=1)
    return x, rng.uniform(-np.pi, np.pi, count)


def assert_close(actual, expected, what):
    """To round-off: rtol 1e-9, and 1e-9 of the largest entry of each sample for entries that
    vanish by cancellation (e.g. d(slope)/d(rho) under weak perspective)."""
    scale = np.max(np.abs(expected).reshape(len(expected), -1), axis=1)
    atol = 1e-9 * scale.reshape((-1,) + (1,) * (expected.ndim - 1)) + 1e-300
    assert np.all(np.abs(actual - expected) <= 1e-9 * np.abs(expected) + atol), what


def the_models():
    """(name, model): the rod (perspective and weak), the cell's alignment model, the point."""
    rod = load_scenario(ROD, MISCALIBRATED)
    point = load_scenario(POINT, MISCALIBRATED)
    cell = replace(
        rod.estimator_model(),
        measure=mv.PoseErrorMeasurement(CellAlignmentModel(0.2, -0.1, 0.1, 0.12, goal_offset_px=35.0)),
    )
    return [
        ("rod perspective", rod.estimator_model()),
        ("rod weak", replace(rod.estimator_model(), model="weak")),
        ("cell alignment", cell),
        ("point perspective", point.estimator_model()),
        ("point weak", replace(point.estimator_model(), model="weak")),
    ]


@pytest.mark.parametrize("name, model", the_models(), ids=[name for name, _ in the_models()])
def test_the_closed_forms_equal_autodiff_to_round_off(name, model, rng):
    form = mv.closed_form_measurement(model)
    assert form is not None
    x, theta = random_states(model, rng, 200)
    h, H, G, valid = form(x, theta, model.r_hat, model.f_hat, model.model)
    h_ad, H_ad, G_ad, valid_ad = autodiff_linearization(model, x, theta)
    assert (h.shape, H.shape, G.shape) == (h_ad.shape, H_ad.shape, G_ad.shape)
    np.testing.assert_array_equal(valid, valid_ad)
    assert valid.sum() > 150  # mostly measurable; some views see a point behind the camera
    for actual, expected, what in ((h, h_ad, "h"), (H, H_ad, "H"), (G, G_ad, "G")):
        assert_close(actual[valid], expected[valid], what)
        assert np.all(actual[~valid] == 0.0), what
    gram = form(x, theta, model.r_hat, model.f_hat, model.model, gram=True)[4]
    np.testing.assert_allclose(gram, G @ np.swapaxes(G, 1, 2), rtol=1e-14, atol=1e-300)
    # A batch of one runs on Python floats: the same numbers.
    for i in range(0, 200, 7):
        one = form(x[i : i + 1], theta[i : i + 1], model.r_hat, model.f_hat, model.model, gram=True)
        for actual, batch in zip(one, (h, H, G, valid, gram)):
            np.testing.assert_allclose(actual[0], batch[i], rtol=1e-13, atol=1e-13)


def test_the_invalid_images_are_the_general_codes():
    rod = load_scenario(ROD).estimator_model()
    form = mv.closed_form_measurement(rod)
    x = np.zeros((3, 7))
    x[0, 2] = -1.0  # the rod's lower end 1 m behind the camera at theta = 0 (r = 0.35 m)
    x[1, 3] = 1e13  # the rod's direction along x: horizontal in the image
    x[2, 5] = -40.0  # r = r_hat e^-40: the camera at the goal
    theta = np.zeros(3)
    for rows in (slice(None), slice(0, 1), slice(1, 2), slice(2, 3)):
        h, H, G, valid = form(x[rows], theta[rows], rod.r_hat, rod.f_hat, rod.model)
        expected = autodiff_linearization(rod, x[rows], theta[rows])[3]
        np.testing.assert_array_equal(valid, expected)
        assert not valid.any() and not h.any() and not H.any() and not G.any()


def test_linearize_measurement_dispatches_on_the_scalar_type_and_the_task(monkeypatch, rng):
    model = load_scenario(ROD, MISCALIBRATED).estimator_model()
    x, theta = random_states(model, rng, 20)
    closed = mv.linearize_measurement(model, x, theta)
    general = mv.linearize_measurement(replace(model, derivatives="autodiff"), x, theta)
    for actual, expected, what in zip(closed[:3], general[:3], "hHR"):
        assert_close(actual[closed[3]], expected[closed[3]], what)
    np.testing.assert_array_equal(closed[3], general[3])
    # AutoDiffXd x: the general route, h carrying x's derivatives, H the closed form's values.
    seeded = InitializeAutoDiff(x[0])[:, 0][None]
    h, H, R, valid = mv.linearize_measurement(model, seeded, theta[:1])
    assert h.dtype == object and valid[0]
    assert_close(ExtractGradient(h[0])[None], closed[1][:1], "dh/dx of AutoDiffXd")
    assert_close(H, closed[1][:1], "H on AutoDiffXd")


def test_a_task_that_measures_its_own_way_takes_the_autodiff_route(rng):
    @dataclass
    class OffsetRodTask(RodTask):
        def image_error(self, q, X_WC, camera, noise=None):
            E, valid = super().image_error(q, X_WC, camera, noise)
            return E + 1.0, valid

    scenario = load_scenario(ROD)
    model = replace(scenario.estimator_model(), measure=mv.PoseErrorMeasurement(OffsetRodTask()))
    assert mv.closed_form_measurement(model) is None
    assert mv.closed_form_measurement(replace(model, measure=lambda P, X_WC, camera, noise=None: None)) is None
    x, theta = random_states(model, rng, 5)
    h, H, R, valid = mv.linearize_measurement(model, x, theta)
    reference = mv.linearize_measurement(scenario.estimator_model(), x, theta)
    np.testing.assert_allclose(h[valid], reference[0][valid] + 1.0, rtol=1e-12)
    assert_close(H[valid], reference[1][valid], "H")


def test_one_by_one_solves_are_divisions():
    A = np.array([[[2.0]], [[0.0]], [[-4.0]]])
    B = np.array([[[3.0, 1.0]], [[5.0, 2.0]], [[2.0, 8.0]]])
    np.testing.assert_array_equal(solve(A, B), [[[1.5, 0.5]], [[0.0, 0.0]], [[-0.5, -2.0]]])
    np.testing.assert_allclose(solve(A[[0, 2]], B[[0, 2]]), np.linalg.solve(A[[0, 2]], B[[0, 2]]), rtol=1e-15)


def update_inputs(scenario, monkeypatch):
    """The arguments of every estimator update of a run of the diagram."""
    inputs = []
    update = mv.update

    def recorded(*args):
        inputs.append(args)
        return update(*args)

    with monkeypatch.context() as patch:
        patch.setattr(mv, "update", recorded)
        run(scenario, stop_at_convergence=False)
    return inputs


@pytest.mark.parametrize("path", [ROD, POINT])
@pytest.mark.parametrize("sets", [[], ["camera.pixel_noise=0.5", *MISCALIBRATED]], ids=["exact", "noisy"])
def test_gauss_newton_stops_early_at_the_five_iteration_result(path, sets, monkeypatch):
    inputs = update_inputs(load_scenario(path, [*sets, "stop.max_steps=12"]), monkeypatch)
    count = {"linearizations": 0}
    linearize = mv.linearize_measurement

    def counted(*args):
        count["linearizations"] += 1
        return linearize(*args)

    monkeypatch.setattr(mv, "linearize_measurement", counted)  # the update's first
    monkeypatch.setattr(estimator_model, "linearize_measurement", counted)  # the Gauss-Newton iterations'
    early = [mv.update(*args) for args in inputs]
    stopped = count["linearizations"]
    count["linearizations"] = 0
    full = [mv.update(replace(args[0], gauss_newton_tolerance=-1.0), *args[1:]) for args in inputs]
    assert stopped <= count["linearizations"]
    if not sets:  # once the estimate has converged an exact image starts next to its solution
        assert stopped < count["linearizations"] - len(inputs) / 2
    for a, b in zip(early, full):
        np.testing.assert_allclose(a["x"], b["x"], rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(a["sigma"], b["sigma"], rtol=1e-9, atol=1e-15)
        np.testing.assert_array_equal(a["consistent"], b["consistent"])


def test_the_next_view_is_the_direct_forms_choice(rng):
    model = load_scenario(ROD, MISCALIBRATED).estimator_model()
    weights = np.array([1e3, 1e3, 1e3, 57.3, 57.3])
    count = 40
    x, theta = random_states(model, rng, count)
    x[:, :5] *= 0.2
    root = rng.standard_normal((count, 7, 7)) * np.array([0.02] * 3 + [0.1] * 2 + [0.05] * 2)
    sigma = root @ np.swapaxes(root, 1, 2) + 1e-8 * np.eye(7)
    move = 0.01 * rng.standard_normal((count, 5))
    direction = np.where(rng.uniform(size=count) < 0.5, -1.0, 1.0)
    step, score = mv.choose_camera_step(model, x, sigma, move, theta, 0.2, direction, weights)
    # The direct form: each candidate's whole posterior covariance, then pose_spread.
    x_next, sigma_next = mv.predict(model, x, sigma, move)
    scores = []
    for candidate in (direction * 0.2, -direction * 0.2):
        _, H, R, ok = mv.linearize_measurement(model, x_next, theta + candidate)
        S = H @ sigma_next @ np.swapaxes(H, 1, 2) + R
        gain = np.swapaxes(np.linalg.solve(S, H @ sigma_next), 1, 2)
        scores.append(np.where(ok, mv.pose_spread(model, sigma_next - gain @ H @ sigma_next, weights), np.inf))
    scores = np.stack(scores, axis=1)
    first_wins = scores[:, 0] <= np.min(scores, axis=1) * (1.0 + 1e-6)
    np.testing.assert_array_equal(step, np.where(first_wins, direction, -direction) * 0.2)
    np.testing.assert_allclose(score, np.where(first_wins, scores[:, 0], scores[:, 1]), rtol=1e-9)
    assert 0 < first_wins.sum() < count  # both candidates chosen somewhere
    # A batch of one (the diagram's) chooses as the batch does.
    for i in range(0, count, 9):
        rows = slice(i, i + 1)
        one = mv.choose_camera_step(model, x[rows], sigma[rows], move[rows], theta[rows], 0.2, direction[i], weights)
        assert one[0][0] == step[i] and one[1][0] == pytest.approx(score[i], rel=1e-12)


def reference_route(scenario):
    """The AutoDiffXd route on floats with every Gauss-Newton iteration (the code before the
    closed forms, but for the order of a few operations): ``estimator.derivatives: autodiff``."""
    return variant(scenario, {"estimator.derivatives": "autodiff"})


RUNS = [
    (ROD, ["camera.pixel_noise=0.5", "camera.seed=3", "task.p0=[0.06, -0.04, 0.05, -0.3, 0.25]", *MISCALIBRATED]),
    (ROD, ["camera.pixel_noise=0.5", "camera.seed=8", "camera.theta0=0.7", "calibration.f_error=0.1"]),
    (ROD, ["camera.measurement=weak", "estimator.model=weak"]),
    (POINT, ["camera.pixel_noise=0.3", "camera.seed=1", *MISCALIBRATED]),
]


@pytest.mark.parametrize("path, sets", RUNS)
def test_a_run_takes_the_same_looks_as_on_the_autodiff_route(path, sets, monkeypatch):
    scenario = load_scenario(path, [*sets, "stop.max_steps=12"])
    fast = run(scenario, stop_at_convergence=False)
    reference = run(reference_route(scenario), stop_at_convergence=False)
    assert fast.steps == reference.steps and fast.converged
    for key in ("camera_step", "valid"):
        np.testing.assert_array_equal(getattr(fast, key), getattr(reference, key), err_msg=key)
    for key in ("law", "consistent", "confident"):
        np.testing.assert_array_equal(fast.extra[key], reference.extra[key], err_msg=key)
    for key in ("pose", "theta", "move", "image_error"):
        np.testing.assert_allclose(getattr(fast, key), getattr(reference, key), rtol=1e-9, atol=1e-12, err_msg=key)
    for label in scenario.task.maths.pose_labels:
        np.testing.assert_allclose(fast.extra[f"Phat_{label}"], reference.extra[f"Phat_{label}"], atol=1e-11)
    np.testing.assert_allclose(fast.extra["covariance_trace"], reference.extra["covariance_trace"], rtol=1e-8)


def test_the_numpy_twin_takes_the_same_looks_as_on_the_autodiff_route(monkeypatch):
    scenario = load_scenario(ROD, ["camera.pixel_noise=0.5", *MISCALIBRATED])
    rng = np.random.default_rng(11)
    p0 = np.concatenate([rng.uniform(-0.08, 0.08, (12, 3)), rng.uniform(-0.3, 0.3, (12, 2))], axis=1)
    fast = run_batch(scenario, p0=p0, steps=10, record=True)
    reference = run_batch(reference_route(scenario), p0=p0, steps=10, record=True)
    np.testing.assert_array_equal(fast.steps, reference.steps)
    assert np.all(fast.steps >= 0)
    for key in ("camera_step", "law", "consistent", "confident", "valid"):
        np.testing.assert_array_equal(fast.trajectory[key], reference.trajectory[key], err_msg=key)
    for key in ("pose", "estimate", "move"):
        np.testing.assert_allclose(fast.trajectory[key], reference.trajectory[key], atol=1e-11, err_msg=key)
