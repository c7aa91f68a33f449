"""A user's plugin, outside the package (tests/test_plugins.py): a controller and a camera
policy, registered when the module is imported (``--plugin servo_plugin``)."""

import numpy as np
from pydrake.systems.framework import LeafSystem

from partial_servo.maths.camera_policies import register_policy
from partial_servo.scenario import register_controller


class HalfGainController(LeafSystem):
    """dP = -(lam / 2) pinv(J) E: the paper's law at half its gain, written as a user would.

    Ports: ``image_error``, ``valid``, ``theta`` in; ``move`` out (the loop wires them by name).
    """

    def __init__(self, params):
        super().__init__()
        self.params = params
        self._image_error = self.DeclareVectorInputPort("image_error", params.task.error_size)
        self._valid = self.DeclareVectorInputPort("valid", 1)
        self._theta = self.DeclareVectorInputPort("theta", 1)
        self.DeclareVectorOutputPort("move", params.task.pose_size, self._calc_move)

    def _calc_move(self, context, output):
        if self._valid.Eval(context)[0] <= 0.5:
            output.SetZero()
            return
        output.set_value(0.5 * self.params.move(self._image_error.Eval(context), self._theta.Eval(context)[0]))


def make_half_gain(scenario, period, offset):
    return HalfGainController(scenario.controller_parameters())


def alternating(params, task, step_index, has_previous, previous_direction, E_prev, E_now, theta_prev, theta_now, move):
    """Five looks one way, five the other: direction first_direction * (-1)^(j // 5)."""
    direction = np.where((np.asarray(step_index) // 5) % 2 == 0, 1.0, -1.0) * params.first_direction
    return params.camera_step * direction, direction


register_controller("half_gain", make_half_gain, description="the paper's law at half its gain")
register_policy("alternating", alternating)
