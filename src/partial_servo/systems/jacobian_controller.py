"""The Jacobian controller dP = -lam pinv(J_weak(theta)) E (paper eqs. 2, 4, 9)."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths.jacobians import ControllerParameters, controller_step
from partial_servo.maths.scalar import values_of
from partial_servo.maths.sequencing import unscaled_step

__all__ = ["ControllerParameters", "JacobianController", "JacobianController_"]


@TemplateSystem.define("JacobianController_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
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

        Output: dP = -lam pinv(J_weak(theta)) E (paper eq. 2 with J of eq. 3 or 8), a move in
        the row space of J (orthogonal to its null space); dP = 0 (the robot holds) when
        ``valid`` is 0. With ``camera_count`` n > 1 the ports carry n views (E: n m, theta and
        valid: n) and J stacks the rows of the valid views only: the same generic controller on
        the information available at this step (paper sec. 3, occluded stereo). Direct
        feedthrough.

        With ``jacobian_input`` the controller is fed J instead of computing it: the port
        ``jacobian`` (m x p, row-major; m = error_size, p = pose_size) replaces ``theta``
        (ports image_error, jacobian, valid), and dP = -lam pinv(J) E with the parameters'
        gain and rank tolerance: the same law on a Jacobian that depends on more than a camera
        angle (the interaction matrix of image-based visual servoing,
        :class:`partial_servo.systems.point_features.PointFeatureMeasurement`). One view only.

        On float with one view and the computed J, the pseudo-inverse is the closed form of
        J's orthogonal rows (:func:`partial_servo.maths.float_kernels.weak_move`, with the same rank
        tolerance); stacked views and a fed Jacobian keep the SVD pseudo-inverse of
        :func:`partial_servo.maths.jacobians.pinv`, as does AutoDiffXd (through J^T (J J^T)^-1).

        With a fed Jacobian, ``shaping`` (:class:`partial_servo.maths.sequencing.VelocityShaping`)
        limits the command and starts it smoothly (the IBVS task's velocity limit and ViSP's
        continuous sequencing). Its smooth start holds the first image's step e1(0) = pinv(J) E
        in a discrete state, set by an initialization event; t is the context's time.

        Args:
            params: :class:`partial_servo.maths.jacobians.ControllerParameters`.
            jacobian_input: declare the ``jacobian`` input port (default False: the ports above).
            shaping: None, or the fed-Jacobian command's VelocityShaping.
        """

        def _construct(self, params, jacobian_input=False, shaping=None, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.params, self.jacobian_input = params, bool(jacobian_input)
            self.shaping = shaping if shaping is not None and shaping.active else None
            if self.shaping is not None and not self.jacobian_input:
                raise ValueError("the velocity shaping applies to a JacobianController fed its Jacobian")
            n = params.camera_count
            self._image_error = self.DeclareVectorInputPort("image_error", params.task.error_size * n)
            if self.jacobian_input:
                if n != 1:
                    raise ValueError("a JacobianController fed its Jacobian takes one view (camera_count 1)")
                self._jacobian = self.DeclareVectorInputPort("jacobian", params.task.error_size * params.task.pose_size)
            else:
                self._theta = self.DeclareVectorInputPort("theta", n)
            self._valid = self.DeclareVectorInputPort("valid", n)
            if self.shaping is not None and self.shaping.smooth_start:
                self._initial_step = self.DeclareDiscreteState(params.task.pose_size)
                self.DeclareInitializationDiscreteUpdateEvent(self._hold_initial_step)
            closed_form = T is float and n == 1 and not self.jacobian_input and params.task.float_move is not None
            self.DeclareVectorOutputPort(
                "move", params.task.pose_size, self._calc_move_float if closed_form else self._calc_move
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other.jacobian_input, other.shaping, converter=converter)

        def _fed_jacobian(self, context):
            task = self.params.task
            return np.reshape(self._jacobian.Eval(context), (task.error_size, task.pose_size))

        def _hold_initial_step(self, context, discrete_state):
            step = unscaled_step(
                self._fed_jacobian(context), self._image_error.Eval(context), self.params.rank_tolerance
            )
            discrete_state.get_mutable_vector(self._initial_step).set_value(step)

        def _calc_move_float(self, context, output):
            if not self._valid.Eval(context)[0] > 0.5:
                output.SetZero()
                return
            output.set_value(
                self.params.float_move(self._image_error.Eval(context).tolist(), self._theta.Eval(context)[0])
            )

        def _calc_move(self, context, output):
            E = self._image_error.Eval(context)
            if self.jacobian_input:
                task = self.params.task
                if not values_of(self._valid.Eval(context))[0] > 0.5:
                    # No image: hold (J is zero then, and its pseudo-inverse says nothing).
                    output.set_value(np.array([0.0 * E[0]] * task.pose_size))
                    return
                J, params = self._fed_jacobian(context), self.params
                if self.shaping is None:
                    output.set_value(controller_step(J, E, params.law_gain, params.rank_tolerance))
                    return
                initial = context.get_discrete_state(self._initial_step).value() if self.shaping.smooth_start else None
                output.set_value(
                    self.shaping.velocity(J, E, params.law_gain, initial, context.get_time(), params.rank_tolerance)
                )
                return
            theta = self._theta.Eval(context)
            valid = values_of(self._valid.Eval(context)) > 0.5
            if self.params.camera_count == 1:
                move = self.params.move(E, theta[0])
                if not valid[0]:
                    move = 0.0 * move
            else:
                move = self.params.move(E, theta, valid)
            output.set_value(move)

    return Impl


JacobianController = JacobianController_[None]
