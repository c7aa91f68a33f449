"""Rough calibration (paper sec. 5): how wrong r, f and a turntable-axis offset change the gain.

Under weak perspective the controller with beliefs k_hat = f_hat / r_hat applies
pinv(J(k_hat)) to E = J(k) P: on the position directions (ix, iy) the step removes the fraction

    lam_eff = lam * k / k_hat = lam * (1 + r_error) / (1 + f_error)

of the observed error, on the slope direction still lam (the slope does not scale with f / r).
Theorem 1 needs every relaxation in (0, 2), so the predicted stable range of the error ratio
rho = k / k_hat is 0 < rho < 2 / lam. An axis offset o moves the goal off the optical axis and
changes its depth to r - n(theta) . o (n the horizontal optical-axis direction), so lam_eff
varies with theta between lam r / (r + |o|) and lam r / (r - |o|).

Here lam_eff is read off Drake's linearisation: the eigenvalues of I - A(theta) on the observed
directions.
"""

import numpy as np

from partial_servo.analysis.linearization import FixedCameraLinearizer
from partial_servo.pipeline import run
from partial_servo.scenario import variant


def effective_gains(scenario, theta):
    """The non-zero eigenvalues of I - A(theta) at the goal (the effective gains), sorted."""
    A = FixedCameraLinearizer(scenario).A(theta)
    gains = np.sort(np.real(np.linalg.eigvals(np.eye(A.shape[0]) - A)))
    return gains[np.abs(gains) > 1e-9]


def position_gain(scenario, theta):
    """The largest eigenvalue of the position block of I - A(theta): the gain on (X, Y, Z)."""
    columns = scenario.task.maths.position_size
    A = FixedCameraLinearizer(scenario).A(theta)
    return float(np.max(np.real(np.linalg.eigvals(np.eye(columns) - A[:columns, :columns]))))


def predicted_position_gain(lam, r_error, f_error):
    """lam * k / k_hat for the controller's relative errors of r and f."""
    return lam * (1.0 + r_error) / (1.0 + f_error)


def stable_ratio_limit(lam):
    """The largest k / k_hat for which the position loop still converges: 2 / lam."""
    return 2.0 / lam


def _position_error(scenario, pose_error):
    return float(np.linalg.norm(pose_error[: scenario.task.maths.position_size]))


def calibration_study(scenario, ratios, steps=600):
    """For each error ratio rho = k / k_hat (set through r_error = rho - 1): the gains from
    linearisation, the prediction, and what the kinematic diagram does in ``steps`` steps
    (``decays``: the final position error is below a tenth of the initial one)."""
    lam, theta0 = scenario.controller.lam, scenario.camera.theta0
    rows = []
    for ratio in ratios:
        trial = variant(
            scenario,
            {"calibration.r_error": float(ratio) - 1.0, "calibration.f_error": 0.0, "stop.max_steps": int(steps)},
        )
        gains = effective_gains(trial, theta0)
        record = run(trial)
        rows.append(
            {
                "ratio": float(ratio),
                "predicted_position_gain": predicted_position_gain(lam, ratio - 1.0, 0.0),
                "linearised_gains": gains.tolist(),
                "linearised_position_gain": position_gain(trial, theta0),
                "predicted_stable": bool(0.0 < lam * ratio < 2.0),
                "converged": bool(record.converged),
                "decays": bool(
                    _position_error(scenario, record.pose_error[-1])
                    < 0.1 * _position_error(scenario, record.pose_error[0])
                ),
                "final_position_error": _position_error(scenario, record.pose_error[-1]),
            }
        )
    return {"lam": lam, "stable_ratio_limit": stable_ratio_limit(lam), "rows": rows}


def axis_offset_study(scenario, offset, thetas):
    """lam_eff on the position directions (the largest eigenvalue of the position block of
    I - A) against theta for a turntable axis offset [m], and the predicted range."""
    trial = variant(scenario, {"camera.axis_offset": [float(offset[0]), float(offset[1])]})
    linearizer = FixedCameraLinearizer(trial)
    columns = scenario.task.maths.position_size
    gains = []
    for theta in thetas:
        block = np.eye(columns) - linearizer.A(theta)[:columns, :columns]
        eig = np.real(np.linalg.eigvals(block))
        gains.append(float(np.max(eig)))
    radius = float(np.hypot(*offset))
    lam, r = scenario.controller.lam, scenario.camera.r
    return {
        "offset": [float(v) for v in offset],
        "theta": [float(t) for t in thetas],
        "position_gain": gains,
        "predicted_range": [lam * r / (r + radius), lam * r / (r - radius)],
    }
