"""Linearisation of the fewest-looks loop: the robot's pose together with the multi-view
estimator's state, by Drake's AD route on the whole diagram.

Operating point: the default run is simulated to the step where it converged; there the robot
is put at the goal (P = 0) and the estimate's mean at the goal (P_hat = 0), keeping the
estimator's calibration estimate and covariance as the run left them. At the goal E = 0 for any
r and f, so the innovation is zero and (P, x_hat) = (0, x_hat_cal) is a fixed point of the mean
dynamics; the covariance keeps evolving (each view shrinks it, the process noise grows it), so it
is a parameter of the linearisation here, as the camera angle is of the paper's.

One period maps (P, x_hat^-) to (P', x_hat^-') with, to first order (K the Kalman gain of this
view, H_P, H_c the measurement Jacobian's pose and calibration columns at the truth, H at the
estimate):

    x_hat^+ = x_hat^- + K (H_P P - H x_hat^- + ...)           the image fused
    P'      = P - lam_e x_hat^+[:p]                          the estimating law (confident)
    x_hat^-' = x_hat^+ + (dP, 0, 0)                          the prediction

so in the coordinates (P, e = x_hat^- - (P, c)) the pose mode is 1 - lam_e (zero for lam_e = 1:
one look removes the error the estimate knows) and the error modes are those of I - K H, below 1
while the views bring information. With the paper's law instead (the fallback, not confident),
the pose block is the paper's I - lam pinv(J) J, marginally stable along J's null space, and the
estimator's modes decouple from it: the fallback runs the paper's loop exactly, Theorem 1 and all.
"""

import numpy as np
from pydrake.systems.analysis import Simulator

from partial_servo.analysis.linearization import one_period_jacobian
from partial_servo.pipeline import build, run
from partial_servo.scenario import variant


def _eig(matrix):
    eig = np.linalg.eigvals(matrix)
    eig = eig[np.lexsort((np.imag(eig), np.abs(eig)))]
    return [float(v) for v in np.real(eig)], [float(v) for v in np.imag(eig)]


def operating_context(scenario, steps):
    """The built diagram and a context at the goal with the estimator as the run left it after
    ``steps`` looks (robot at the goal, the estimate's mean at the goal)."""
    built = build(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    simulator.AdvanceTo(steps * scenario.camera.period)
    p = scenario.task.maths.pose_size
    robot = built.systems["robot"].GetMyMutableContextFromRoot(context)
    robot.SetDiscreteState(scenario.task.goal_pose())
    estimator = built.systems["estimator"].GetMyMutableContextFromRoot(context)
    state = estimator.get_discrete_state_vector().CopyToVector()
    state[:p] = 0.0
    estimator.SetDiscreteState(state)
    return built, context


def mean_block(jacobian, blocks, pose_size):
    """Rows and columns of the robot's pose and the estimate's mean (P_hat, rho, phi)."""
    named = dict(blocks)
    robot, estimator = named["robot"], named["estimator"]
    indices = np.r_[robot.start : robot.stop, estimator.start : estimator.start + pose_size + 2]
    return jacobian[np.ix_(indices, indices)], indices


def linearize_at(scenario, steps):
    """{eig, eig_imag, A (the pose-and-mean block), law, state_blocks} at the operating point."""
    built, context = operating_context(scenario, steps)
    jacobian, _, blocks = one_period_jacobian(built.diagram, context)
    p = scenario.task.maths.pose_size
    A, _ = mean_block(jacobian, blocks, p)
    controller = built.systems["controller"]
    law = None
    if controller.HasOutputPort("law"):
        law = int(controller.GetOutputPort("law").Eval(controller.GetMyContextFromRoot(context))[0])
    eig, eig_imag = _eig(A)
    named = dict(blocks)
    estimator = named["estimator"]
    covariance = slice(estimator.start + p + 2, estimator.stop - 1)
    cov_eig, _ = _eig(jacobian[covariance, covariance])
    return {
        "A": A.tolist(),
        "eig": eig,
        "eig_imag": eig_imag,
        "covariance_block_spectral_radius": float(np.max(np.abs(cov_eig))),
        "law": {None: "seed (no estimating controller)", 0: "seed (fallback)", 1: "estimate"}[law],
        "state_blocks": {name: [s.start, s.stop] for name, s in blocks},
    }


def estimating_study(scenario):
    """The linearised fewest-looks loop at the goal, with the estimating law and with the
    fallback (the estimate never trusted), and the default run's looks."""
    record = run(scenario)
    steps = max(record.steps, 2)
    p = scenario.task.maths.pose_size
    result = {
        "looks": int(record.steps),
        "converged": bool(record.converged),
        "state": [f"P_{label}" for label in scenario.task.maths.pose_labels]
        + [f"Phat_{label}" for label in scenario.task.maths.pose_labels]
        + ["rho", "phi"],
        "lam_estimate": scenario.controller.lam_estimate,
        "lam": scenario.controller.lam,
    }
    result["estimating"] = linearize_at(scenario, steps)
    never = variant(scenario, {"estimator.confident_std": 1e-9})
    result["fallback"] = linearize_at(never, steps)
    result["pose_size"] = p
    return result
