"""Which cameras of a stereo pair see the rods at each step (seed sec. 3: occluded stereo)."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.scalar import values_of


@dataclass(frozen=True)
class OcclusionParameters:
    """Args:
        camera_count: number of cameras n.
        probability: each camera is occluded independently with this probability per step
            (used when ``pattern`` is empty).
        pattern: rows of n 0/1 availabilities, cycled step by step (overrides probability).
        seed: seed of the random occlusions; step j's draw depends only on (seed, j).
        period: look-and-move period [s].
    """
    camera_count: int
    probability: float = 0.0
    pattern: tuple = field(default_factory=tuple)
    seed: int = 0
    period: float = 1.0

    def available(self, step_index):
        """(n,) bool availability of each camera at step j."""
        if self.pattern:
            return np.asarray(self.pattern[step_index % len(self.pattern)], dtype=float) > 0.5
        draw = np.random.default_rng([self.seed, step_index]).random(self.camera_count)
        return draw >= self.probability


@TemplateSystem.define("OcclusionSchedule_", T_list=(float, AutoDiffXd))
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
            params: :class:`OcclusionParameters`.
        """

        def _construct(self, params, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.params = params
            self.DeclareVectorInputPort("measured_valid", params.camera_count)
            self._step_index = self.DeclareDiscreteState(1)
            self.DeclareVectorOutputPort("valid", params.camera_count, self._calc_valid)
            self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def _step(self, context):
            return int(round(values_of(context.get_discrete_state_vector().CopyToVector())[0]))

        def _calc_valid(self, context, output):
            measured = values_of(self.get_input_port(0).Eval(context)) > 0.5
            available = self.params.available(self._step(context))
            output.set_value((measured & available).astype(float))

        def _update(self, context, discrete_state):
            discrete_state.get_mutable_vector().set_value(
                context.get_discrete_state_vector().CopyToVector() + 1.0)

    return Impl


OcclusionSchedule = OcclusionSchedule_[None]
