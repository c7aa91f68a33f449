"""Jacobians, null spaces, pseudo-inverse and the controller step, against independent checks."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from partial_servo.maths.frames import camera_pose_in_world
from partial_servo.maths.jacobians import (
    controller_step,
    numerical_rank,
    observed_projector,
    pinv,
    weak_jacobian_2d,
    weak_jacobian_3d,
    weak_null_space_2d,
    weak_null_space_3d,
)
from partial_servo.maths.projection import point_image_error, rod_image_error

F, R, ALPHA_D, BETA_D = 600.0, 0.35, 0.2, -0.1
GOAL = np.array([0.0, 0.0, 0.0, ALPHA_D, BETA_D])


def rod_E(P, theta, model="weak"):
    E, valid = rod_image_error(GOAL + P, camera_pose_in_world(theta, R), F, model, ALPHA_D, BETA_D, 0.1, 0.1)
    assert valid
    return E


def finite_difference(function, x, h=1e-6):
    columns = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = h
        columns.append((function(x + dx) - function(x - dx)) / (2 * h))
    return np.stack(columns, axis=-1)


@pytest.mark.parametrize("theta", [0.0, 0.4, -1.3, 2.9])
def test_weak_jacobian_3d_is_the_derivative_of_the_projection(theta, rng):
    P = rng.uniform(-1, 1, 5) * [0.05, 0.05, 0.05, 0.3, 0.3]
    J_fd = finite_difference(lambda x: rod_E(x, theta), P)
    np.testing.assert_allclose(J_fd, weak_jacobian_3d(theta, F / R), atol=1e-6)


@pytest.mark.parametrize("theta", [0.0, 0.4, -1.3])
def test_weak_jacobian_2d_is_the_derivative_of_the_projection(theta, rng):
    P = rng.uniform(-5, 5, 2)
    X_WC = camera_pose_in_world(theta, 20.0)
    J_fd = finite_difference(lambda x: point_image_error(x, X_WC, 800.0, "weak")[0], P)
    np.testing.assert_allclose(J_fd, weak_jacobian_2d(theta, 800.0 / 20.0), atol=1e-6)


def test_perspective_position_rows_equal_weak_at_the_goal():
    """At the goal w_H = r, so the perspective derivative of (ix, iy) w.r.t. (X, Y, Z) is J_weak's."""
    theta = 0.7
    J_fd = finite_difference(lambda x: rod_E(x, theta, "perspective"), np.zeros(5))
    np.testing.assert_allclose(J_fd[:2, :3], weak_jacobian_3d(theta, F / R)[:2, :3], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("theta", [0.0, 0.9, -2.2])
def test_null_spaces_are_orthonormal_and_annihilated(theta):
    for J, N in (
        (weak_jacobian_3d(theta, F / R), weak_null_space_3d(theta)),
        (weak_jacobian_2d(theta, 40.0), weak_null_space_2d(theta)),
    ):
        np.testing.assert_allclose(J @ N, 0.0, atol=1e-12)
        np.testing.assert_allclose(N.T @ N, np.eye(N.shape[1]), atol=1e-15)
        assert numerical_rank(J) + N.shape[1] == J.shape[1]


def test_pinv_satisfies_the_penrose_conditions_and_the_closed_form(rng):
    theta = 0.3
    J = weak_jacobian_3d(theta, F / R)
    Jp = pinv(J)
    np.testing.assert_allclose(J @ Jp @ J, J, atol=1e-9)
    np.testing.assert_allclose(Jp @ J @ Jp, Jp, atol=1e-12)
    np.testing.assert_allclose((J @ Jp).T, J @ Jp, atol=1e-12)
    np.testing.assert_allclose((Jp @ J).T, Jp @ J, atol=1e-12)
    np.testing.assert_allclose(J @ Jp, np.eye(3), atol=1e-12)
    c, s, k = np.cos(theta), np.sin(theta), F / R
    closed_form = np.array([[c / k, 0, 0], [0, 1 / k, 0], [s / k, 0, 0], [0, 0, c], [0, 0, s]])
    np.testing.assert_allclose(Jp, closed_form, atol=1e-15)
    np.testing.assert_allclose(Jp, np.linalg.pinv(J, rcond=1e-9), atol=1e-14)


def test_the_printed_eq9_is_not_the_pseudo_inverse():
    """SPEC sec. 3: the paper's printed eq. 9 has null-space entries in its second column.

    It is still a right inverse (J M = I, so the image error would still fall), but not the
    Moore-Penrose one: M J is not symmetric and every iy correction also moves (X, Z) along
    the unobserved direction (-s, c) by (r/f) iy."""
    theta, k = 0.5, F / R
    c, s = np.cos(theta), np.sin(theta)
    printed = np.array([[c / k, -s / k, 0], [0, 1 / k, 0], [s / k, c / k, 0], [0, 0, c], [0, 0, s]])
    N = weak_null_space_3d(theta)
    assert np.max(np.abs(N.T @ printed)) > 0.5 / k  # moves along the null space
    J = weak_jacobian_3d(theta, k)
    np.testing.assert_allclose(J @ printed, np.eye(3), atol=1e-12)
    assert not np.allclose(printed @ J, (printed @ J).T)
    assert not np.allclose(printed, pinv(J))
    np.testing.assert_allclose(N.T @ pinv(weak_jacobian_3d(theta, k)), 0.0, atol=1e-15)


def test_rank_tolerance_decides_the_rank_explicitly():
    J = np.array([[1.0, 0.0, 0.0], [0.0, 1e-7, 0.0]])
    assert numerical_rank(J, 1e-9) == 2 and numerical_rank(J, 1e-6) == 1
    np.testing.assert_allclose(pinv(J, 1e-6), [[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(pinv(J, 1e-9)[1, 1], 1e7)


def test_batched_pinv_matches_numpy_including_rank_deficient_entries(rng):
    J = rng.normal(size=(50, 3, 5))
    J[:5, 2] = 3.0 * J[:5, 0]
    np.testing.assert_allclose(pinv(J), np.linalg.pinv(J, rcond=1e-9), atol=1e-10)


def test_autodiff_pinv_matches_values_and_finite_differences():
    theta0 = 0.4
    theta = InitializeAutoDiff(np.array([theta0]))[0, 0]
    Jp = pinv(weak_jacobian_3d(theta, F / R))
    np.testing.assert_allclose(ExtractValue(Jp), pinv(weak_jacobian_3d(theta0, F / R)))
    gradient = ExtractGradient(Jp.reshape(-1)).reshape(5, 3)
    h = 1e-6
    fd = (pinv(weak_jacobian_3d(theta0 + h, F / R)) - pinv(weak_jacobian_3d(theta0 - h, F / R))) / (2 * h)
    np.testing.assert_allclose(gradient, fd, atol=1e-8)


def test_autodiff_pinv_refuses_rank_deficient_matrices():
    J = InitializeAutoDiff(np.array([1.0, 2.0]))
    J = np.array([[J[0, 0], J[1, 0]], [2 * J[0, 0], 2 * J[1, 0]]])
    with pytest.raises(ValueError, match="full row or column rank"):
        pinv(J)


@pytest.mark.parametrize("theta", [0.0, 1.1])
def test_controller_moves_orthogonally_to_the_null_space(theta, rng):
    E = rng.normal(size=3) * [50, 50, 0.1]
    dP = controller_step(weak_jacobian_3d(theta, F / R), E, 0.3)
    np.testing.assert_allclose(weak_null_space_3d(theta).T @ dP, 0.0, atol=1e-15)
    np.testing.assert_allclose(weak_jacobian_3d(theta, F / R) @ dP, -0.3 * E, atol=1e-9)


def test_observed_projector_is_an_orthogonal_projector():
    Pi = observed_projector(weak_jacobian_3d(0.8, F / R))
    np.testing.assert_allclose(Pi @ Pi, Pi, atol=1e-12)
    np.testing.assert_allclose(Pi, Pi.T, atol=1e-12)
    assert np.isclose(np.trace(Pi), 3.0)


poses = st.lists(st.floats(-0.2, 0.2), min_size=5, max_size=5)


@settings(max_examples=200, deadline=None)
@given(P=poses, theta=st.floats(-np.pi, np.pi), lam=st.floats(1e-3, 2.0 - 1e-3, exclude_max=True))
def test_a_weak_perspective_step_never_increases_the_pose_error(P, theta, lam):
    """For lam in (0, 2): |P + dP| <= |P| (relaxed projection, paper sec. 3.1)."""
    P = np.array(P)
    E = rod_E(P, theta)
    P_next = P + controller_step(weak_jacobian_3d(theta, F / R), E, lam)
    assert np.linalg.norm(P_next) <= np.linalg.norm(P) * (1 + 1e-9) + 1e-12
    # Only the observed part changes, by the factor (1 - lam); the null-space part is kept.
    N = weak_null_space_3d(theta)
    np.testing.assert_allclose(N.T @ P_next, N.T @ P, atol=1e-9)


def test_batched_pinv_drops_the_rows_a_single_svd_drops():
    """A batch follows the rank tolerance as one matrix does: with rank_tolerance 0.5 the rod's
    slope row (singular value 1 beside k = 1714) is dropped in both (the Gram route inverted it)."""
    thetas = np.linspace(-3.0, 3.0, 7)
    J = weak_jacobian_3d(thetas, 600.0 / 0.35)
    for tolerance in (1e-9, 0.5, 1e-3, 1e-4):
        batched = pinv(J, tolerance)
        for index in range(thetas.size):
            np.testing.assert_allclose(batched[index], pinv(J[index], tolerance), atol=1e-15)
    assert np.allclose(pinv(J, 0.5)[:, 3:, 2], 0.0) and not np.allclose(pinv(J, 1e-4)[:, 3:, 2], 0.0)
