"""The estimator learns the image noise it was not told, and a gross image error barely moves
its estimate (maths.estimating.update with learn_noise and robust_dof)."""

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.maths import estimating as mv
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.scenario import load_scenario, variant

ROD = scenario_path("rod_3d_fewest_looks.yaml")


def _images(scenario, P, thetas, noise_px, seed, outlier_at=None, outlier_px=40.0, move=0.0):
    """The estimator's posteriors over images of the pose error P at ``thetas``, with Gaussian
    pixel noise and, at index ``outlier_at``, one endpoint off by outlier_px; between images the
    robot makes a known random move of ``move`` [m] (and ``move`` rad of slope) per component."""
    model = scenario.estimator_model()
    rng = np.random.default_rng(seed)
    x, sigma = mv.initial_belief(model, 1)
    noise = mv.initial_noise(model, 1)
    q = scenario.task.goal_pose() + np.asarray(P, float)
    posts = []
    for j, theta in enumerate(thetas):
        pixels = noise_px * rng.standard_normal(model.noise_size)
        if j == outlier_at:
            pixels[:2] += outlier_px * np.array([np.cos(1.0), np.sin(1.0)])
        X_WC = camera_pose_in_world(theta, scenario.camera.r)
        E, valid = scenario.task.image_error(q, X_WC, scenario.camera, pixels)
        post = mv.update(model, x, sigma, E[None], [theta], [valid], noise)
        posts.append(post)
        step = move * rng.uniform(-1.0, 1.0, len(P))
        x, sigma, noise = mv.predict(model, post["x"], post["sigma"], step[None], post["noise"])
        q = q + step
    return posts


P0 = [0.03, -0.02, 0.05, 0.2, -0.15]
THETAS = 0.2 * np.arange(40)


def test_a_noise_ten_times_the_guess_is_learnt():
    rod = load_scenario(ROD)  # guesses 0.5 px
    assert rod.estimator.pixel_noise == 0.5 and rod.estimator.learn_noise
    # 40 views, the robot moving by known 5 mm steps (the moves fix the image scale). Each image
    # counts by its score in s (the efficient estimate; weighted by the noise's share of S
    # instead, the learnt noise erred up to 3 times high). Four seeds of five end within 25 % of
    # 5 px; seed 0 ends at 2.3 px: most of its images are off by more than MAX_RESCALE times the
    # gate and take the stale-prior route, which learns nothing of the noise (docs/MATHEMATICS.md).
    learnt = [_images(rod, P0, THETAS, 5.0, seed, move=0.005)[-1]["noise_px"][0] for seed in range(5)]
    assert sum(3.75 < value < 6.25 for value in learnt) >= 4 and min(learnt) > 2.0, learnt
    learnt = [_images(rod, P0, THETAS, 2.0, seed, move=0.005)[-1]["noise_px"][0] for seed in range(5)]
    assert all(1.6 < value < 2.5 for value in learnt), learnt
    # Told it (learning off), the estimator keeps the guess.
    told = variant(rod, {"estimator.learn_noise": False})
    assert _images(told, P0, THETAS[:10], 5.0, 0)[-1]["noise_px"][0] == 0.5


def test_the_right_guess_stays_about_right():
    rod = load_scenario(ROD)
    learnt = [_images(rod, P0, THETAS, 0.5, seed, move=0.005)[-1]["noise_px"][0] for seed in range(5)]
    assert all(0.35 < value < 0.65 for value in learnt), learnt


def test_one_gross_image_error_barely_moves_a_confident_estimate():
    rod = load_scenario(ROD)
    clean = _images(rod, P0, THETAS[:12], 0.5, 3)
    robust = _images(rod, P0, THETAS[:12], 0.5, 3, outlier_at=10)
    plain = _images(variant(rod, {"estimator.robust_dof": 0.0}), P0, THETAS[:12], 0.5, 3, outlier_at=10)
    assert robust[10]["outlier"][0] and not robust[10]["consistent"][0] and robust[10]["trusted"][0]
    assert robust[10]["weight"][0] < 0.05
    shift = np.abs(robust[10]["x"][0, :3] - clean[10]["x"][0, :3]).max()
    plain_shift = np.abs(plain[10]["x"][0, :3] - clean[10]["x"][0, :3]).max()
    assert shift < 2e-3 and shift < 0.1 * plain_shift, (shift, plain_shift)
    # The next image agrees again; the noise belief is not blown up by the outlier.
    assert robust[11]["consistent"][0] and robust[11]["noise_px"][0] < 1.0


def test_an_unknown_large_noise_still_converges_in_few_looks():
    # 5 px, ten times the guess, from the file's own start: the paper's law would need more.
    rod = variant(load_scenario(ROD), {"camera.pixel_noise": 5.0, "stop.max_steps": 300})
    looks = [int(run_batch(variant(rod, {"camera.seed": seed}), until_converged=True).steps[0]) for seed in range(4)]
    assert all(0 < value < 150 for value in looks), looks
    assert np.median(looks) < 60, looks


def test_an_image_the_state_absorbs_says_almost_nothing_of_the_noise():
    """The first image of a far prior (the noise's share w of S near 0) moves the belief by its
    Fisher information m w_2 / 2, not by m w / 2: one poorly linearised first view no longer
    triples the learnt noise."""
    rod = load_scenario(ROD)
    model = rod.estimator_model()
    first = _images(rod, [0.2, -0.15, 0.1, 0.6, -0.5], [0.0], 0.5, 0)[0]
    assert first["consistent"][0] and first["d2"][0] > 8.0  # it agrees, with an innovation 3 times the expected
    alpha0, beta0 = mv.initial_noise(model, 1)[0, :2]
    assert first["noise"][0, 0] - alpha0 < 1e-3
    # Weighted by w, beta grew by s (d^2 - m (1 - w)) / 2, about 0.69, and the noise to 0.97 px.
    assert first["noise"][0, 1] - beta0 < 1e-3


def test_the_noise_belief_is_conservative_while_it_is_worth_few_images():
    """The variance used is beta (alpha + 1) / alpha^2, the Student-t predictive's variance to
    first order in 1 / alpha: the guess counts double at the start (alpha = 1) and tends to
    beta / alpha."""
    model = load_scenario(ROD).estimator_model()
    noise = mv.initial_noise(model, 2)
    noise[1, :2] = (100.0, 100.0 * 0.5**2)
    s = mv.noise_variance(model, noise)
    assert s[0] == pytest.approx(2.0 * 0.5**2) and s[1] == pytest.approx(0.5**2 * 1.01)
