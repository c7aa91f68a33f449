"""The geometric image measurement: the image error E of the object's true pose."""

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.frames import POSE_VECTOR_SIZE
from partial_servo.projection import check_measurement_model, point_image_error, rod_image_error
from partial_servo.tasks import get_task


@dataclass(frozen=True)
class MeasurementParameters:
    """Args:
        task: "point_2d" or "rod_3d".
        model: "weak" or "perspective" (the *true* camera model).
        f: the true focal length [px].
        alpha_d, beta_d: the pipe's direction (alpha_d, 1, beta_d) (rod task).
        rod_length, pipe_length: [m] (rod task).
        p_WT: the goal's position in W [m].
    """
    task: str
    model: str
    f: float
    alpha_d: float = 0.0
    beta_d: float = 0.0
    rod_length: float = 0.1
    pipe_length: float = 0.1
    p_WT: tuple = (0.0, 0.0, 0.0)

    def image_error(self, q, X_WC, noise=None):
        """(E, valid) of the true pose q seen from X_WC; see :mod:`partial_servo.projection`."""
        if self.task == "point_2d":
            return point_image_error(q, X_WC, self.f, self.model, self.p_WT, noise)
        return rod_image_error(q, X_WC, self.f, self.model, self.alpha_d, self.beta_d,
                               self.rod_length, self.pipe_length, self.p_WT, noise)


@TemplateSystem.define("WeakPerspectiveMeasurement_", T_list=(float, AutoDiffXd))
def WeakPerspectiveMeasurement_(T):

    class Impl(LeafSystem_[T]):
        """Image error E = M - M_d from the object's true pose and the camera pose.

        .. pydrake_system::

            name: WeakPerspectiveMeasurement
            input_ports:
            - object_pose
            - X_WC
            - pixel_noise
            output_ports:
            - image_error
            - valid

        Output: E (seed eq. 8 for the rod, eq. 3's ix for the point) under the weak or full
        perspective model, with ``pixel_noise`` [px] added to the moving object's image points;
        ``valid`` is 1 when E is defined (every point in front of the camera, slopes defined)
        and 0 otherwise (then E = 0). Direct feedthrough: the image of step j is taken of the
        pose of step j, before the j-th move.

        Args:
            params: :class:`MeasurementParameters`.
        """

        def _construct(self, params, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            check_measurement_model(params.model)
            self.params = params
            self.task = get_task(params.task)
            self.DeclareVectorInputPort("object_pose", self.task.pose_size)
            self.DeclareVectorInputPort("X_WC", POSE_VECTOR_SIZE)
            self.DeclareVectorInputPort("pixel_noise", self.task.noise_size)
            # Both outputs come from one projection, computed once per context.
            self._measurement_cache = self.DeclareCacheEntry(
                "image measurement (E, valid)",
                ValueProducer(allocate=lambda: AbstractValue.Make((None, False)),
                              calc=self._calc_measurement),
                {self.all_input_ports_ticket()})
            self.DeclareVectorOutputPort("image_error", self.task.error_size, self._calc_error,
                                         {self._measurement_cache.ticket()})
            self.DeclareVectorOutputPort("valid", 1, self._calc_valid,
                                         {self._measurement_cache.ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def _calc_measurement(self, context, value):
            q = self.get_input_port(0).Eval(context)
            X_WC = self.get_input_port(1).Eval(context)
            noise = self.get_input_port(2).Eval(context)
            E, valid = self.params.image_error(q, X_WC, noise)
            value.set_value((E, bool(valid)))

        def _calc_error(self, context, output):
            output.set_value(self._measurement_cache.Eval(context)[0])

        def _calc_valid(self, context, output):
            valid = self._measurement_cache.Eval(context)[1]
            output.set_value(np.array([1.0 if valid else 0.0]))

    return Impl


WeakPerspectiveMeasurement = WeakPerspectiveMeasurement_[None]
