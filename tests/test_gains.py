"""The adaptive gain (maths.gains), the IBVS command's velocity limit and smooth start
(maths.sequencing), against ViSP 3.5.0's numbers and independent computations."""

import math
import os
import re

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff

from partial_servo.maths import ibvs
from partial_servo.maths.gains import AdaptiveGain, adaptive_gain, gain_of, scaled_step
from partial_servo.maths.jacobians import ControllerParameters, controller_step, pinv
from partial_servo.maths.sequencing import VelocityShaping, saturate_velocity, smooth_start_velocity
from partial_servo.maths.tasks import ROD_3D
from partial_servo.pipeline import run
from partial_servo.scenario import ScenarioError, load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
IBVS = os.path.join(ROOT, "diagrams", "ibvs_4points.yaml")
ADAPTIVE = [
    "controller.gain=adaptive",
    "controller.gain_at_zero=4",
    "controller.gain_at_infinity=0.4",
    "controller.slope_at_zero=30",
]
SMOOTH = ["task.smooth_start=true", "task.smooth_start_rate=4"]
LIMIT = ["task.max_linear_velocity=0.1", "task.max_angular_velocity=0.2"]

# ViSP 3.5.0, bench/peers/ibvs_4pts_visp.cpp (docs/IBVS.md): the commands before |e| < 1e-4 and
# the first velocity (%.17g) with vpAdaptiveGain(4, 0.4, 30) per interaction; the velocity limit
# (--max-velocity 0.1,0.2: the first command, saturated); the smooth start (--continuous 4: its
# first command is zero, so the second, row 1 of its trajectory).
VISP_ADAPTIVE = {
    "current": (
        118,
        [0.008039804042116747, -0.035864834255220454, -0.051218298456666735,
         0.060198776375450264, 0.0009326354520153247, 0.4133684149202817],
    ),
    "desired": (
        129,
        [0.08547020893219444, -0.05611083294966768, 0.17230878015518067,
         -0.03049361295658212, -0.049144366272981854, 0.24908787098379057],
    ),
    "mean": (
        123,
        [0.15199648671861024, 0.0018902380147904337, 0.10791661274539648,
         0.0755774881753838, -0.12536997261718671, 0.3631234036814472],
    ),
}  # fmt: skip
VISP_LIMIT = (
    448,
    [0.003889897608005308, -0.017352479270646263, -0.024780944362449278,
     0.02912596812074267, 0.0004512369200705303, 0.2],
)  # fmt: skip
VISP_SMOOTH = (
    426,
    [0.0014834546891684241, -0.0066175563824000111, -0.009450482203141583,
     0.011107504191464251, 0.00017208409898166951, 0.076272171592152604],
)  # fmt: skip
VISP_ADAPTIVE_SMOOTH = (
    125,
    [0.0011887349631215204, -0.005302838502331729, -0.0075729435454004873,
     0.0089007629837444258, 0.00013789594421077073, 0.061119087591155863],
)  # fmt: skip


def velocities(record):
    return np.stack([record.extra[label] for label in ibvs.VELOCITY_LABELS], axis=1)


def test_the_adaptive_gain_has_its_three_defining_values():
    gain = AdaptiveGain(4.0, 0.4, 30.0)
    assert gain.value(0.0) == pytest.approx(4.0, abs=1e-15)
    assert gain.value(1e6) == pytest.approx(0.4, abs=1e-15)
    h = 1e-7
    assert (gain.value(h) - gain.value(0.0)) / h == pytest.approx(-30.0, rel=1e-5)
    x = np.linspace(0.0, 2.0, 50)
    assert np.all(np.diff(gain.value(x)) < 0.0) and gain.bounds == (0.4, 4.0)
    # Equal ends: a constant gain (ViSP sets the rate to 0), whatever the slope.
    assert AdaptiveGain(0.5, 0.5, 10.0).value(3.0) == 0.5
    # A gain rising away from the goal takes a negative slope, and stays between its ends.
    rising = adaptive_gain(0.2, 0.4, -3.0)
    values = rising.value(np.linspace(0.0, 10.0, 200))
    assert np.all(np.diff(values) >= 0.0) and values[0] == pytest.approx(0.2) and values[-1] == pytest.approx(0.4)
    # With a positive slope the same ends give ViSP's formula a gain that turns negative.
    assert AdaptiveGain(0.2, 0.4, 3.0).value(0.3) < 0.0


