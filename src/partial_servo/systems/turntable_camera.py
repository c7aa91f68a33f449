"""A camera on a turntable: discrete camera angle, commanded by a step each period."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths import float_kernels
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

        Update: theta[j+1] = theta[j] + camera_step[j] (one look-and-move period).
        Outputs (from state only): theta [rad], and the camera pose X_WC as a 12-vector
        (row-major [R_WC | p_WC], Drake camera frame: +x right, +y down, +z forward),
        see :mod:`partial_servo.maths.frames`.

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
            state_index = self.DeclareDiscreteState(np.array([float(camera.theta0)]))
            self.DeclareStateOutputPort("theta", state_index)
            calc_pose = self._calc_pose_float if T is float else self._calc_pose
            self.DeclareVectorOutputPort("X_WC", POSE_VECTOR_SIZE, calc_pose, prerequisites_of_calc={self.xd_ticket()})
            self.DeclarePeriodicDiscreteUpdateEvent(camera.period, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.camera, other.p_WT, converter=converter)

        def _update(self, context, discrete_state):
            theta = context.get_discrete_state_vector().CopyToVector()
            step = self._camera_step.Eval(context)
            discrete_state.get_mutable_vector().set_value(theta + step)

        def _calc_pose(self, context, output):
            theta = context.get_discrete_state_vector().CopyToVector()[0]
            output.set_value(camera_pose_in_world(theta, self.camera.r, self.camera.axis_offset, self.p_WT))

        def _calc_pose_float(self, context, output):
            theta = context.get_discrete_state_vector().GetAtIndex(0)
            output.set_value(float_kernels.camera_pose_vector(theta, self.camera.r, self.camera.axis_offset, self.p_WT))

    return Impl


TurntableCamera = TurntableCamera_[None]
