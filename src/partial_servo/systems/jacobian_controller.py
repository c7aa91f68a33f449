"""The Jacobian controller dP = -lam pinv(J_weak(theta)) E (seed eqs. 2, 4, 9)."""

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.jacobians import DEFAULT_RANK_TOLERANCE, controller_step
from partial_servo.scalar import values_of
from partial_servo.tasks import get_task


@dataclass(frozen=True)
class ControllerParameters:
    """Args:
        task: "point_2d" or "rod_3d".
        lam: gain lambda in (0, 2).
        r: the controller's belief of the camera radius [m].
        f: the controller's belief of the focal length [px].
        rank_tolerance: relative singular-value cut-off of the pseudo-inverse.
    """
    task: str
    lam: float
    r: float
    f: float
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE

    @property
    def k(self):
        return self.f / self.r

    def move(self, E, theta):
        """dP = -lam pinv(J_weak(theta; f/r)) E, shape (p,)."""
        J = get_task(self.task).weak_jacobian(theta, self.k)
        return controller_step(J, E, self.lam, self.rank_tolerance)


@TemplateSystem.define("JacobianController_", T_list=(float, AutoDiffXd))
def JacobianController_(T):

    class Impl(LeafSystem_[T]):
        """Weak-perspective Jacobian controller with the controller's belief of r and f.

        .. pydrake_system::

            name: JacobianController
            input_ports:
            - image_error
            - theta
            - valid
            output_ports:
            - move

        Output: dP = -lam pinv(J_weak(theta)) E (seed eq. 2 with J of eq. 3 or 8), a move in
        the row space of J (orthogonal to its null space); dP = 0 (the robot holds) when
        ``valid`` is 0. Direct feedthrough.

        Args:
            params: :class:`ControllerParameters`.
        """

        def _construct(self, params, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.params = params
            task = get_task(params.task)
            self.DeclareVectorInputPort("image_error", task.error_size)
            self.DeclareVectorInputPort("theta", 1)
            self.DeclareVectorInputPort("valid", 1)
            self.DeclareVectorOutputPort("move", task.pose_size, self._calc_move)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def _calc_move(self, context, output):
            E = self.get_input_port(0).Eval(context)
            theta = self.get_input_port(1).Eval(context)[0]
            move = self.params.move(E, theta)
            if values_of(self.get_input_port(2).Eval(context))[0] < 0.5:
                move = 0.0 * move
            output.set_value(move)

    return Impl


JacobianController = JacobianController_[None]
