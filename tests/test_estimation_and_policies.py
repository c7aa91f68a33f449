"""The paper's eqs. 5-6 (the unobserved component) and the camera policies."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from partial_servo.maths.camera_policies import PolicyParameters, active_subtask, camera_step, check_policy
from partial_servo.maths.tasks import POINT_2D, ROD_3D
from partial_servo.maths.unobserved import error_from_components, estimate_unobserved


def components(P, theta):
    c, s = np.cos(theta), np.sin(theta)
    return c * P[0] + s * P[1], -s * P[0] + c * P[1]


@settings(max_examples=200, deadline=None)
@given(
    P=st.lists(st.floats(-10, 10), min_size=2, max_size=2),
    move=st.lists(st.floats(-3, 3), min_size=2, max_size=2),
    theta_prev=st.floats(-3, 3),
    turn=st.floats(0.05, 2.5),
    sign=st.sampled_from([-1.0, 1.0]),
)
def test_two_images_and_a_known_move_recover_the_unobserved_component(P, move, theta_prev, turn, sign):
    P_prev, move = np.array(P), np.array(move)
    theta_now = theta_prev + sign * turn
    P_now = P_prev + move
    cx_prev, _ = components(P_prev, theta_prev)
    cx_now, cz_now = components(P_now, theta_now)
    estimate, valid = estimate_unobserved(cx_prev, cx_now, theta_prev, theta_now, move)
    assert valid
    assert estimate == pytest.approx(cz_now, abs=1e-7 * (1 + np.abs(P_prev).max() / np.sin(turn)))
    np.testing.assert_allclose(error_from_components(cx_now, estimate, theta_now), P_now, atol=1e-6 / np.sin(turn))


def test_general_estimator_reduces_to_seed_eq_6():
    """The paper's eq. 6 with the controller's move dP = -d u_prev (d = lam cX_prev), metres throughout."""
    rng = np.random.default_rng(0)
    for _ in range(10):
        P = rng.uniform(-5, 5, 2)
        theta_prev, turn, lam = rng.uniform(-3, 3), 0.2, 0.3
        cx_prev, _ = components(P, theta_prev)
        d = lam * cx_prev
        move = -d * np.array([np.cos(theta_prev), np.sin(theta_prev)])
        cx_now, _ = components(P + move, theta_prev + turn)
        seed_eq6 = (d - cx_prev) / np.sin(turn) + np.cos(turn) / np.sin(turn) * cx_now
        general, _ = estimate_unobserved(cx_prev, cx_now, theta_prev, theta_prev + turn, move)
        assert general == pytest.approx(seed_eq6)


def test_no_estimate_without_a_camera_turn():
    estimate, valid = estimate_unobserved(1.0, 0.5, 0.3, 0.3, np.zeros(2))
    assert not valid and estimate == 0.0


@settings(max_examples=200, deadline=None)
@given(
    P=st.lists(st.floats(-10, 10), min_size=2, max_size=2),
    move=st.lists(st.floats(-3, 3), min_size=2, max_size=2),
    theta_prev=st.floats(-3, 3),
    turn=st.floats(0.05, 1.0),
    sign=st.sampled_from([-1.0, 1.0]),
    previous_direction=st.sampled_from([-1.0, 1.0]),
)
def test_paper_rule_turns_the_optical_axis_towards_the_error_perpendicular(
    P, move, theta_prev, turn, sign, previous_direction
):
    """The paper policy (camera_policies.camera_step), fed only the two images' ix and the known
    move, turns the camera by camera_step * sign(cX cZ) of the true error (the sign rule of paper
    sec. 4.1.3, theta of eq. 11); a small enough step then reduces the angle between the error
    and the cX axis. The true components come from the pose directly, not from the project."""
    k = 40.0
    P_prev, move = np.array(P), np.array(move)
    theta_now = theta_prev + sign * turn
    P_now = P_prev + move
    cx, cz = components(P_now, theta_now)
    assume(abs(cx) > 1e-2 and abs(cz) > 1e-2)
    E_prev = np.array([k * components(P_prev, theta_prev)[0]])
    E_now = np.array([k * cx])
    small = 0.01 * min(1.0, abs(np.arctan(cz / cx)))
    params = PolicyParameters("paper", small, k=k)
    step, direction = camera_step(
        params, POINT_2D, 1, True, previous_direction, E_prev, E_now, theta_prev, theta_now, move
    )
    assert direction == np.sign(cx * cz)
    assert step == pytest.approx(small * np.sign(cx * cz))
    cx2, cz2 = components(P_now, theta_now + step)
    assert abs(cz2) / np.hypot(cx2, cz2) < abs(cz) / np.hypot(cx, cz)
    # Without a previous image the policy keeps the previous direction.
    kept, _ = camera_step(params, POINT_2D, 1, False, previous_direction, E_prev, E_now, theta_prev, theta_now, move)
    assert kept == pytest.approx(small * previous_direction)


def memory(E_prev, theta_prev, move):
    return dict(E_prev=np.array(E_prev), theta_prev=theta_prev, move_since_prev=np.array(move))


def test_policies_first_step_static_and_fixed():
    paper = PolicyParameters("paper", 0.2, first_direction=-1.0, k=1.0)
    step, direction = camera_step(paper, POINT_2D, 0, False, -1.0, np.zeros(1), np.array([3.0]), 0.0, 0.0, np.zeros(2))
    assert step == pytest.approx(-0.2) and direction == -1.0
    static = PolicyParameters("static", 0.2)
    assert camera_step(static, POINT_2D, 5, True, 1.0, np.ones(1), np.ones(1), 0.0, 0.2, np.zeros(2))[0] == 0.0
    fixed = PolicyParameters("fixed_rotation", 0.3, first_direction=1.0)
    assert camera_step(fixed, POINT_2D, 5, True, -1.0, np.ones(1), np.ones(1), 0.0, 0.2, np.zeros(2))[
        0
    ] == pytest.approx(0.3)


def test_paper_policy_follows_sign_of_cx_cz():
    k = 40.0
    P, theta_prev, theta_now = np.array([2.0, 3.0]), 0.0, 0.2
    move = np.zeros(2)
    E_prev = [k * components(P, theta_prev)[0]]
    cx, cz = components(P, theta_now)
    E_now = [k * cx]
    params = PolicyParameters("paper", 0.2, k=k)
    step, _ = camera_step(
        params, POINT_2D, 1, True, -1.0, np.array(E_prev), np.array(E_now), theta_prev, theta_now, move
    )
    assert step == pytest.approx(0.2 * np.sign(cx * cz))


def test_time_sharing_alternates_its_target_every_switch_period():
    params = PolicyParameters("time_sharing", 0.2, switch_period=10, first_subtask=0)
    targets = active_subtask(params, np.arange(40), 2)
    np.testing.assert_array_equal(targets, [0] * 10 + [1] * 10 + [0] * 10 + [1] * 10)
    params = PolicyParameters("time_sharing", 0.2, switch_period=3, first_subtask=1)
    np.testing.assert_array_equal(active_subtask(params, np.arange(6), 2), [1, 1, 1, 0, 0, 0])


def test_time_sharing_uses_the_slope_subtask_when_it_is_the_target():
    # Endpoint and slope errors that ask for opposite directions.
    k, theta_prev, theta_now = 1000.0, 0.0, 0.2
    P = np.array([0.02, 0.0, 0.03, 0.3, -0.2])  # endpoint: cX cZ > 0 at theta 0.2 ; slope: < 0

    def E(theta):
        c, s = np.cos(theta), np.sin(theta)
        return np.array([k * (P[0] * c + P[2] * s), k * P[1], P[3] * c + P[4] * s])

    directions = []
    for first in (0, 1):
        params = PolicyParameters("time_sharing", 0.2, switch_period=10, first_subtask=first, k=k)
        step, _ = camera_step(
            params, ROD_3D, 1, True, 1.0, E(theta_prev), E(theta_now), theta_prev, theta_now, np.zeros(5)
        )
        directions.append(np.sign(step))
    endpoint = np.sign(np.prod(components(P[[0, 2]], theta_now)))
    slope = np.sign(np.prod(components(P[[3, 4]], theta_now)))
    assert endpoint != slope
    assert directions == [endpoint, slope]


def test_unknown_policy_is_rejected():
    with pytest.raises(ValueError, match="unknown camera policy"):
        check_policy("random_walk")
