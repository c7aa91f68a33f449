"""The camera-moving policy as a Drake system: it remembers the previous image."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo import float_kernels
from partial_servo.camera_policies import camera_step, check_policy
from partial_servo.scalar import values_of


@TemplateSystem.define("CameraPolicy_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def CameraPolicy_(T):

    class Impl(LeafSystem_[T]):
        """Chooses the camera step of each look-and-move step (seed secs. 4.1.3, 4.2.3).

        .. pydrake_system::

            name: CameraPolicy
            input_ports:
            - image_error
            - theta
            - move
            - valid
            output_ports:
            - camera_step

        Output (feedthrough of this step's image and the memory): the camera step [rad] of
        :func:`partial_servo.camera_policies.camera_step`, from the previous valid image (in
        the state), the current one, both camera angles and the robot's total move between
        them. ``move`` is this step's commanded move dP_j; the state keeps it so that at the
        next step it is "the last move".

        Discrete state (one group): [E_prev (m), theta_prev, move_since_prev (p), step_index,
        direction, has_previous]. On an invalid image the camera keeps its direction and the
        memory keeps the last valid image (the moves since then accumulate). On float the step
        is :func:`partial_servo.float_kernels.camera_step` (the same rule on one sample).

        Args:
            params: :class:`partial_servo.camera_policies.PolicyParameters`.
            task: the :class:`partial_servo.tasks.Task` (sizes and subtasks).
            period: look-and-move period [s].
            offset: time of the update within the period [s] (0 in the kinematic diagrams; in
                the robot cell just after the image's update, so that it reads the new image).
        """

        def _construct(self, params, task, period, offset=0.0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            check_policy(params.name)
            self.params, self.task, self.period = params, task, float(period)
            self.offset = float(offset)
            m, p = task.error_size, task.pose_size
            self._slices = {
                "E_prev": slice(0, m),
                "theta_prev": m,
                "move_since": slice(m + 1, m + 1 + p),
                "step_index": m + 1 + p,
                "direction": m + 2 + p,
                "has_previous": m + 3 + p,
            }
            initial = np.zeros(m + p + 4)
            initial[self._slices["direction"]] = params.first_direction
            self._image_error = self.DeclareVectorInputPort("image_error", m)
            self._theta = self.DeclareVectorInputPort("theta", 1)
            self._move = self.DeclareVectorInputPort("move", p)
            self._valid = self.DeclareVectorInputPort("valid", 1)
            self.DeclareDiscreteState(initial)
            lean = T is float
            self._camera_step = self.DeclareVectorOutputPort(
                "camera_step", 1, self._calc_step_float if lean else self._calc_step
            )
            self.DeclarePeriodicDiscreteUpdateEvent(
                self.period, self.offset, self._update_float if lean else self._update
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other.task, other.period, other.offset, converter=converter)

        def _calc_step(self, context, output):
            x = context.get_discrete_state_vector().CopyToVector()
            xv = values_of(x)
            s = self._slices
            E_now = values_of(self._image_error.Eval(context))
            theta_now = values_of(self._theta.Eval(context))[0]
            valid = values_of(self._valid.Eval(context))[0] > 0.5
            step, _ = camera_step(
                self.params,
                self.task,
                int(round(xv[s["step_index"]])),
                bool(xv[s["has_previous"]] > 0.5) and valid,
                xv[s["direction"]],
                xv[s["E_prev"]],
                E_now,
                xv[s["theta_prev"]],
                theta_now,
                xv[s["move_since"]],
            )
            output.set_value(np.array([float(step)]))

        def _calc_step_float(self, context, output):
            x = context.get_discrete_state_vector().get_value().tolist()
            m, p = self.task.error_size, self.task.pose_size
            step, _ = float_kernels.camera_step(
                self.params,
                self.task,
                int(round(x[m + 1 + p])),
                x[m + 3 + p] > 0.5 and self._valid.Eval(context)[0] > 0.5,
                x[m + 2 + p],
                x[:m],
                self._image_error.Eval(context).tolist(),
                x[m],
                self._theta.Eval(context)[0],
                x[m + 1 : m + 1 + p],
            )
            output.SetAtIndex(0, step)

        def _update_float(self, context, discrete_state):
            # As _update, on one float sample: the memory of this step's image, angle and move.
            step = self._camera_step.Eval(context)[0]
            x = context.get_discrete_state_vector().get_value().tolist()
            m, p = self.task.error_size, self.task.pose_size
            move = self._move.Eval(context).tolist()
            if self._valid.Eval(context)[0] > 0.5:
                x[:m] = self._image_error.Eval(context).tolist()
                x[m] = self._theta.Eval(context)[0]
                x[m + 1 : m + 1 + p] = move
                x[m + 3 + p] = 1.0
            else:
                x[m + 1 : m + 1 + p] = [a + b for a, b in zip(x[m + 1 : m + 1 + p], move)]
            x[m + 1 + p] += 1.0
            if step != 0.0:
                x[m + 2 + p] = float_kernels.sign(step)
            discrete_state.get_mutable_vector().set_value(x)

        def _update(self, context, discrete_state):
            # The step is the (cached) output; its sign is the direction to remember (a zero
            # step, policy static, keeps the direction).
            step = values_of(self._camera_step.Eval(context))[0]
            valid = values_of(self._valid.Eval(context))[0] > 0.5
            x = np.array(context.get_discrete_state_vector().CopyToVector())
            s = self._slices
            direction = np.sign(step) if step != 0.0 else values_of(x[s["direction"]])
            move = self._move.Eval(context)
            if valid:
                x[s["E_prev"]] = self._image_error.Eval(context)
                x[s["theta_prev"]] = self._theta.Eval(context)[0]
                x[s["move_since"]] = move
                x[s["has_previous"]] = 1.0
            else:
                x[s["move_since"]] = x[s["move_since"]] + move
            x[s["step_index"]] = x[s["step_index"]] + 1.0
            x[s["direction"]] = direction
            discrete_state.get_mutable_vector().set_value(x)

    return Impl


CameraPolicy = CameraPolicy_[None]
