"""The geometric image measurement: the image error E of the object's true pose, under the
weak-perspective or the full-perspective camera model."""

import sys

from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths.frames import POSE_VECTOR_SIZE
from partial_servo.systems.caching import weakly


def float_image_error(task, camera):
    """The task's float kernel of ``task.image_error`` (``task.float_image_error(camera)``, on
    :mod:`partial_servo.maths.float_kernels`) as a function (q, X_WC, noise) -> (E tuple,
    valid), or None when the task has none (then the general function serves floats too)."""
    own = getattr(task, "float_image_error", None)
    return own(camera) if own is not None else None


@TemplateSystem.define("ImageMeasurement_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def ImageMeasurement_(T):

    class Impl(LeafSystem_[T]):
        """Image error E = M - M_d from the object's true pose and the camera pose.

        .. pydrake_system::

            name: ImageMeasurement
            input_ports:
            - object_pose
            - X_WC
            - pixel_noise
            output_ports:
            - image_error
            - valid
            - measurement

        ``measurement``: the abstract (E, valid) that the other two read, computed once per
        context (an output port rather than a cache entry: :mod:`partial_servo.systems.caching`).

        Output: E (paper eq. 8 for the rod, eq. 3's ix for the point) under the camera's model
        (``camera.measurement``: ``weak`` or ``perspective``), with ``pixel_noise`` [px] added to
        the moving object's image points; ``valid`` is 1 when E is defined (every point in front
        of the camera, slopes defined) and 0 otherwise (then E = 0). Direct feedthrough: the
        image of step j is taken of the pose of step j, before the j-th move. On float the
        point and rod tasks use their kernels in :mod:`partial_servo.maths.float_kernels` (the same
        E and validity, tested against the general functions).

        Args:
            task: the scenario's task block (:mod:`partial_servo.scenario`): its geometry and
                ``image_error`` (:mod:`partial_servo.maths.projection`).
            camera: the scenario's camera block (the true f and camera model).
        """

        def _construct(self, task, camera, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.task, self.camera = task, camera
            maths = task.maths
            self._object_pose = self.DeclareVectorInputPort("object_pose", maths.pose_size)
            self._X_WC = self.DeclareVectorInputPort("X_WC", POSE_VECTOR_SIZE)
            self._pixel_noise = self.DeclareVectorInputPort("pixel_noise", maths.noise_size)
            self._float_image_error = float_image_error(task, camera) if T is float else None
            calc = self._calc_measurement if self._float_image_error is None else self._calc_measurement_float
            # Both outputs come from one projection, computed once per context: an output port,
            # cached by Drake as a cache entry is, and one that lets the system be freed
            # (systems/caching.py).
            self._measurement_cache = self.DeclareAbstractOutputPort(
                "measurement", lambda: AbstractValue.Make((None, False)), weakly(calc), {self.all_input_ports_ticket()}
            )
            self.DeclareVectorOutputPort(
                "image_error", maths.error_size, self._calc_error, {self.all_input_ports_ticket()}
            )
            self.DeclareVectorOutputPort("valid", 1, self._calc_valid, {self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.task, other.camera, converter=converter)

        def _calc_measurement(self, context, value):
            E, valid = self.task.image_error(
                self._object_pose.Eval(context), self._X_WC.Eval(context), self.camera, self._pixel_noise.Eval(context)
            )
            value.set_value((E, bool(valid)))

        def _calc_measurement_float(self, context, value):
            value.set_value(
                self._float_image_error(
                    self._object_pose.Eval(context).tolist(),
                    self._X_WC.Eval(context).tolist(),
                    self._pixel_noise.Eval(context).tolist(),
                )
            )

        def _calc_error(self, context, output):
            output.set_value(self._measurement_cache.Eval(context)[0])

        def _calc_valid(self, context, output):
            output.SetAtIndex(0, 1.0 if self._measurement_cache.Eval(context)[1] else 0.0)

    return Impl


ImageMeasurement = ImageMeasurement_[None]
