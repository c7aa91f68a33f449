"""The IBVS command's shaping: a velocity limit (Corke's ``vmax``; ViSP's robot limits) and a
smooth start (ViSP's continuous sequencing, Mansard & Chaumette 2007).

Both act on the camera velocity of the IBVS law (:mod:`partial_servo.maths.ibvs`), whose
unscaled step is e1 = pinv(L) E (the velocity at gain 1, [m/s, rad/s] per unit gain):

- **Smooth start.** The classic law V = -lam e1 jumps from rest to its largest value at t = 0.
  ViSP's ``vpServo::computeControlLaw(t)`` subtracts the initial step's decaying trace::

      V(t) = -lam(e1) (e1(t) - e1(0) exp(-mu t))

  so V(0) = 0 and the command rises with time constant 1 / mu [s] (ViSP's default mu = 4 /s);
  as t grows the law is the classic one. ``e1(0)`` is the first image's step (held by the
  controller from its first tick).
- **Velocity limit.** ViSP's ``vpRobot::saturateVelocities``: if any linear component exceeds
  ``max_linear`` [m/s] or any angular one ``max_angular`` [rad/s], the *whole* command is scaled
  by the one factor that brings the worst component to its limit, so the direction of the
  command (and hence of the error's decrease, to first order) is kept. Corke's toolboxes clip
  the speed in the same spirit. The scale lies in (0, 1], so a step with the limit is a step of
  the same law at a smaller gain: Theorem 1's relaxations stay in (0, 2) when the unlimited
  gain's do (docs/MATHEMATICS.md "An adaptive gain").
"""

from dataclasses import dataclass

import numpy as np

from partial_servo.maths.gains import gain_of, scaled_step
from partial_servo.maths.jacobians import DEFAULT_RANK_TOLERANCE, pinv
from partial_servo.maths.scalar import values_of

# ViSP's vpServo default mu [1/s] (vpServo::setMu).
DEFAULT_SMOOTH_START_RATE = 4.0


def unscaled_step(J, E, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """e1 = pinv(J) E (n,), the step at gain 1 (what the smooth start holds from its first image)."""
    return (pinv(J, rank_tolerance) @ np.asarray(E)[:, None])[:, 0]


def saturate_velocity(velocity, max_linear, max_angular):
    """ViSP's ``vpRobot::saturateVelocities`` for a twist (v, w) (6,): the whole command times
    min(1, min_i limit_i / abs(V_i)), limit max_linear [m/s] on v and max_angular [rad/s] on w; a
    limit of 0 means none (its components are not checked)."""
    velocity = np.asarray(velocity)
    values = np.abs(values_of(velocity)).astype(float)
    scale = 1.0
    for rows, limit in ((slice(0, 3), max_linear), (slice(3, 6), max_angular)):
        if limit > 0.0:
            for value in values[rows]:
                if value > limit:
                    scale = min(scale, limit / value)
    return velocity if scale == 1.0 else velocity * scale


def smooth_start_velocity(lam, step, initial_step, t, rate):
    """V = -lam(e1) (e1 - e1(0) exp(-mu t)) (ViSP's ``computeControlLaw(t)``).

    Args:
        lam: the gain, a number or an :class:`partial_servo.maths.gains.AdaptiveGain` (evaluated
            at e1, as ViSP); step: e1 = pinv(L) E (6,); initial_step: e1(0) (6,); t: the time
            since the start [s]; rate: mu [1/s].
    """
    step = np.asarray(step)
    return -gain_of(lam, step) * (step - np.asarray(initial_step) * np.exp(-rate * t))


@dataclass(frozen=True)
class VelocityShaping:
    """The IBVS command's limit and smooth start (module docstring).

    Args:
        max_linear: [m/s], max_angular: [rad/s]: the limits (0: none).
        smooth_start_rate: mu [1/s] of the smooth start, or 0 for none.
    """

    max_linear: float = 0.0
    max_angular: float = 0.0
    smooth_start_rate: float = 0.0

    @property
    def smooth_start(self):
        return self.smooth_start_rate > 0.0

    @property
    def active(self):
        return self.smooth_start or self.max_linear > 0.0 or self.max_angular > 0.0

    def velocity(self, J, E, lam, initial_step=None, t=0.0, rank_tolerance=DEFAULT_RANK_TOLERANCE):
        """The shaped command V (6,) of the law V = -lam pinv(J) E; ``initial_step`` e1(0) is
        needed for the smooth start (at t = 0 the first image's own step gives V = 0)."""
        step = unscaled_step(J, E, rank_tolerance)
        if self.smooth_start:
            initial = step if initial_step is None else initial_step
            velocity = smooth_start_velocity(lam, step, initial, t, self.smooth_start_rate)
        else:
            velocity = scaled_step(lam, step)
        return saturate_velocity(velocity, self.max_linear, self.max_angular)


__all__ = [
    "DEFAULT_SMOOTH_START_RATE",
    "VelocityShaping",
    "saturate_velocity",
    "smooth_start_velocity",
    "unscaled_step",
]
