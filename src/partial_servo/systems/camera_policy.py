"""The camera-moving policy as a Drake system: it remembers the previous image."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths import float_kernels
from partial_servo.maths.camera_policies import PolicyMemory, camera_step, check_policy, policy_state_view, remember
from partial_servo.maths.scalar import values_of


@TemplateSystem.define("CameraPolicy_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def CameraPolicy_(T):

    class Impl(LeafSystem_[T]):
        """Chooses the camera step of each look-and-move step (paper secs. 4.1.3, 4.2.3).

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
        :func:`partial_servo.maths.camera_policies.camera_step`, from the previous valid image (in
        the state), the current one, both camera angles and the robot's total move between
        them. ``move`` is this step's commanded move dP_j; the state keeps it so that at the
        next step it is "the last move".

        Discrete state (one group, a ``namedview``: :func:`partial_servo.maths.camera_policies.policy_state_view`):
        the :class:`partial_servo.maths.camera_policies.PolicyMemory` E_prev (m), theta_prev,
        move_since (p), step_index, direction, has_previous, updated by
        :func:`partial_servo.maths.camera_policies.remember` (the twins' update too). On an
        invalid image the camera keeps its direction and the memory keeps the last valid image
        (the moves since then accumulate). On float the step is
        :func:`partial_servo.maths.float_kernels.camera_step` (the same rule on one sample).

        Args:
            params: :class:`partial_servo.maths.camera_policies.PolicyParameters`.
            task: the :class:`partial_servo.maths.tasks.Task` (sizes and subtasks).
            period: look-and-move period [s].
            offset: time of the update within the period [s] (0 in the kinematic diagrams; in
                the robot cell just after the image's update, so that it reads the new image).
        """

        def _construct(self, params, task, period, offset=0.0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            check_policy(params.name)
            self.params, self.task, self.period = params, task, float(period)
            self.offset = float(offset)
            self.State = policy_state_view(task)
            fields = self.State.get_fields()
            m, p = task.error_size, task.pose_size
            start = fields.index("move_since_" + task.pose_labels[0])
            self._E_prev, self._move_since = slice(0, m), slice(start, start + p)
            # The scalar fields' indices, for the float path (it reads the state as a list).
            self._at = {name: fields.index(name) for name in ("theta_prev", "step_index", "direction", "has_previous")}
            initial = self.State.Zero()
            initial.direction = params.first_direction
            self._image_error = self.DeclareVectorInputPort("image_error", m)
            self._theta = self.DeclareVectorInputPort("theta", 1)
            self._move = self.DeclareVectorInputPort("move", p)
            self._valid = self.DeclareVectorInputPort("valid", 1)
            self.DeclareDiscreteState(initial[:])
            lean = T is float
            self._camera_step = self.DeclareVectorOutputPort(
                "camera_step", 1, self._calc_step_float if lean else self._calc_step
            )
            self.DeclarePeriodicDiscreteUpdateEvent(
                self.period, self.offset, self._update_float if lean else self._update
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other.task, other.period, other.offset, converter=converter)

        def _memory(self, x):
            """The :class:`PolicyMemory` of a state vector x (its float values)."""
            state = self.State(x)
            return PolicyMemory(
                E_prev=x[self._E_prev],
                theta_prev=state.theta_prev,
                move_since=x[self._move_since],
                step_index=int(round(state.step_index)),
                direction=state.direction,
                has_previous=bool(state.has_previous > 0.5),
            )

        def _step(self, context, rule, E_now, theta_now):
            memory = self._memory(values_of(context.get_discrete_state_vector().CopyToVector()))
            valid = values_of(self._valid.Eval(context))[0] > 0.5
            step, _ = rule(
                self.params,
                self.task,
                memory.step_index,
                memory.has_previous and valid,
                memory.direction,
                memory.E_prev,
                E_now,
                memory.theta_prev,
                theta_now,
                memory.move_since,
            )
            return float(step)

        def _calc_step(self, context, output):
            E_now = values_of(self._image_error.Eval(context))
            theta_now = values_of(self._theta.Eval(context))[0]
            output.set_value(np.array([self._step(context, camera_step, E_now, theta_now)]))

        def _float_memory(self, x):
            """The :class:`PolicyMemory` of the state as a list x (the float path: no arrays)."""
            at = self._at
            return PolicyMemory(
                E_prev=x[self._E_prev],
                theta_prev=x[at["theta_prev"]],
                move_since=x[self._move_since],
                step_index=x[at["step_index"]],
                direction=x[at["direction"]],
                has_previous=x[at["has_previous"]] > 0.5,
            )

        def _calc_step_float(self, context, output):
            # The same rule on one float sample (float_kernels.camera_step), kept lean: it runs
            # every look of every kinematic run.
            memory = self._float_memory(context.get_discrete_state_vector().get_value().tolist())
            step, _ = float_kernels.camera_step(
                self.params,
                self.task,
                int(round(memory.step_index)),
                memory.has_previous and self._valid.Eval(context)[0] > 0.5,
                memory.direction,
                memory.E_prev,
                self._image_error.Eval(context).tolist(),
                memory.theta_prev,
                self._theta.Eval(context)[0],
                memory.move_since,
            )
            output.SetAtIndex(0, step)

        def _update_float(self, context, discrete_state):
            # remember() on one float sample, the state as a list.
            x = context.get_discrete_state_vector().get_value().tolist()
            memory = remember(
                self._float_memory(x),
                self._image_error.Eval(context).tolist(),
                self._theta.Eval(context)[0],
                self._move.Eval(context).tolist(),
                self._valid.Eval(context)[0] > 0.5,
                self._camera_step.Eval(context)[0],
            )
            at = self._at
            x[self._E_prev], x[self._move_since] = list(memory.E_prev), list(memory.move_since)
            x[at["theta_prev"]], x[at["step_index"]] = memory.theta_prev, memory.step_index
            x[at["direction"]], x[at["has_previous"]] = float(memory.direction), 1.0 if memory.has_previous else 0.0
            discrete_state.get_mutable_vector().set_value(x)

        def _update(self, context, discrete_state):
            # The step is the (cached) output; remember() is the one memory update (the twins'
            # too). The flags (direction, has_previous) are floats; the rest keeps its scalar.
            x = np.array(context.get_discrete_state_vector().CopyToVector())
            state, flags = self.State(x), self._memory(values_of(x))
            memory = remember(
                flags._replace(E_prev=x[self._E_prev], theta_prev=state.theta_prev, move_since=x[self._move_since]),
                self._image_error.Eval(context),
                self._theta.Eval(context)[0],
                self._move.Eval(context),
                bool(values_of(self._valid.Eval(context))[0] > 0.5),
                values_of(self._camera_step.Eval(context))[0],
            )
            x[self._E_prev], x[self._move_since] = memory.E_prev, memory.move_since
            state.theta_prev, state.step_index = memory.theta_prev, state.step_index + 1.0
            state.direction, state.has_previous = float(memory.direction), 1.0 if memory.has_previous else 0.0
            discrete_state.get_mutable_vector().set_value(x)

    return Impl


CameraPolicy = CameraPolicy_[None]
