"""Which cameras of a stereo pair see the rods at each step (paper sec. 3: occluded stereo)."""

import sys

from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths.scalar import values_of


@TemplateSystem.define("OcclusionSchedule_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def OcclusionSchedule_(T):

    class Impl(LeafSystem_[T]):
        """Gates each camera's measurement validity with its availability at this step.

        .. pydrake_system::

            name: OcclusionSchedule
            input_ports:
            - measured_valid
            output_ports:
            - valid

        Output: valid_i = measured_valid_i and available_i(j), j the step index (the state).
        Deterministic: a pattern, or draws seeded by (seed, j). Update: j <- j + 1.

        Args:
            occlusion: the stereo task's occlusion block
                (:class:`partial_servo.scenario.Occlusion`: a pattern, or seeded draws).
            camera_count: number of cameras n.
            period: look-and-move period [s].
        """

        def _construct(self, occlusion, camera_count, period, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.occlusion, self.camera_count, self.period = occlusion, int(camera_count), float(period)
            self._measured_valid = self.DeclareVectorInputPort("measured_valid", self.camera_count)
            self._step_index = self.DeclareDiscreteState(1)
            self.DeclareVectorOutputPort("valid", self.camera_count, self._calc_valid)
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.occlusion, other.camera_count, other.period, converter=converter)

        def _step(self, context):
            return int(round(values_of(context.get_discrete_state_vector().CopyToVector())[0]))

        def _calc_valid(self, context, output):
            measured = values_of(self._measured_valid.Eval(context)) > 0.5
            available = self.occlusion.available(self._step(context), self.camera_count)
            output.set_value((measured & available).astype(float))

        def _update(self, context, discrete_state):
            discrete_state.get_mutable_vector().set_value(context.get_discrete_state_vector().CopyToVector() + 1.0)

    return Impl


OcclusionSchedule = OcclusionSchedule_[None]
