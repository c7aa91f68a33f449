"""The secondary task in the null space of the primary one (maths.redundancy): the classical
projector and the large projection operator, their switch, and joint-limit avoidance."""

import numpy as np
import pytest

from partial_servo.maths.redundancy import (
    classical_projector,
    joint_limit_gradient,
    joint_limit_margins,
    joint_limit_motion,
    large_projector,
    projector,
    projector_switch,
    secondary_task_step,
    switched_projector,
)


@pytest.fixture
def rng():
    return np.random.default_rng(22)


def planar_arm(q, lengths=(0.5, 0.4, 0.3)):
    """The end of a planar 3-link arm (2,) and its Jacobian (2, 3): a 2-D task, one redundant joint."""
    angles = np.cumsum(q)
    p = np.array([np.sum(lengths * np.cos(angles)), np.sum(lengths * np.sin(angles))])
    J = np.zeros((2, 3))
    for i in range(3):
        J[0, i] = -np.sum(lengths[i:] * np.sin(angles[i:]))
        J[1, i] = np.sum(lengths[i:] * np.cos(angles[i:]))
    return p, J


def test_the_classical_projector_leaves_the_primary_error_unchanged(rng):
    J, g = rng.normal(size=(3, 6)), rng.normal(size=6)
    P = classical_projector(J)
    np.testing.assert_allclose(J @ P @ g, 0.0, atol=1e-12)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    assert np.linalg.matrix_rank(P) == 3
    # Full column rank: nothing is free.
    np.testing.assert_allclose(classical_projector(rng.normal(size=(6, 6))), 0.0, atol=1e-10)


def test_the_large_projector_keeps_the_error_norm_and_frees_more(rng):
    J, e, g = rng.normal(size=(6, 6)), rng.normal(size=6), rng.normal(size=6)
    P = large_projector(J, e)
    # d|e|^2 = 2 e^T J dq: zero for a secondary motion P g, though e itself changes.
    assert abs(e @ J @ P @ g) < 1e-12 * np.linalg.norm(g)
    assert np.linalg.norm(J @ P @ g) > 0.1
    assert np.linalg.matrix_rank(P) == 5  # n - 1, where the classical projector is empty
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    with pytest.raises(ValueError, match="undefined where J\\^T e = 0"):
        large_projector(J, np.zeros(6))


def test_the_switch_between_the_projectors():
    # ViSP's computeProjectionOperators: e0 = 0.1, e1 = 0.7, a sigmoid between.
    assert projector_switch(0.05) == 0.0 and projector_switch(0.8) == 1.0
    assert projector_switch(0.4) == pytest.approx(0.5)
    assert projector_switch(0.1) == pytest.approx(1 / (1 + np.exp(6)))
    assert projector_switch(0.7) == pytest.approx(1 / (1 + np.exp(-6)))
    values = [projector_switch(x) for x in np.linspace(0.1, 0.7, 30)]
    assert np.all(np.diff(values) > 0.0)
    J = np.random.default_rng(1).normal(size=(3, 6))
    e = np.array([0.03, 0.02, -0.01])  # |e| < e0: the classical projector, defined at e = 0 too
    np.testing.assert_array_equal(switched_projector(J, e), classical_projector(J))
    np.testing.assert_array_equal(switched_projector(J, np.zeros(3)), classical_projector(J))
    far = 10 * e / np.linalg.norm(e)
    np.testing.assert_allclose(switched_projector(J, far), large_projector(J, far), atol=1e-15)
    middle = 0.4 * e / np.linalg.norm(e)
    np.testing.assert_allclose(
        switched_projector(J, middle), 0.5 * large_projector(J, middle) + 0.5 * classical_projector(J), atol=1e-12
    )


@pytest.mark.parametrize("kind", ["classical", "large"])
def test_the_secondary_motion_changes_the_primary_error_only_to_second_order(kind):
    # On the planar arm's nonlinear task: |e(q + h P g)| - |e(q)| is O(h^2) (large: the norm;
    # classical: e itself).
    q, target = np.array([0.3, 0.8, -0.4]), np.array([0.2, 0.7])
    g = np.array([0.0, 0.0, 1.0])
    p, J = planar_arm(q)
    e = p - target
    P = projector(J, e, kind)
    changes = []
    for h in (1e-2, 1e-3):
        e_moved = planar_arm(q + h * (P @ g))[0] - target
        changes.append(
            np.linalg.norm(e_moved - e) if kind == "classical" else abs(np.linalg.norm(e_moved) - np.linalg.norm(e))
        )
    assert changes[1] < 0.02 * changes[0]  # ~ h^2: a tenth of h, a hundredth of the change
    dq = secondary_task_step(J, e, 0.5, g, kind)
    np.testing.assert_allclose(J @ dq, J @ (-0.5 * np.linalg.pinv(J) @ e) + J @ P @ g, atol=1e-14)


