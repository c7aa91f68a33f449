"""The numpy twin's fast path (:mod:`partial_servo.analysis.batch_kernels`) against its general path.

``run_batch(..., kernel="general")`` is the reference: the loop on the shared pure functions
(projection, batched pseudo-inverse, camera policy), which the Drake diagram is tested against
step by step (tests/test_diagram.py). The fast path must give the same results to round-off:
the same convergence steps, valid flags and camera steps, and poses, errors, moves and travel
within a few ulps of the values' own size.

Where the comparisons stop: without pixel noise the pose error decays geometrically, and once
the error a camera policy reads has fallen to round-off (about 1e-15 of its start, after some
90 steps of the rod's ``paper`` policy, 140 of ``time_sharing``), the sign that chooses the
camera direction is the sign of round-off in both paths and the two camera paths part. The
noise-free comparisons therefore stop at ``HORIZON`` steps; with pixel noise the errors never
reach round-off, and the comparisons run ``NOISY_HORIZON`` steps. (In that regime the fast path
is the closer to exact arithmetic: the general path's camera coordinates cancel the terms
r sin(theta), r cos(theta) of the camera's position, whose round-off then steers its camera.)
"""

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.analysis import batch_columns, batch_kernels
from partial_servo.analysis.batch_kernels import LoopConstants, controller_move_columns, row_gains
from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.maths.jacobians import ControllerParameters
from partial_servo.maths.tasks import POINT_2D, ROD_3D
from partial_servo.scenario import load_scenario

HORIZON = 60
NOISY_HORIZON = 150
SAMPLES = 48
POLICIES = ("paper", "time_sharing", "fixed_rotation", "static")
# Absolute tolerances: poses and moves [m, 1], image errors [px], path lengths [m].
POSE_ATOL = 1e-12
IMAGE_ATOL = 1e-9
RTOL = 1e-9


def load(name, overrides=()):
    return load_scenario(scenario_path(name), list(overrides))


def random_starts(scenario, count, scale=1.0, seed=7):
    """(p0 (count, p), theta0 (count,)): the scenario's p0 scaled by uniform(-scale, scale)
    entry by entry, and camera angles uniform in (-pi, pi)."""
    rng = np.random.default_rng(seed)
    p0 = np.asarray(scenario.task.p0) * rng.uniform(-scale, scale, (count, scenario.task.maths.pose_size))
    return p0, rng.uniform(-np.pi, np.pi, count)


def assert_same_run(general, fast, image_atol=IMAGE_ATOL, pose_atol=POSE_ATOL):
    np.testing.assert_array_equal(fast.steps, general.steps)
    np.testing.assert_allclose(fast.travel, general.travel, rtol=RTOL, atol=pose_atol)
    np.testing.assert_allclose(fast.final_pose, general.final_pose, rtol=RTOL, atol=pose_atol)
    assert fast.steps_simulated == general.steps_simulated
    if general.trajectory is None:
        assert fast.trajectory is None
        return
    assert set(fast.trajectory) == set(general.trajectory)
    for key in ("valid", "camera_step"):
        np.testing.assert_array_equal(fast.trajectory[key], general.trajectory[key], err_msg=key)
    np.testing.assert_allclose(fast.trajectory["theta"], general.trajectory["theta"], rtol=0, atol=1e-15)
    for key, atol in (("pose", pose_atol), ("move", pose_atol), ("image_error", image_atol)):
        assert fast.trajectory[key].shape == general.trajectory[key].shape, key
        np.testing.assert_allclose(fast.trajectory[key], general.trajectory[key], rtol=RTOL, atol=atol, err_msg=key)


def both_paths(scenario, p0, theta0, steps, chunk_size=7):
    general = run_batch(scenario, p0=p0, theta0=theta0, steps=steps, record=True, kernel="general")
    fast = run_batch(scenario, p0=p0, theta0=theta0, steps=steps, record=True, kernel="fast", chunk_size=chunk_size)
    return general, fast


