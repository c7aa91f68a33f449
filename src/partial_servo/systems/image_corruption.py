"""What the imperfect truth does to one camera's images: Gaussian pixel noise
(``camera.pixel_noise``: :class:`PixelNoise`), outliers and lost images
(``camera.outlier_probability``, ``camera.outlier_px``, ``camera.dropout_probability``:
:class:`ImageCorruption`)."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths import imperfect_truth
from partial_servo.maths.scalar import values_of


@TemplateSystem.define("PixelNoise_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def PixelNoise_(T):

    class Impl(LeafSystem_[T]):
        """The Gaussian pixel noise of one camera's images, one draw per image.

        .. pydrake_system::

            name: PixelNoise
            output_ports:
            - pixel_noise

        Output at image j (the state, j <- j + 1 each period, a discrete update like the
        loop's): (noise_size,) :func:`partial_servo.maths.imperfect_truth.pixel_noise`, std
        ``camera.pixel_noise`` [px], from ``default_rng([camera.seed, stream, camera_index,
        j])``. A function of (seed, camera, j) only: the image the pipeline logs at look j and
        the one every update at t_j reads are the same draw. (Drake's ``RandomSource`` redraws
        in an unrestricted update that runs before the loop's discrete updates at t_j, so the
        logged look and the executed move would see different noise.) The same draws in the
        AutoDiffXd conversion.

        Args:
            task: the scenario's task block (its ``maths.noise_size``).
            camera: the scenario's camera block (``pixel_noise``, ``seed``, ``period``).
            camera_index: which camera's draws (the stereo pair's cameras draw apart).
        """

        def _construct(self, task, camera, camera_index=0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.task, self.camera, self.camera_index = task, camera, int(camera_index)
            self._drawn = (None, None)  # (j, the draw): one draw per image, however often evaluated
            self.DeclareDiscreteState(1)  # j, the image's index
            self.DeclareVectorOutputPort("pixel_noise", task.maths.noise_size, self._calc, {self.xd_ticket()})
            self.DeclarePeriodicDiscreteUpdateEvent(camera.period, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.task, other.camera, other.camera_index, converter=converter)

        def noise(self, j):
            """(noise_size,) the pixel noise of image j [px]."""
            if self._drawn[0] != j:
                camera = self.camera
                draw = imperfect_truth.pixel_noise(
                    camera.pixel_noise, camera.seed, j, self.task.maths.noise_size, self.camera_index
                )
                self._drawn = (j, draw)
            return self._drawn[1]

        def _calc(self, context, output):
            j = int(round(float(values_of(context.get_discrete_state_vector().GetAtIndex(0)))))
            noise = self.noise(j)
            output.set_value(noise if T is float else np.array([T(v) for v in noise]))

        def _update(self, context, discrete_state):
            discrete_state.get_mutable_vector().set_value(context.get_discrete_state_vector().CopyToVector() + 1.0)

    return Impl


PixelNoise = PixelNoise_[None]


@TemplateSystem.define("ImageCorruption_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def ImageCorruption_(T):

    class Impl(LeafSystem_[T]):
        """Outliers and lost images around an :class:`partial_servo.systems.ImageMeasurement`.

        .. pydrake_system::

            name: ImageCorruption
            input_ports:
            - pixel_noise
            - image_error
            - valid
            output_ports:
            - pixel_noise
            - image_error
            - valid

        Wiring: the noise source -> ``pixel_noise`` -> the measurement's pixel noise; the
        measurement's ``image_error`` and ``valid`` -> here -> the loop. Outputs at image j
        (the state, j <- j + 1 each period): ``pixel_noise`` = the input's + the outlier of
        image j (:func:`partial_servo.maths.imperfect_truth.image_outlier`: one image point
        of the moving object off by ``camera.outlier_px`` [px]); ``image_error`` and ``valid``
        the measurement's, or 0 where image j is lost
        (:func:`partial_servo.maths.imperfect_truth.image_dropped`), as for an occluded view.
        Each output depends on its own input and the state only (no algebraic loop through the
        measurement).

        Args:
            task: the scenario's task block (its ``maths``: the sizes of E and of the noise, the
                coordinates of one image point).
            camera: the scenario's camera block (the knobs, ``seed``, ``period``).
            camera_index: which camera's draws (0 for the turntable camera; the stereo pair's
                i-th camera).
        """

        def _construct(self, task, camera, camera_index=0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.task, self.camera, self.camera_index = task, camera, int(camera_index)
            maths = task.maths
            self._noise_in = self.DeclareVectorInputPort("pixel_noise", maths.noise_size)
            self._error_in = self.DeclareVectorInputPort("image_error", maths.error_size)
            self._valid_in = self.DeclareVectorInputPort("valid", 1)
            self.DeclareDiscreteState(1)  # j, the image's index
            for name, size, port, calc in (
                ("pixel_noise", maths.noise_size, self._noise_in, self._calc_noise),
                ("image_error", maths.error_size, self._error_in, self._calc_error),
                ("valid", 1, self._valid_in, self._calc_valid),
            ):
                self.DeclareVectorOutputPort(name, size, calc, {self.xd_ticket(), port.ticket()})
            self.DeclarePeriodicDiscreteUpdateEvent(camera.period, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.task, other.camera, other.camera_index, converter=converter)

        def image_index(self, context):
            """j, the index of the image that this context's inputs measure."""
            return int(round(float(values_of(context.get_discrete_state_vector().GetAtIndex(0)))))

        def outlier(self, j):
            """(noise_size,) the outlier of image j [px] (zeros for most images)."""
            camera, maths = self.camera, self.task.maths
            probability = camera.outlier_probability if camera.outlier_px > 0.0 else 0.0
            return imperfect_truth.image_outlier(
                probability, camera.outlier_px, camera.seed, j, maths.noise_size, maths.point_size, self.camera_index
            )

        def dropped(self, j):
            """Whether image j is lost."""
            camera = self.camera
            return imperfect_truth.image_dropped(camera.dropout_probability, camera.seed, j, self.camera_index)

        def _calc_noise(self, context, output):
            output.set_value(self._noise_in.Eval(context) + self.outlier(self.image_index(context)))

        def _calc_error(self, context, output):
            E = self._error_in.Eval(context)
            output.set_value(0.0 * E if self.dropped(self.image_index(context)) else E)

        def _calc_valid(self, context, output):
            valid = self._valid_in.Eval(context)
            output.set_value(0.0 * valid if self.dropped(self.image_index(context)) else valid)

        def _update(self, context, discrete_state):
            discrete_state.get_mutable_vector().set_value(context.get_discrete_state_vector().CopyToVector() + 1.0)

    return Impl


ImageCorruption = ImageCorruption_[None]