def test_the_gain_is_taken_at_the_infinity_norm_of_the_unscaled_step():
    # ViSP: lambda(e1), vpAdaptiveGain::operator()(vpColVector) -> value(e1.infinityNorm()).
    gain = AdaptiveGain(4.0, 0.4, 30.0)
    step = np.array([0.01, -0.3, 0.2])
    assert gain(step) == gain.value(0.3)
    np.testing.assert_array_equal(scaled_step(gain, step), -gain.value(0.3) * step)
    batch = np.array([[0.01, -0.3, 0.2], [0.0, 0.05, 0.0]])
    np.testing.assert_array_equal(gain_of(gain, batch)[:, 0], gain.value(np.array([0.3, 0.05])))
    assert gain_of(0.3, batch) == 0.3


def test_the_adaptive_gain_on_autodiff_has_the_chain_rule_derivative():
    gain = AdaptiveGain(4.0, 0.4, 30.0)
    step = InitializeAutoDiff(np.array([0.01, -0.3, 0.2]))[:, 0]
    value = gain(step)
    assert isinstance(value, AutoDiffXd)
    h = 1e-7
    slope = (gain.value(0.3 + h) - gain.value(0.3 - h)) / (2 * h)
    np.testing.assert_allclose(ExtractGradient(np.array([value]))[0], [0.0, -slope, 0.0], rtol=1e-6)


@pytest.mark.parametrize(
    "arguments, message",
    [
        ((0.0, 0.4, 30.0), "must be positive"),
        ((4.0, -0.4, 30.0), "must be positive"),
        ((4.0, 0.4, -1.0), "slope_at_zero must have the sign of gain_at_zero - gain_at_infinity"),
        ((0.2, 0.4, 3.0), "\\(0.2 - 0.4\\): < 0, or 0; with 3 lam\\(x\\) does not tend"),
        ((math.nan, 0.4, 30.0), "at_zero must be finite"),
    ],
)
def test_bad_adaptive_gains_are_refused(arguments, message):
    with pytest.raises(ValueError, match=message):
        adaptive_gain(*arguments)


