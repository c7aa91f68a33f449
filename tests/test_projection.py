"""Projection: weak perspective equals paper eq. 8 exactly; perspective tends to it; validity."""

import numpy as np
import pytest

from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.maths.jacobians import weak_jacobian_2d, weak_jacobian_3d
from partial_servo.maths.projection import (
    check_measurement_model,
    image_slope,
    point_image_error,
    rod_endpoints,
    rod_image_error,
)

F, R = 600.0, 0.35
ALPHA_D, BETA_D = 0.2, -0.1


def rod_error(q, theta, model="weak", r=R, noise=None):
    return rod_image_error(q, camera_pose_in_world(theta, r), F, model, ALPHA_D, BETA_D, 0.1, 0.1, noise=noise)


def random_rod_pose(rng):
    P = rng.uniform(-1, 1, 5) * [0.05, 0.05, 0.05, 0.5, 0.5]
    return P + [0.0, 0.0, 0.0, ALPHA_D, BETA_D], P


def test_weak_rod_error_is_exactly_J_times_P(rng):
    """The paper's eq. 8: under weak perspective E = J P holds exactly, not only to first order."""
    for _ in range(20):
        q, P = random_rod_pose(rng)
        theta = rng.uniform(-np.pi, np.pi)
        E, valid = rod_error(q, theta)
        assert valid
        np.testing.assert_allclose(E, weak_jacobian_3d(theta, F / R) @ P, atol=1e-9)


def test_weak_point_error_is_exactly_J_times_P(rng):
    for _ in range(20):
        P = rng.uniform(-10, 10, 2)
        theta = rng.uniform(-np.pi, np.pi)
        E, valid = point_image_error(P, camera_pose_in_world(theta, 20.0), 800.0, "weak")
        assert valid
        np.testing.assert_allclose(E, weak_jacobian_2d(theta, 800.0 / 20.0) @ P, atol=1e-9)


def test_weak_slope_is_alpha_cos_plus_beta_sin(rng):
    for _ in range(10):
        q, _ = random_rod_pose(rng)
        theta = rng.uniform(-np.pi, np.pi)
        X_WC = camera_pose_in_world(theta, R)
        E, _ = rod_error(q, theta)
        E_pipe = ALPHA_D * np.cos(theta) + BETA_D * np.sin(theta)
        assert np.isclose(E[2] + E_pipe, q[3] * np.cos(theta) + q[4] * np.sin(theta))
        del X_WC


def test_perspective_tends_to_weak_for_a_distant_camera(rng):
    q, _ = random_rod_pose(rng)
    gaps = []
    for r in (1.0, 10.0, 100.0):
        # Keep f / r fixed so the weak image does not change with r.
        E_weak, _ = rod_image_error(q, camera_pose_in_world(0.4, r), F * r / R, "weak", ALPHA_D, BETA_D, 0.1, 0.1)
        E_pers, _ = rod_image_error(
            q, camera_pose_in_world(0.4, r), F * r / R, "perspective", ALPHA_D, BETA_D, 0.1, 0.1
        )
        gaps.append(np.max(np.abs(E_pers - E_weak) / (np.abs(E_weak) + 1e-3)))
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 0.01


def test_rod_endpoints_have_the_rod_length_and_direction():
    q = np.array([0.01, 0.02, 0.03, 0.5, -0.25])
    lower, upper = rod_endpoints(q, 0.2)
    assert np.isclose(np.linalg.norm(upper - lower), 0.2)
    direction = (upper - lower) / 0.2
    np.testing.assert_allclose(direction / direction[1], [0.5, 1.0, -0.25])


def test_image_slope_eq7():
    assert image_slope(np.array([3.0, 1.0]), np.array([1.0, 5.0])) == pytest.approx(-0.5)


def test_point_behind_the_perspective_camera_is_not_valid():
    E, valid = point_image_error(np.array([0.0, -30.0]), camera_pose_in_world(0.0, 20.0), 800.0, "perspective")
    assert not valid and np.all(E == 0.0)


def test_horizontal_rod_in_the_image_is_not_valid_and_gives_no_nan():
    # A rod along x_T (alpha huge) seen from theta = 0 is horizontal in the image.
    q = np.array([0.0, 0.05, 0.0, 1e12, 0.0])
    E, valid = rod_error(q, 0.0)
    assert not valid
    assert np.all(np.isfinite(E))


def test_noise_moves_the_rod_image():
    q, _ = random_rod_pose(np.random.default_rng(3))
    E0, _ = rod_error(q, 0.3)
    E1, _ = rod_error(q, 0.3, noise=np.array([1.0, 0.0, 1.0, 0.0]))
    assert np.isclose(E1[0] - E0[0], 1.0)  # the lower endpoint moved 1 px in ix
    assert np.isclose(E1[2], E0[2], atol=1e-12)  # both endpoints shifted equally: same slope


def test_unknown_model_is_rejected():
    with pytest.raises(ValueError, match="unknown measurement model"):
        check_measurement_model("orthographic")


def test_projection_runs_on_autodiff_and_its_gradient_is_J_weak():
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

    P = np.array([0.01, -0.02, 0.03, 0.1, -0.05])
    q = InitializeAutoDiff(P + [0.0, 0.0, 0.0, ALPHA_D, BETA_D])[:, 0]
    E, valid = rod_image_error(q, camera_pose_in_world(0.6, R), F, "weak", ALPHA_D, BETA_D, 0.1, 0.1)
    assert valid
    np.testing.assert_allclose(ExtractGradient(E), weak_jacobian_3d(0.6, F / R), atol=1e-9)
    np.testing.assert_allclose(ExtractValue(E)[:, 0], weak_jacobian_3d(0.6, F / R) @ P, atol=1e-9)
