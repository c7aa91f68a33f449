"""The gain of the Jacobian controller: constant (the paper's lam) or ViSP's adaptive gain.

The controller's step (paper eq. 2) is dP = -lam e1 with e1 = pinv(J) E, the pose change that
would cancel the observed error in one step. With an *adaptive* gain lam depends on the size
of that step (ViSP's ``vpAdaptiveGain``, Kermorgant & Chaumette)::

    lam(x) = (lam_0 - lam_inf) exp(-lam'_0 x / (lam_0 - lam_inf)) + lam_inf,   x = max_i abs(e1_i)

lam(0) = lam_0 (``gain_at_zero``), d lam / dx (0) = -lam'_0 (``slope_at_zero``) and, *when
lam'_0 has the sign of lam_0 - lam_inf*, lam(inf) = lam_inf (``gain_at_infinity``). When
abs(lam_0 - lam_inf) <= machine epsilon the gain is the constant lam_0 (ViSP's
``initStandard``: the exponent's rate is set to 0).

**The sign condition** (found here; ViSP does not check it): the exponent's rate is
b = lam'_0 / (lam_0 - lam_inf). For ViSP's usual shape, lam_0 > lam_inf (a larger gain near the
goal) with lam'_0 > 0, b > 0 and lam(x) falls from lam_0 to lam_inf. For a gain that *rises*
away from the goal (lam_0 < lam_inf), a positive lam'_0 makes b < 0: then
lam(x) = lam_inf - (lam_inf - lam_0) exp(abs(b) x) falls without bound and turns negative
(ViSP's own class computes exactly this), so such a schedule must take lam'_0 < 0.
:func:`adaptive_gain` refuses a slope of the wrong sign; then lam(x) is monotone between its two
ends for every x >= 0.

What ViSP evaluates it at (checked in ViSP 3.5.0's source, not only its documentation, which
writes x = norm(e)): ``vpServo::computeControlLaw`` calls ``lambda(e1)`` with e1 = W+W J+ e, and
``vpAdaptiveGain::operator()(const vpColVector &)`` takes its *infinity* norm. So x is the
largest entry of the unscaled step pinv(J) E (for the point features: a camera velocity
component [m/s or rad/s] at lam = 1), not the Euclidean norm of the image error. The project
does the same, which is why the iteration counts equal ViSP's (``bench/peers/compare_visp.py``).

Convergence (Theorem 1, docs/MATHEMATICS.md "An adaptive gain"): each step of the paper's law
with gain lam_j is a relaxed projection with relaxation lam_j; the theorem holds for any
sequence of relaxations in [eps, 2 - eps]. lam(x) is monotone between lam_0 and lam_inf, so
the adaptive law converges wherever the constant law does for every gain in
[min(lam_0, lam_inf), max(lam_0, lam_inf)] ⊂ (0, 2) (for the IBVS task: those gains times the
sampling period, the gain per step).
"""

import math
from dataclasses import dataclass

import numpy as np

from partial_servo.maths.scalar import values_of

# ``controller.gain``: the constant lam, or ViSP's adaptive gain.
GAINS = ("constant", "adaptive")
# ViSP's vpAdaptiveGain::DEFAULT_LAMBDA_ZERO, _INFINITY, _SLOPE (the keys' defaults).
DEFAULT_GAIN_AT_ZERO = 1.666
DEFAULT_GAIN_AT_INFINITY = 0.1666
DEFAULT_SLOPE_AT_ZERO = 1.666