CASES = [
    (name, policy, measurement, noise)
    for name in ("point_2d.yaml", "rod_3d.yaml")
    for policy in POLICIES
    for measurement in ("weak", "perspective")
    for noise in (0.0, 0.5)
]


@pytest.mark.filterwarnings("ignore:policy 'static'")
@pytest.mark.parametrize("name, policy, measurement, noise", CASES)
def test_fast_path_matches_the_general_path(name, policy, measurement, noise):
    scenario = load(
        name,
        [f"policy.name={policy}", f"camera.measurement={measurement}", f"camera.pixel_noise={noise}", "camera.seed=3"],
    )
    p0, theta0 = random_starts(scenario, SAMPLES)
    general, fast = both_paths(scenario, p0, theta0, NOISY_HORIZON if noise else HORIZON)
    assert_same_run(general, fast)


@pytest.mark.parametrize(
    "name, overrides",
    [
        (
            "rod_3d.yaml",
            [
                "camera.axis_offset=[0.01,-0.02]",
                "calibration.f_error=-0.1",
                "controller.lam=1.2",
                "policy.switch_period=3",
                "policy.first_subtask=slope",
            ],
        ),
        (
            "rod_3d.yaml",
            [
                "camera.measurement=perspective",
                "calibration.r_error=0.2",
                "policy.first_direction=-1",
                "task.alpha_d=-0.3",
                "task.beta_d=0.25",
                "task.rod_length=0.15",
                "task.pipe_length=0.05",
            ],
        ),
        (
            "point_2d.yaml",
            [
                "camera.axis_offset=[0.5,-0.3]",
                "camera.measurement=perspective",
                "controller.lam=0.9",
                "camera.r=15",
                "camera.pixel_noise=2.0",
            ],
        ),
    ],
)
def test_fast_path_matches_with_offsets_calibration_errors_and_gains(name, overrides):
    scenario = load(name, overrides)
    p0, theta0 = random_starts(scenario, SAMPLES)
    assert_same_run(*both_paths(scenario, p0, theta0, HORIZON))


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("rod_3d.yaml", []),
        ("rod_3d.yaml", ["policy.name=fixed_rotation", "camera.measurement=perspective"]),
        ("point_2d.yaml", []),
        ("point_2d.yaml", ["policy.name=time_sharing", "camera.measurement=perspective"]),
    ],
)
def test_long_runs_agree_on_convergence_steps_travel_and_final_pose(name, overrides):
    """The run's outcomes over the scenario's stop.max_steps (2000): every sample converges in
    both paths at the same step, with the same travel; the final poses are at round-off."""
    scenario = load(name, overrides)
    p0, theta0 = random_starts(scenario, SAMPLES)
    general = run_batch(scenario, p0=p0, theta0=theta0, kernel="general")
    fast = run_batch(scenario, p0=p0, theta0=theta0, kernel="fast")
    assert np.all(general.steps >= 0)
    assert_same_run(general, fast, pose_atol=1e-12)


def invalid_scenarios():
    """Batches in which some images are not valid: points and rods behind the camera (a
    pose error larger than the camera's radius), and rods whose image slope is undefined
    (alpha - alpha_d = 1e12: the rod is horizontal, its image's iy - iy0 below 1e-9 px)."""
    cases = []
    for measurement in ("weak", "perspective"):
        for policy in ("paper", "fixed_rotation"):
            for noise in (0.0, 0.5):
                overrides = [
                    f"camera.measurement={measurement}",
                    f"policy.name={policy}",
                    f"camera.pixel_noise={noise}",
                ]
                point = load("point_2d.yaml", overrides)
                p0, theta0 = random_starts(point, SAMPLES, scale=4.0)  # |X|, |Z| up to 28 m > r = 20 m
                cases.append((point, p0, theta0))
                rod = load("rod_3d.yaml", overrides)
                p0, theta0 = random_starts(rod, SAMPLES, scale=1.0)
                p0[::4, 2] = -0.6  # 0.6 m behind the goal: behind the camera for |theta| < ~0.9
                p0[1::8, 3] = 1e12  # horizontal: the slope is undefined (without noise)
                cases.append((rod, p0, theta0))
    return cases


