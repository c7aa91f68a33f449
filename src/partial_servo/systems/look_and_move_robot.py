"""The ideal robot of the kinematic diagrams: each period it adds the commanded move exactly."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem


@TemplateSystem.define("LookAndMoveRobot_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def LookAndMoveRobot_(T):

    class Impl(LeafSystem_[T]):
        """An ideal look-and-move robot: its pose is its discrete state.

        .. pydrake_system::

            name: LookAndMoveRobot
            input_ports:
            - move
            output_ports:
            - pose

        Update: q[j+1] = q[j] + move[j]. Output (state only): the absolute pose q (the 2-D
        point (X, Z) [m], or the rod (X, Y, Z [m], alpha, beta) in the task frame T).
        The robot cell (:mod:`partial_servo.cell`) puts a MultibodyPlant arm in its place.

        Args:
            q0: (p,) initial pose.
            period: look-and-move period [s].
        """

        def _construct(self, q0, period, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.q0 = np.array(q0, dtype=float)
            self.period = float(period)
            size = self.q0.size
            self._move = self.DeclareVectorInputPort("move", size)
            state_index = self.DeclareDiscreteState(self.q0)
            self.DeclareStateOutputPort("pose", state_index)
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.q0, other.period, converter=converter)

        def _update(self, context, discrete_state):
            q = context.get_discrete_state_vector().CopyToVector()
            move = self._move.Eval(context)
            discrete_state.get_mutable_vector().set_value(q + move)

    return Impl


LookAndMoveRobot = LookAndMoveRobot_[None]
