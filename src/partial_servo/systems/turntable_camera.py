"""A camera on a turntable: discrete camera angle, commanded by a step each period, executed
exactly or with the turntable's systematic error (``camera.step_error``)."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths import float_kernels, imperfect_truth
from partial_servo.maths.frames import POSE_VECTOR_SIZE, camera_pose_in_world


@TemplateSystem.define("TurntableCamera_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def TurntableCamera_(T):

    class Impl(LeafSystem_[T]):
        """The camera on a circle about the vertical axis (paper eq. 11).

        .. pydrake_system::

            name: TurntableCamera
            input_ports:
            - camera_step
            output_ports:
            - theta
            - X_WC
            - theta_commanded

        Update: theta[j+1] = theta[j] + camera_step[j] (one look-and-move period); with
        ``camera.step_error`` the executed step is camera_step[j] (1 + g), g drawn once per run
        (:func:`partial_servo.maths.imperfect_truth.systematic_gains`), and the state is
        [theta, theta_commanded], theta_commanded[j+1] = theta_commanded[j] + camera_step[j].
        Outputs (from state only): theta [rad], the true angle, at which the image is taken; the
        camera pose X_WC as a 12-vector (row-major [R_WC | p_WC], Drake camera frame: +x right,
        +y down, +z forward), see :mod:`partial_servo.maths.frames`; ``theta_commanded`` [rad],
        theta0 plus the commanded steps: what an open-loop turntable (a stepper motor counting
        its steps) believes its angle to be, and so what the controllers, the camera policy and
        the estimator are given. It is theta itself when the steps are exact.

        On float the pose comes from :func:`partial_servo.maths.float_kernels.camera_pose_vector`
        (the same pose, without numpy's per-call overhead).

        Args:
            camera: the scenario's camera block: ``r`` [m], ``theta0`` [rad], ``period`` [s],
                ``axis_offset`` (x, z) of the turntable axis in the task frame T [m].
            p_WT: position of the task frame's origin (the goal) in W [m].
        """

        def _construct(self, camera, p_WT=(0.0, 0.0, 0.0), converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.camera, self.p_WT = camera, tuple(p_WT)
            self._camera_step = self.DeclareVectorInputPort("camera_step", 1)
            error = getattr(camera, "step_error", 0.0)
            self._gain = None
            if error > 0.0:
                self._gain = imperfect_truth.systematic_gains(error, camera.seed, "camera.step_error", 1)
            theta0 = float(camera.theta0)
            state_index = self.DeclareDiscreteState(np.array([theta0] if self._gain is None else [theta0, theta0]))
            if self._gain is None:
                self.DeclareStateOutputPort("theta", state_index)
            else:
                self.DeclareVectorOutputPort("theta", 1, self._state_entry(0), {self.xd_ticket()})
            calc_pose = self._calc_pose_float if T is float else self._calc_pose
            self.DeclareVectorOutputPort("X_WC", POSE_VECTOR_SIZE, calc_pose, prerequisites_of_calc={self.xd_ticket()})
            believed = 0 if self._gain is None else 1
            self.DeclareVectorOutputPort("theta_commanded", 1, self._state_entry(believed), {self.xd_ticket()})
            self.DeclarePeriodicDiscreteUpdateEvent(camera.period, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.camera, other.p_WT, converter=converter)

        @property
        def step_gain(self):
            """The executed camera step's multiplier 1 + g (1 for exact steps)."""
            return 1.0 if self._gain is None else float(self._gain[0])

        def _state_entry(self, index):
            def calc(context, output):
                output.SetAtIndex(0, context.get_discrete_state_vector().GetAtIndex(index))

            return calc

        def _update(self, context, discrete_state):
            theta = context.get_discrete_state_vector().CopyToVector()
            step = self._camera_step.Eval(context)
            if self._gain is None:
                discrete_state.get_mutable_vector().set_value(theta + step)
            else:  # [the true angle, the commanded one]
                discrete_state.get_mutable_vector().set_value(theta + np.concatenate([step * self._gain, step]))

        def _calc_pose(self, context, output):
            theta = context.get_discrete_state_vector().CopyToVector()[0]
            output.set_value(camera_pose_in_world(theta, self.camera.r, self.camera.axis_offset, self.p_WT))

        def _calc_pose_float(self, context, output):
            theta = context.get_discrete_state_vector().GetAtIndex(0)
            output.set_value(float_kernels.camera_pose_vector(theta, self.camera.r, self.camera.axis_offset, self.p_WT))

    return Impl


TurntableCamera = TurntableCamera_[None]