def test_joint_limit_gradient_is_zero_away_from_the_limits_and_points_away():
    lower, upper = np.array([-2.0, -2.0, -1.0]), np.array([2.0, 2.0, 1.0])
    np.testing.assert_array_equal(joint_limit_gradient(np.array([0.0, 1.5, -0.5]), lower, upper, 0.1), 0.0)
    g = joint_limit_gradient(np.array([1.9, -1.95, 0.0]), lower, upper, 0.1)
    assert g[0] < 0.0 < g[1] and g[2] == 0.0
    np.testing.assert_allclose(g[:2], [-(1.9 - 1.6), 1.95 - 1.6])
    np.testing.assert_allclose(joint_limit_margins([1.9, -1.95, 0.0], lower, upper), [0.1, 0.05, 1.0])


def test_joint_limit_motion_is_in_the_null_space_and_undoes_the_depth():
    lower, upper = np.array([-3.0, -3.0, -0.9]), np.array([3.0, 3.0, 0.9])
    q = np.array([0.0, 0.3, 0.85])  # joint 3 0.11 rad inside its upper zone (edge 0.72)
    _, J = planar_arm(q)
    P = classical_projector(J)
    g = joint_limit_motion(q, lower, upper, P, activation=0.1, gain=0.5, damping=0.0)
    np.testing.assert_allclose(J @ g, 0.0, atol=1e-14)  # the task does not see it
    np.testing.assert_allclose(g[2], -0.5 * (0.85 - 0.72), rtol=1e-12)  # half the depth undone
    np.testing.assert_array_equal(joint_limit_motion(np.zeros(3), lower, upper, P), 0.0)
    # Where the null space cannot move the joint at all, nothing moves (the damping).
    stuck = np.diag([1.0, 1.0, 0.0])
    np.testing.assert_allclose(joint_limit_motion(q, lower, upper, stuck), 0.0, atol=1e-15)
    # A primary step that drives the joint deeper is cancelled as well; one that moves it out is not.
    deeper = joint_limit_motion(q, lower, upper, P, 0.1, 0.5, 0.0, primary=np.array([0.0, 0.0, 0.02]))
    np.testing.assert_allclose(deeper[2], -0.5 * (0.85 - 0.72) - 0.02, rtol=1e-12)
    outwards = joint_limit_motion(q, lower, upper, P, 0.1, 0.5, 0.0, primary=np.array([0.0, 0.0, -0.02]))
    np.testing.assert_allclose(outwards, g, rtol=1e-12)


def test_joint_limit_avoidance_on_a_redundant_arm_keeps_the_task_and_the_limit():
    # A planar arm reaching a target whose minimum-norm path drives joint 3 past 0.9 rad; with the
    # avoidance in the null space it reaches the same target with joint 3 inside its limits.
    lower, upper = np.array([-3.0, -3.0, -0.9]), np.array([3.0, 3.0, 0.9])
    target = np.array([0.35, 0.75])

    def reach(secondary):
        q, smallest = np.array([0.0, 0.3, 0.85]), np.inf
        for _ in range(300):
            p, J = planar_arm(q)
            q = q + secondary_task_step(J, p - target, 0.2, secondary(q, J, -0.2 * np.linalg.pinv(J) @ (p - target)))
            smallest = min(smallest, float(np.min(joint_limit_margins(q, lower, upper))))
        return q, smallest

    q_plain, margin_plain = reach(lambda q, J, primary: np.zeros(3))
    q_gradient, margin_gradient = reach(lambda q, J, primary: 5.0 * joint_limit_gradient(q, lower, upper, 0.1))
    q_newton, margin_newton = reach(
        lambda q, J, primary: joint_limit_motion(q, lower, upper, classical_projector(J), primary=primary)
    )
    assert margin_plain < -0.4  # the minimum-norm path takes joint 3 past its limit
    assert margin_gradient > 0.0 and margin_newton > 0.0
    for q in (q_plain, q_gradient, q_newton):
        np.testing.assert_allclose(planar_arm(q)[0], target, atol=1e-9)


def test_a_wrong_sized_secondary_motion_is_refused():
    with pytest.raises(ValueError, match="g must have 3 entries"):
        secondary_task_step(np.eye(2, 3), np.zeros(2), 0.5, np.zeros(2))
    with pytest.raises(ValueError, match="unknown projector"):
        projector(np.eye(2, 3), np.zeros(2), "wide")


def test_the_one_view_null_space_is_not_free_the_whole_tasks_is():
    # The paper's 2-D task: a secondary motion in one view's null space is motion along exactly
    # what that view cannot see; the later views see it as error and the pose never converges.
    # The same secondary motion projected on the whole task's null space (here empty: two views
    # 0.2 rad apart observe the whole pose) changes nothing, and the pose converges.
    from partial_servo.maths.jacobians import weak_jacobian_2d

    k, lam, step = 600 / 0.35, 0.5, 0.2
    g = np.array([0.002, 0.0])  # 2 mm per look, e.g. a secondary objective's pull

    def final_error(projector_of):
        P, theta = np.array([0.05, -0.03]), 0.0
        for _ in range(400):
            J = weak_jacobian_2d(theta, k)
            whole = np.vstack([J, weak_jacobian_2d(theta + step, k)])
            P = P - lam * (np.linalg.pinv(J) @ (J @ P)) + classical_projector(projector_of(J, whole)) @ g
            theta += step
        return np.linalg.norm(P)

    assert final_error(lambda view, whole: whole) < 1e-9
    assert final_error(lambda view, whole: view) > 1e-3