@dataclass(frozen=True)
class AdaptiveGain:
    """lam(x) = a exp(-b x) + c with a = lam_0 - lam_inf, b = lam'_0 / a, c = lam_inf (module
    docstring; ViSP's ``vpAdaptiveGain::initStandard`` and ``value_const``).

    Args:
        at_zero: lam_0 = lam(0); at_infinity: lam_inf = lam(inf); slope_at_zero: lam'_0 = -d lam / dx
            at 0, of the sign of lam_0 - lam_inf (module docstring; unchecked here: use
            :func:`adaptive_gain`). Units: those of the controller's gain (per step for the
            paper's tasks, 1/s for the IBVS task).
    """

    at_zero: float
    at_infinity: float
    slope_at_zero: float

    @property
    def coefficients(self):
        """(a, b, c) of lam(x) = a exp(-b x) + c; b = 0 where a is within machine epsilon of 0."""
        a = self.at_zero - self.at_infinity
        b = 0.0 if abs(a) <= np.finfo(float).eps else self.slope_at_zero / a
        return a, b, self.at_infinity

    @property
    def bounds(self):
        """(smallest, largest) value of lam(x) over x >= 0."""
        return min(self.at_zero, self.at_infinity), max(self.at_zero, self.at_infinity)

    def value(self, x):
        """lam(x) for x >= 0 (float, array or AutoDiffXd)."""
        a, b, c = self.coefficients
        return a * np.exp(-b * x) + c

    def __call__(self, step):
        """lam(max abs(step)) of unscaled steps e1 = pinv(J) E, shape (..., n) -> (...,) (ViSP's
        ``vpAdaptiveGain::operator()(const vpColVector &)``)."""
        step = np.asarray(step)
        if step.dtype == object:  # AutoDiffXd: the entry of largest value, its own derivatives
            entries = step.reshape(-1)
            index = int(np.argmax(np.abs(values_of(entries))))
            largest = entries[index] if float(values_of(entries[index])) >= 0.0 else -entries[index]
            return self.value(largest)
        return self.value(np.max(np.abs(step), axis=-1))


def slope_sign_message(at_zero, at_infinity, slope_at_zero, name="the adaptive gain's slope_at_zero"):
    """Why a slope of the wrong sign is refused (one line, naming the key ``name``)."""
    want = "> 0" if at_zero > at_infinity else "< 0"
    return (
        f"{name} must have the sign of gain_at_zero - gain_at_infinity "
        f"({at_zero:g} - {at_infinity:g}): {want}, or 0; with {slope_at_zero:g} lam(x) does not tend to "
        f"gain_at_infinity but falls without bound and turns negative"
    )


def adaptive_gain(at_zero, at_infinity, slope_at_zero):
    """An :class:`AdaptiveGain`, its arguments checked: finite, the gains positive, the slope of
    the sign of at_zero - at_infinity (or 0), so that lam(x) stays between the two gains.

    Raises:
        ValueError: naming the argument that is out of range.
    """
    for name, value in (("at_zero", at_zero), ("at_infinity", at_infinity), ("slope_at_zero", slope_at_zero)):
        if not math.isfinite(value):
            raise ValueError(f"the adaptive gain's {name} must be finite; got {value}")
    if not (at_zero > 0.0 and at_infinity > 0.0):
        raise ValueError(f"the adaptive gain's values must be positive; got {at_zero} at 0, {at_infinity} at infinity")
    if slope_at_zero * (at_zero - at_infinity) < 0.0:
        raise ValueError(slope_sign_message(at_zero, at_infinity, slope_at_zero))
    return AdaptiveGain(float(at_zero), float(at_infinity), float(slope_at_zero))


def gain_of(lam, step):
    """The gain to apply to unscaled steps e1 (..., n): ``lam`` itself when it is a number, or
    lam(max abs(e1)) (..., 1) of an :class:`AdaptiveGain` (broadcasts against e1)."""
    if isinstance(lam, AdaptiveGain):
        value = lam(step)
        return value if np.ndim(value) == 0 else np.asarray(value)[..., None]
    return lam


def scaled_step(lam, step):
    """dP = -lam e1 for the unscaled step e1 = pinv(J) E (..., n); ``lam`` a number or an
    :class:`AdaptiveGain` (paper eq. 2; ViSP's ``e = -lambda(e1) * e1``)."""
    return -gain_of(lam, step) * step


__all__ = [
    "DEFAULT_GAIN_AT_INFINITY",
    "DEFAULT_GAIN_AT_ZERO",
    "DEFAULT_SLOPE_AT_ZERO",
    "GAINS",
    "AdaptiveGain",
    "adaptive_gain",
    "gain_of",
    "slope_sign_message",
    "scaled_step",
]
