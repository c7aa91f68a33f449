"""A free-flying camera: its pose is its discrete state, its command the camera's velocity."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths.ibvs import TWIST_SIZE, integrate_camera, object_pose_vector


@TemplateSystem.define("FreeFlyingCamera_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def FreeFlyingCamera_(T):

    class Impl(LeafSystem_[T]):
        """An eye-in-hand camera on an ideal free-flying base (ViSP's vpSimulatorCamera).

        .. pydrake_system::

            name: FreeFlyingCamera
            input_ports:
            - velocity
            output_ports:
            - X_WC
            - pose

        Update (one sampling period dt): X_WC[j+1] = X_WC[j] exp(V[j] dt), the SE(3)
        exponential of the twist V dt (:func:`partial_servo.maths.ibvs.integrate_camera`). ``velocity``
        is V = (v_x, v_y, v_z, w_x, w_y, w_z), the camera's spatial velocity in its own frame C
        in visual servoing's order [linear; angular] [m/s, rad/s] (Drake's SpatialVelocity is
        [angular; linear]). Outputs (state only): ``X_WC``, the 12-vector row-major
        [R_WC | p_WC] (C: +x right, +y down, +z forward); ``pose``, ViSP's pose vector
        (t [m], theta u [rad]) of X_CW = X_WC^-1, i.e. cMo when the object frame is the world
        frame (as in the IBVS diagram).

        Args:
            X_WC0: (12,) initial camera pose.
            period: sampling period dt [s].
        """

        def _construct(self, X_WC0, period, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.X_WC0 = np.array(X_WC0, dtype=float)
            self.period = float(period)
            self._velocity = self.DeclareVectorInputPort("velocity", TWIST_SIZE)
            state_index = self.DeclareDiscreteState(self.X_WC0)
            self.DeclareStateOutputPort("X_WC", state_index)
            self.DeclareVectorOutputPort("pose", TWIST_SIZE, self._calc_pose, prerequisites_of_calc={self.xd_ticket()})
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.X_WC0, other.period, converter=converter)

        def _update(self, context, discrete_state):
            X_WC = context.get_discrete_state_vector().CopyToVector()
            discrete_state.get_mutable_vector().set_value(
                integrate_camera(X_WC, self._velocity.Eval(context), self.period)
            )

        def _calc_pose(self, context, output):
            output.set_value(object_pose_vector(context.get_discrete_state_vector().CopyToVector()))

    return Impl


FreeFlyingCamera = FreeFlyingCamera_[None]