def test_the_paper_law_with_an_adaptive_gain_on_every_path():
    gain = AdaptiveGain(1.2, 0.3, 5.0)
    law = ControllerParameters(task=ROD_3D, lam=0.3, k=600 / 0.35, gain=gain)
    E, theta = np.array([12.0, -3.0, 0.05]), 0.4
    J = ROD_3D.weak_jacobian(theta, law.k)
    step = pinv(J) @ E
    expected = -gain.value(np.max(np.abs(step))) * step
    np.testing.assert_allclose(law.move(E, theta), expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(law.float_move(E.tolist(), theta), expected, rtol=0, atol=1e-15)
    batch = law.move(np.stack([E, 2 * E]), np.array([theta, theta]))
    np.testing.assert_allclose(batch[1], -gain.value(2 * np.max(np.abs(step))) * 2 * step, atol=1e-15)
    # The constant law is the same function of lam as before.
    constant = ControllerParameters(task=ROD_3D, lam=0.3, k=law.k)
    np.testing.assert_array_equal(constant.move(E, theta), -0.3 * (pinv(J) @ E[:, None])[:, 0])
    np.testing.assert_array_equal(controller_step(J, E, 0.3), constant.move(E, theta))


@pytest.mark.parametrize("choice", sorted(VISP_ADAPTIVE))
def test_the_adaptive_gain_agrees_with_visp(choice):
    record = run(load_scenario(IBVS, [f"task.interaction={choice}", *ADAPTIVE]))
    steps, first = VISP_ADAPTIVE[choice]
    assert record.converged and record.steps == steps
    assert record.extra["err_norm"][steps] < 1e-4 <= np.min(record.extra["err_norm"][:steps])
    np.testing.assert_allclose(record.summary["first_velocity"], first, rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    "overrides, reference, row",
    [(LIMIT, VISP_LIMIT, 0), (SMOOTH, VISP_SMOOTH, 1), (ADAPTIVE + SMOOTH, VISP_ADAPTIVE_SMOOTH, 1)],
    ids=["velocity_limit", "smooth_start", "adaptive_smooth_start"],
)
def test_the_velocity_limit_and_the_smooth_start_agree_with_visp(overrides, reference, row):
    record = run(load_scenario(IBVS, overrides))
    steps, velocity = reference
    assert record.converged and record.steps == steps
    np.testing.assert_allclose(velocities(record)[row], velocity, rtol=0, atol=1e-14)


def test_the_smooth_start_starts_from_rest_and_becomes_the_classic_law():
    classic = run(load_scenario(IBVS))
    smooth = run(load_scenario(IBVS, SMOOTH))
    V, V0 = velocities(smooth), velocities(classic)
    assert np.all(V[0] == 0.0)
    # Rises monotonically at first, the command's jump gone: |V_1| is a small part of |V0_0|.
    assert np.linalg.norm(V[1]) < 0.2 * np.linalg.norm(V0[0])
    # Late in the run the decaying term is negligible: the classic law at the same pose.
    j = 300
    L = smooth.extra["jacobian"][j].reshape(8, 6)
    np.testing.assert_allclose(V[j], -0.5 * (pinv(L) @ smooth.image_error[j]), atol=1e-12)


def test_the_velocity_limit_scales_the_whole_command():
    V = np.array([0.3, -0.05, 0.1, 0.0, 0.4, -0.1])
    limited = saturate_velocity(V, 0.1, 0.2)
    np.testing.assert_allclose(limited, V * (0.1 / 0.3))  # the worst: vx at 3x its limit
    assert np.max(np.abs(limited[:3])) <= 0.1 + 1e-15 and np.max(np.abs(limited[3:])) <= 0.2
    np.testing.assert_array_equal(saturate_velocity(V, 0.0, 0.0), V)  # 0: no limit
    np.testing.assert_array_equal(saturate_velocity(V, 1.0, 1.0), V)
    # Through the diagram: every logged command within its limits.
    record = run(load_scenario(IBVS, LIMIT))
    assert np.max(np.abs(velocities(record)[:, :3])) <= 0.1 + 1e-15
    assert np.max(np.abs(velocities(record)[:, 3:])) <= 0.2 + 1e-15


def test_the_smooth_start_function():
    step, initial = np.array([0.2, -0.1]), np.array([0.4, 0.3])
    np.testing.assert_array_equal(smooth_start_velocity(0.5, initial, initial, 0.0, 4.0), 0.0 * initial)
    np.testing.assert_allclose(
        smooth_start_velocity(0.5, step, initial, 0.25, 4.0), -0.5 * (step - initial * math.exp(-1.0))
    )
    assert not VelocityShaping().active and VelocityShaping(smooth_start_rate=4.0).smooth_start


@pytest.mark.parametrize(
    "scenario, override, message",
    [
        ("point_2d.yaml", "controller.gain=fast", "controller.gain must be one of constant, adaptive"),
        ("point_2d.yaml", "controller.gain_at_zero=2.5", r"controller.gain_at_zero must lie in \(0, 2\)"),
        (
            "point_2d.yaml",
            "controller.gain_at_infinity=0",
            re.escape("controller.gain_at_infinity must lie in (0, 2); got 0.0"),
        ),
        ("point_2d.yaml", "controller.slope_at_zero=-1", "controller.slope_at_zero must have the sign of"),
        ("ibvs_4points.yaml", "controller.gain_at_zero=60", r"controller.gain_at_zero \* camera.period"),
        (
            "ibvs_4points.yaml",
            "task.max_linear_velocity=-1",
            re.escape("task.max_linear_velocity must lie in [0, 100]; got -1.0"),
        ),
        (
            "ibvs_4points.yaml",
            "task.smooth_start_rate=0",
            re.escape("task.smooth_start_rate must lie in (0, 1e4]; got 0"),
        ),
    ],
)
def test_bad_gain_and_shaping_keys_are_one_clear_line(scenario, override, message):
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(os.path.join(ROOT, "diagrams", scenario), [override])
    assert "\n" not in str(info.value)


def test_the_rod_task_with_an_adaptive_gain_converges_on_the_general_path():
    path = os.path.join(ROOT, "diagrams", "rod_3d.yaml")
    record = run(
        load_scenario(
            path, ["controller.gain=adaptive", "controller.gain_at_zero=0.9", "controller.gain_at_infinity=0.3"]
        )
    )
    assert record.converged
    move, E = record.move[0], record.image_error[0]
    law = record.scenario.controller_parameters()
    np.testing.assert_allclose(move, law.move(E, record.theta[0, 0]), atol=1e-15)


def test_the_estimating_controllers_fallback_takes_the_adaptive_gain():
    path = os.path.join(ROOT, "diagrams", "rod_3d_fewest_looks.yaml")
    record = run(load_scenario(path, ["controller.gain=adaptive", "controller.gain_at_zero=0.9"]))
    law = record.scenario.controller_parameters()
    fallback = np.flatnonzero(record.extra["law"][: record.steps] == 0)
    assert fallback.size and law.gain is not None
    for j in fallback:
        np.testing.assert_allclose(record.move[j], law.move(record.image_error[j], record.theta[j, 0]), atol=1e-15)


def test_analyse_refuses_the_adaptive_gain_with_its_linearisation():
    from partial_servo.analysis.study import analyse

    scenario = load_scenario(os.path.join(ROOT, "diagrams", "rod_3d.yaml"), ["controller.gain=adaptive"])
    with pytest.raises(ScenarioError, match="controller.lam=1.666") as info:
        analyse(scenario, quick=True, progress=False)
    assert "\n" not in str(info.value)
