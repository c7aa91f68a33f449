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
        camera_count: number of views stacked in E and theta (1 for the moving camera, 2 for a
            stereo pair); E holds each view's error in turn.
    """
    task: str
    lam: float
    r: float
    f: float
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE
    camera_count: int = 1

    @property
    def k(self):
        return self.f / self.r

    def move(self, E, theta, available=None):
        """dP = -lam pinv(J) E on the rows of the available views (seed eq. 2), shape (p,).

        J stacks J_weak(theta_i; f/r) of every available view i; with no view available the
        move is zero. For one view and ``available`` None this is the plain controller.
        """
        task = get_task(self.task)
        if self.camera_count == 1 and available is None:
            return controller_step(task.weak_jacobian(theta, self.k), E, self.lam, self.rank_tolerance)
        theta = np.reshape(theta, (self.camera_count,))
        available = np.ones(self.camera_count, dtype=bool) if available is None else np.asarray(available)
        views = [i for i in range(self.camera_count) if available[i]]
        if not views:
            return np.zeros(task.pose_size)
        m = task.error_size
        J = np.concatenate([task.weak_jacobian(theta[i], self.k) for i in views], axis=0)
        E_views = np.concatenate([np.asarray(E)[i * m:(i + 1) * m] for i in views])
        return controller_step(J, E_views, self.lam, self.rank_tolerance)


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
        ``valid`` is 0. With ``camera_count`` n > 1 the ports carry n views (E: n m, theta and
        valid: n) and J stacks the rows of the valid views only: the same generic controller on
        the information available at this step (seed sec. 3, occluded stereo). Direct
        feedthrough.

        Args:
            params: :class:`ControllerParameters`.
        """

        def _construct(self, params, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.params = params
            task = get_task(params.task)
            n = params.camera_count
            self.DeclareVectorInputPort("image_error", task.error_size * n)
            self.DeclareVectorInputPort("theta", n)
            self.DeclareVectorInputPort("valid", n)
            self.DeclareVectorOutputPort("move", task.pose_size, self._calc_move)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def _calc_move(self, context, output):
            E = self.get_input_port(0).Eval(context)
            theta = self.get_input_port(1).Eval(context)
            valid = values_of(self.get_input_port(2).Eval(context)) > 0.5
            if self.params.camera_count == 1:
                move = self.params.move(E, theta[0])
                if not valid[0]:
                    move = 0.0 * move
            else:
                move = self.params.move(E, theta, valid)
            output.set_value(move)

    return Impl


JacobianController = JacobianController_[None]
