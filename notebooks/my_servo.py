"""A controller and a camera policy of one's own (notebooks/04_your_own_controller.ipynb,
docs/YOUR_OWN_CONTROLLER.md): registered when the module is imported, so that
``partial-servo --plugin my_servo ...`` and a campaign's workers find them by name.

- ``adaptive_gain``: the paper's law dP = -lam(|E|_inf) pinv(J_weak(theta)) E with ViSP's adaptive
  gain (``vpAdaptiveGain``) lam(x) = lam_far + (lam_goal - lam_far) exp(-x / x0): the scenario's
  ``controller.lam`` far from the goal, ``GAIN_AT_GOAL`` at it, x0 = ``ERROR_SCALE`` [px].
- ``largest_hidden``: the paper's sign rule (turn towards sign(cX cZ)), aimed each look at the
  subtask whose unobserved error, estimated from the last two images (paper eq. 5), is the
  largest now (a greedy time sharing), instead of switching subtasks every 10 looks.
"""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths.camera_policies import register_policy
from partial_servo.maths.unobserved import estimate_unobserved
from partial_servo.maths.jacobians import pinv
from partial_servo.scenario import register_controller

GAIN_AT_GOAL = 0.6  # lam_goal: the gain at E = 0
ERROR_SCALE = 20.0  # x0 [px]: the gain is halfway between lam_goal and lam_far at x0 ln 2
HIDDEN_WEIGHT = {"slope": 0.1}  # [m/rad] a slope error counts as the rod's length (0.1 m) times it


def adaptive_gain(x, lam_far, lam_goal=GAIN_AT_GOAL, scale=ERROR_SCALE):
    """lam(x) = lam_far + (lam_goal - lam_far) exp(-x / scale); x = |E|_inf [px]."""
    return lam_far + (lam_goal - lam_far) * np.exp(-x / scale)


@TemplateSystem.define("AdaptiveGainController_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def AdaptiveGainController_(T):
    class Impl(LeafSystem_[T]):
        """dP = -lam(|E|_inf) pinv(J_weak(theta)) E; dP = 0 when ``valid`` is 0.

        Ports: ``image_error`` (m), ``valid`` (1), ``theta`` (1) in; ``move`` (p) out, wired by
        name. A template on float and AutoDiffXd, so that Drake's ``Linearize`` applies.
        """

        def _construct(self, params, lam_goal=GAIN_AT_GOAL, scale=ERROR_SCALE, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.params, self.lam_goal, self.scale = params, lam_goal, scale
            self._error = self.DeclareVectorInputPort("image_error", params.task.error_size)
            self._valid = self.DeclareVectorInputPort("valid", 1)
            self._theta = self.DeclareVectorInputPort("theta", 1)
            self.DeclareVectorOutputPort("move", params.task.pose_size, self._calc_move)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other.lam_goal, other.scale, converter=converter)

        def _calc_move(self, context, output):
            E = self._error.Eval(context)
            J = self.params.jacobian(self._theta.Eval(context)[0])  # J_weak(theta) with the believed f / r
            lam = adaptive_gain(max(abs(e) for e in E), self.params.lam, self.lam_goal, self.scale)
            move = -lam * (pinv(J, self.params.rank_tolerance) @ E)
            output.set_value(move if self._valid.Eval(context)[0] > 0.5 else 0.0 * move)

    return Impl


AdaptiveGainController = AdaptiveGainController_[None]


def make_adaptive_gain(scenario, period, offset):
    """The registry's factory: (scenario, period [s], offset [s]) -> the controller system."""
    return AdaptiveGainController(scenario.controller_parameters())


def largest_hidden(params, task, step_index, has_previous, previous_direction, E_prev, E_now, theta_prev, theta, move):
    """Turn by ``camera_step`` towards sign(cX cZ) of the subtask with the largest weighted
    |cZ| (the unobserved error at this image, paper eq. 5); keep the direction while no
    estimate is defined. Vectorised over leading sample dimensions; returns (step, direction)."""
    direction = np.asarray(previous_direction, dtype=float)
    largest = np.zeros(np.shape(direction))
    for subtask in task.subtasks:
        scale = 1.0 / params.k if subtask.divide_by_k else 1.0  # ix [px] -> cX [m]
        cx_prev, cx_now = scale * E_prev[..., subtask.error_row], scale * E_now[..., subtask.error_row]
        cz, defined = estimate_unobserved(cx_prev, cx_now, theta_prev, theta, move[..., list(subtask.pose_indices)])
        size = HIDDEN_WEIGHT.get(subtask.name, 1.0) * np.abs(cz)
        use = has_previous & defined & (size > largest) & (cx_now * cz != 0.0)
        direction = np.where(use, np.sign(cx_now * cz), direction)
        largest = np.where(use, size, largest)
    return params.camera_step * direction, direction


register_controller("adaptive_gain", make_adaptive_gain, description="dP = -lam(|E|) pinv(J) E, ViSP's adaptive gain")
register_policy("largest_hidden", largest_hidden)
