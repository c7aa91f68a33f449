"""The camera cycle: the product of the one-step maps along a sequence of camera angles.

At a fixed camera the loop is only marginally stable (eigenvalue 1 on the null space of J); the
product A(theta_{N-1}) ... A(theta_0) along the angles that a moving camera visits contracts.
Its spectral radius per step, rho(prod)^(1/N), is the asymptotic contraction factor of the
pose error near the goal.

Each A(theta) comes from Drake's ``Linearize`` of the fixed-camera loop at the goal
(:class:`FixedCameraLinearizer`). The map is affine in lam (the controller is lam times a
fixed map), so A(theta; lam) = I - lam M(theta) with M(theta) = (I - A(theta; lam_0)) / lam_0
from one linearisation per angle, cached.
"""

import numpy as np

from partial_servo.analysis.linearization import FixedCameraLinearizer, LinearizationError
from partial_servo.pipeline import run
from partial_servo.scenario import registry, variant

# The camera angles visited are theta0 + n * camera_step: cache M by the angle rounded here.
_ANGLE_DECIMALS = 12


class CycleAnalyser:
    """Products of linearised one-step maps along camera-angle sequences for one scenario."""

    def __init__(self, scenario):
        if registry.controllers()[scenario.controller.name].system is not None:
            raise LinearizationError(
                f"the camera cycle scales the paper's law by lam (A = I - lam M(theta)); controller "
                f"{scenario.controller.name!r} is a user's: multiply FixedCameraLinearizer(scenario).A(theta) "
                f"along the angles instead"
            )
        self.scenario = scenario
        self.linearizer = FixedCameraLinearizer(scenario)
        self._maps = {}
        self.p = scenario.task.maths.pose_size

    def unit_map(self, theta):
        """M(theta) = (I - A(theta)) / lam, from Drake's Linearize at the goal."""
        key = round(float(theta), _ANGLE_DECIMALS)
        if key not in self._maps:
            A = self.linearizer.A(theta)
            self._maps[key] = (np.eye(self.p) - A) / self.scenario.controller.lam
        return self._maps[key]

    def A(self, theta, lam):
        return np.eye(self.p) - lam * self.unit_map(theta)

    def product(self, thetas, lam):
        """A(theta_{N-1}) ... A(theta_0)."""
        result = np.eye(self.p)
        for theta in thetas:
            result = self.A(theta, lam) @ result
        return result

    def contraction_per_step(self, thetas, lam):
        """rho(product)^(1/N) for the angle sequence ``thetas``: the worst case over the
        directions of the initial error, for this sequence of angles."""
        rho = float(np.max(np.abs(np.linalg.eigvals(self.product(thetas, lam)))))
        return rho ** (1.0 / len(thetas))

    def decay_along(self, thetas, lam, p0):
        """(|prod p0| / |p0|)^(1/N): the decay per step of the error the sequence was chosen
        for (an adaptive policy turns the camera for *this* error; the worst case can be slow)."""
        p0 = np.asarray(p0, dtype=float)
        ratio = np.linalg.norm(self.product(thetas, lam) @ p0) / np.linalg.norm(p0)
        return float(ratio ** (1.0 / len(thetas)))


def policy_angles(scenario, lam, steps, policy=None, camera_step=None, scale=1e-3):
    """The camera angles a policy visits near the goal, from the kinematic diagram.

    The run starts at ``scale * p0`` (near the goal) and is not stopped at convergence. Under
    weak perspective the loop is homogeneous in P (E linear, the policy's sign rule scale-free),
    so the sequence is that of any start along p0. lam is not range-checked here (the cycle
    study crosses lam = 2).

    Returns:
        (steps,) the turntable camera's angle at steps 0..steps-1.
    """
    changes = {
        "controller.lam": float(lam),
        "stop.max_steps": int(steps),
        "task.p0": [scale * v for v in scenario.task.p0],
    }
    if policy is not None:
        changes["policy.name"] = policy
    if camera_step is not None:
        changes["camera.step"] = float(camera_step)
    # The static camera is one of the policies compared: its warning is the study's point, not news.
    record = run(variant(scenario, changes, check_gain=False, warn=False), stop_at_convergence=False)
    return record.theta[:steps, 0]