@pytest.mark.parametrize("case", range(16))
def test_fast_path_matches_with_invalid_images(case):
    scenario, p0, theta0 = invalid_scenarios()[case]
    general, fast = both_paths(scenario, p0, theta0, 40)
    valid = general.trajectory["valid"]
    assert valid.any() and not valid.all()  # the batch mixes valid and invalid images
    assert_same_run(general, fast, image_atol=1e-7)


@pytest.mark.parametrize("measurement", ["weak", "perspective"])
@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.02, -0.01)])
def test_image_error_columns_match_the_projection(measurement, offset):
    """The kernels' E and valid against projection.rod_image_error / point_image_error, poses
    behind the camera and undefined slopes included."""
    rng = np.random.default_rng(11)
    count = 400
    for name in ("rod_3d.yaml", "point_2d.yaml"):
        scenario = load(name, [f"camera.measurement={measurement}", f"camera.axis_offset=[{offset[0]},{offset[1]}]"])
        constants = LoopConstants.from_scenario(scenario)
        task, camera = scenario.task, scenario.camera
        scale = 4.0 * np.abs(np.asarray(task.p0))  # the point: |X|, |Z| up to 28 m > r = 20 m
        q = task.goal_pose() + rng.uniform(-1.0, 1.0, (count, task.maths.pose_size)) * scale
        theta = rng.uniform(-np.pi, np.pi, count)
        noise = rng.standard_normal((count, task.maths.noise_size))
        if name == "rod_3d.yaml":
            q[::7, 2] = -0.6  # behind the camera for |theta| < ~0.9
            q[::10, 3] = 1e12  # horizontal rods
        columns = list(q.T)
        c, s = np.cos(theta), np.sin(theta)
        X_WC = camera_pose_in_world(theta, camera.r, camera.axis_offset)
        for pixel_noise in (None, noise):
            E, valid = task.image_error(q, X_WC, camera, pixel_noise)
            with np.errstate(all="ignore"):
                if name == "rod_3d.yaml":
                    direction = batch_columns.rod_direction_columns(columns)
                    *E_columns, valid_columns = batch_columns.rod_image_error_columns(
                        c, s, columns, direction, constants, pixel_noise
                    )
                else:
                    *E_columns, valid_columns = batch_columns.point_image_error_columns(
                        c, s, columns, constants, pixel_noise
                    )
            assert valid.any() and not valid.all()
            np.testing.assert_array_equal(valid_columns, valid)
            np.testing.assert_allclose(np.column_stack(E_columns), E, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "task, k, rank_tolerance, dropped",
    [
        (ROD_3D, 1714.0, 1e-9, ()),
        (POINT_2D, 40.0, 1e-9, ()),
        (ROD_3D, 1714.0, 0.5, (2,)),  # sigma 1 of the slope row is below 0.5 x 1714: dropped, as one SVD drops it
        (ROD_3D, 1e7, 1e-3, (2,)),  # the slope row below the tolerance
        (ROD_3D, 1e-7, 1e-3, (0, 1)),  # the position rows below it
    ],
)
def test_closed_form_controller_step_matches_the_pseudo_inverse(task, k, rank_tolerance, dropped):
    """dP = -lam pinv(J) E of the general controller (its rank decision included) against the
    closed form sum_i g_i E_i J_i^T / |J_i|^2."""
    controller = ControllerParameters(task=task, lam=0.3, k=k, rank_tolerance=rank_tolerance)
    gains = row_gains(controller)
    assert [i for i, g in enumerate(gains) if g == 0.0] == list(dropped)
    rng = np.random.default_rng(5)
    theta = rng.uniform(-np.pi, np.pi, 200)
    E = rng.standard_normal((200, task.error_size)) * np.where(np.arange(task.error_size) < 2, 100.0, 0.3)
    expected = controller.move(E, theta)
    move = np.column_stack(controller_move_columns(gains, list(E.T), np.cos(theta), np.sin(theta)))
    np.testing.assert_allclose(move, expected, rtol=1e-12, atol=1e-15 * np.max(np.abs(expected)))


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_chunks_and_noise_blocks_do_not_change_the_numbers(noise, monkeypatch):
    """Any chunk size, and the pixel noise drawn in blocks of one step, give the same numbers
    to the last bit (the noise stream is drawn as the general path draws it)."""
    scenario = load("rod_3d.yaml", [f"camera.pixel_noise={noise}", "camera.measurement=perspective"])
    p0, theta0 = random_starts(scenario, 101)
    reference = run_batch(scenario, p0=p0, theta0=theta0, steps=30, record=True, kernel="fast", chunk_size=10**6)
    monkeypatch.setattr(batch_kernels, "NOISE_BLOCK_BYTES", 1)
    for chunk_size in (1, 10, 64):
        result = run_batch(scenario, p0=p0, theta0=theta0, steps=30, record=True, kernel="fast", chunk_size=chunk_size)
        np.testing.assert_array_equal(result.steps, reference.steps)
        np.testing.assert_array_equal(result.travel, reference.travel)
        np.testing.assert_array_equal(result.final_pose, reference.final_pose)
        for key, value in reference.trajectory.items():
            np.testing.assert_array_equal(result.trajectory[key], value, err_msg=key)


