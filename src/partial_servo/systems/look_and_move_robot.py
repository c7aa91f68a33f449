"""The robot of the kinematic diagrams: each period it adds the commanded move, exactly (the
paper's ideal robot) or with the imperfect truth's errors (``robot.move_error``,
``robot.move_noise``)."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths import imperfect_truth
from partial_servo.maths.scalar import values_of


@TemplateSystem.define("LookAndMoveRobot_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def LookAndMoveRobot_(T):

    class Impl(LeafSystem_[T]):
        """A look-and-move robot: its pose is its discrete state.

        .. pydrake_system::

            name: LookAndMoveRobot
            input_ports:
            - move
            output_ports:
            - pose

        Update: q[j+1] = q[j] + move[j] (the ideal robot), or with a ``robot`` block that sets
        the imperfect truth q[j+1] = q[j] + move[j] * (1 + g) + n[j]: g the per-run gain errors
        (one per component, :func:`partial_servo.maths.imperfect_truth.systematic_gains`), n[j]
        move j's noise (:func:`partial_servo.maths.imperfect_truth.move_noise`; none where the
        commanded move is zero: the robot holds). ``move`` is the
        commanded move, which the controller and the estimator also read. Output (state only):
        the absolute pose q (the 2-D point (X, Z) [m], or the rod (X, Y, Z [m], alpha, beta) in
        the task frame T). With move noise the state also counts the moves, j (the draw's index;
        the state is then [q, j]). The robot cell (:mod:`partial_servo.cell`) puts a
        MultibodyPlant arm in its place.

        Args:
            q0: (p,) initial pose.
            period: look-and-move period [s].
            robot: the scenario's robot block (:class:`partial_servo.scenario.Robot`), or None
                for the ideal robot.
            seed: the run's seed (``camera.seed``) of the robot's draws.
        """

        def _construct(self, q0, period, robot=None, seed=0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.q0 = np.array(q0, dtype=float)
            self.period, self.robot, self.seed = float(period), robot, int(seed)
            size = self.q0.size
            self._move = self.DeclareVectorInputPort("move", size)
            imperfect = robot is not None and robot.imperfect
            self._gains = None
            if imperfect and robot.move_error > 0.0:
                self._gains = imperfect_truth.systematic_gains(robot.move_error, seed, "robot.move_error", size)
            self._noise = imperfect and robot.move_noise > 0.0
            if self._noise:  # [q, j]: the pose and the count of moves
                self.DeclareDiscreteState(np.concatenate([self.q0, [0.0]]))
                self.DeclareVectorOutputPort("pose", size, self._calc_pose, prerequisites_of_calc={self.xd_ticket()})
            else:
                state_index = self.DeclareDiscreteState(self.q0)
                self.DeclareStateOutputPort("pose", state_index)
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.q0, other.period, other.robot, other.seed, converter=converter)

        @property
        def move_gains(self):
            """(p,) the executed move's multipliers 1 + g (ones for the ideal robot)."""
            return np.ones(self.q0.size) if self._gains is None else self._gains.copy()

        def _calc_pose(self, context, output):
            output.set_value(context.get_discrete_state_vector().CopyToVector()[: self.q0.size])

        def _update(self, context, discrete_state):
            x = context.get_discrete_state_vector().CopyToVector()
            move = self._move.Eval(context)
            if self._gains is not None:
                move = move * self._gains
            if not self._noise:
                discrete_state.get_mutable_vector().set_value(x + move)
                return
            size = self.q0.size
            q = x[:size] + move
            if np.any(values_of(move) != 0.0):  # a zero move (a lost image) is not made: no noise
                j = int(round(float(values_of(x[size]))))
                q = q + imperfect_truth.move_noise(self.robot.move_noise, self.seed, j, size)
            discrete_state.get_mutable_vector().set_value(np.concatenate([q, [x[size] + 1.0]]))

    return Impl


LookAndMoveRobot = LookAndMoveRobot_[None]
