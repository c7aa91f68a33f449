"""The ``estimator`` block: the multi-view estimator's beliefs (:mod:`partial_servo.maths.estimating`),
used by ``controller.name: estimating`` and ``policy.name: active``.

This module must not use ``from __future__ import annotations``: ``yaml_load_typed`` reads the
annotations as types.
"""

from dataclasses import dataclass

from partial_servo.maths.estimator_model import DERIVATIVES
from partial_servo.scenario.checks import finite, require
from partial_servo.scenario.keys import key

ESTIMATOR_MODELS = ("perspective", "weak")
GATE_PROBABILITIES = (0.99, 0.999, 0.9999)


@dataclass
class Estimator:
    """The multi-view estimator (:mod:`partial_servo.maths.estimating`), used by ``controller.name:
    estimating`` and ``policy.name: active``."""

    model: str = key("perspective", "The estimator's measurement model.", choices=ESTIMATOR_MODELS)
    pixel_noise: float = key(0.5, "The image noise the estimator assumes (one sigma).", unit="px", range="(0, 1000]")
    prior_position_std: float = key(
        0.1, "The estimator's prior on the position entries of P (one sigma).", unit="m", range="(0, 1000]"
    )
    prior_slope_std: float = key(0.5, "The estimator's prior on the slope entries of P (one sigma).", range="(0, 1000]")
    calibration_std: float = key(
        0.2, "The estimator's prior on the relative errors of r and f (one sigma).", range="(0, 1e6]"
    )
    move_noise: float = key(
        0.02,
        "A move dP is executed to within move_noise |dP| + move_noise_abs (the relative part).",
        range="[0, 10]",
    )
    move_noise_abs: float = key(1e-4, "The absolute part of the move's noise.", unit="m", range="[0, 1]")
    gate_probability: float = key(0.999, "The chi^2 probability of the innovation test.", choices=GATE_PROBABILITIES)
    confident_std: float = key(
        10.0,
        "The estimate moves the robot once every direction of P is known to within this many stop "
        "tolerances (one sigma).",
        range="(0, 1e6]",
    )
    iterations: int = key(5, "Gauss-Newton iterations per image.", range="[1, 50]")
    learn_noise: bool = key(
        True,
        "Learn the image noise online (variational Bayes on its variance); `pixel_noise` is then "
        "the initial guess. False: the noise is `pixel_noise`, as told.",
    )
    noise_prior_weight: float = key(
        2.0,
        "How much the guess `pixel_noise` weighs against the images, in image coordinates (each rod image has 3).",
        range="(0, 1e6]",
    )
    robust_dof: float = key(
        5.0,
        "The degrees of freedom nu of the Student-t image noise: an image the innovation test "
        "rejects, and no move explains, is fused with a small weight instead of believed; 0: "
        "Gaussian noise, a rejected image inflates the prior (the earlier gate).",
        range="0 or [1, 1000]",
    )

    derivatives: str = key(
        "closed_form",
        "How the estimator takes its measurement's derivatives on floats: `closed_form` (the task's "
        "closed forms, where it has them) or `autodiff` (AutoDiffXd of the projection, with every "
        "Gauss-Newton iteration: the reference route the closed forms are tested against).",
        choices=DERIVATIVES,
    )

    def validate(self):
        require(
            self.derivatives in DERIVATIVES,
            f"estimator.derivatives must be one of {', '.join(DERIVATIVES)}; got {self.derivatives!r}",
        )
        require(
            self.model in ESTIMATOR_MODELS,
            f"estimator.model must be one of {', '.join(ESTIMATOR_MODELS)}; got {self.model!r}",
        )
        for name in (
            "pixel_noise",
            "prior_position_std",
            "prior_slope_std",
            "calibration_std",
            "move_noise",
            "move_noise_abs",
            "confident_std",
        ):
            finite(f"estimator.{name}", getattr(self, name))
        for name in ("pixel_noise", "prior_position_std", "prior_slope_std", "calibration_std", "confident_std"):
            require(getattr(self, name) > 0.0, f"estimator.{name} must be positive; got {getattr(self, name)}")
        require(
            self.move_noise >= 0.0 and self.move_noise_abs >= 0.0,
            "estimator.move_noise and estimator.move_noise_abs must be >= 0",
        )
        require(
            self.gate_probability in GATE_PROBABILITIES,
            f"estimator.gate_probability must be one of {', '.join(map(str, GATE_PROBABILITIES))}",
        )
        require(
            self.iterations is not None and 1 <= self.iterations <= 50,
            f"estimator.iterations must lie in [1, 50]; got {self.iterations}",
        )
        require(
            isinstance(self.learn_noise, bool), f"estimator.learn_noise must be true or false; got {self.learn_noise!r}"
        )
        for name in ("noise_prior_weight", "robust_dof"):
            finite(f"estimator.{name}", getattr(self, name))
        require(
            self.noise_prior_weight > 0.0,
            f"estimator.noise_prior_weight must be positive; got {self.noise_prior_weight}",
        )
        require(
            self.robust_dof == 0.0 or 1.0 <= self.robust_dof <= 1000.0,
            f"estimator.robust_dof must be 0 (Gaussian) or in [1, 1000]; got {self.robust_dof}",
        )