def test_steps_per_block_fits_the_noise_budget():
    assert batch_kernels.steps_per_block(100, 10**6, 4, noisy=False, budget=1) == 100
    assert batch_kernels.steps_per_block(100, 1000, 4, noisy=True, budget=8 * 1000 * 4 * 7) == 7
    assert batch_kernels.steps_per_block(100, 10**6, 4, noisy=True, budget=1) == 1
    assert batch_kernels.chunk_bounds(10, 4) == [(0, 3), (3, 7), (7, 10)]  # ceil(10 / 4) chunks
    assert batch_kernels.chunk_bounds(0, 4) == []


def test_auto_dispatches_the_estimator_to_the_general_path():
    scenario = load("rod_3d_fewest_looks.yaml")
    p0, theta0 = random_starts(scenario, 3)
    auto = run_batch(scenario, p0=p0, theta0=theta0, steps=5, record=True)
    general = run_batch(scenario, p0=p0, theta0=theta0, steps=5, record=True, kernel="general")
    assert "estimate" in auto.trajectory
    for key, value in general.trajectory.items():
        np.testing.assert_array_equal(auto.trajectory[key], value, err_msg=key)
    with pytest.raises(ValueError, match="fast batch kernels do not apply: the multi-view estimator"):
        run_batch(scenario, p0=p0, steps=1, kernel="fast")
    with pytest.raises(ValueError, match="unknown kernel 'numba'"):
        run_batch(load("rod_3d.yaml"), steps=1, kernel="numba")


def test_auto_takes_the_fast_path_for_the_seed_loop(monkeypatch):
    calls = []
    original = batch_kernels.run_columns
    monkeypatch.setattr(batch_kernels, "run_columns", lambda *args, **kw: calls.append(1) or original(*args, **kw))
    result = run_batch(load("rod_3d.yaml"), steps=3)
    assert calls == [1] and result.final_pose.shape == (1, 5)


def test_zero_steps_and_an_empty_batch():
    scenario = load("point_2d.yaml", ["camera.pixel_noise=0.5"])
    for p0 in (np.zeros((2, 2)), np.zeros((0, 2))):
        general = run_batch(scenario, p0=p0, steps=0, kernel="general")
        fast = run_batch(scenario, p0=p0, steps=0, kernel="fast")
        assert_same_run(general, fast)
    fast = run_batch(scenario, p0=np.zeros((0, 2)), steps=4, record=True, kernel="fast")
    assert fast.final_pose.shape == (0, 2) and fast.trajectory["pose"].shape == (4, 0, 2)
