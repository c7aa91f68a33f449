"""The point-feature measurement of image-based visual servoing: features, error and the
interaction matrix of the points seen from the camera."""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths.frames import POSE_VECTOR_SIZE
from partial_servo.maths.ibvs import INTERACTIONS, TWIST_SIZE, interaction_matrix, project_points
from partial_servo.systems.caching import declare_cache_entry


@TemplateSystem.define("PointFeatureMeasurement_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def PointFeatureMeasurement_(T):

    class Impl(LeafSystem_[T]):
        """Normalised image coordinates of n points, their error and interaction matrix.

        .. pydrake_system::

            name: PointFeatureMeasurement
            input_ports:
            - X_WC
            output_ports:
            - image_error
            - valid
            - jacobian
            - features
            - depth

        Outputs (direct feedthrough of the camera pose): ``features`` s = (x_1, y_1, ..., x_n,
        y_n), x = X/Z, y = Y/Z of the points p_CP; ``depth`` Z (n) [m], the true depths;
        ``image_error`` E = s - s*; ``jacobian`` the interaction matrix L_e (2n x 6, row-major)
        of the chosen kind (``current`` L(s, Z), ``desired`` L(s*, Z*), ``mean`` their mean;
        :func:`partial_servo.maths.ibvs.interaction_matrix`), which maps the camera's velocity
        (v, w) in C to ds/dt; ``valid`` 1 when every point is in front of the camera (else 0
        and every other output 0).

        Args:
            p_WP: (n, 3) the object's points in W [m].
            s_star: (2n,) the desired features; Z_star: (n,) their depths [m].
            interaction: ``current``, ``desired`` or ``mean``.
        """

        def _construct(self, p_WP, s_star, Z_star, interaction, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            if interaction not in INTERACTIONS:
                raise ValueError(f"interaction must be one of {', '.join(INTERACTIONS)}; got {interaction!r}")
            self.p_WP = np.array(p_WP, dtype=float).reshape(-1, 3)
            self.s_star, self.Z_star = np.array(s_star, dtype=float), np.array(Z_star, dtype=float)
            self.interaction = interaction
            n = self.p_WP.shape[0]
            self._X_WC = self.DeclareVectorInputPort("X_WC", POSE_VECTOR_SIZE)
            # Every output comes from one projection, computed once per context.
            self._cache = declare_cache_entry(
                self,
                "point features (s, Z, E, L, valid)",
                lambda: AbstractValue.Make((None,) * 5),
                self._calc_features,
                {self.all_input_ports_ticket()},
            )
            ticket = {self._cache.ticket()}
            for name, size, index in (
                ("image_error", 2 * n, 2),
                ("valid", 1, 4),
                ("jacobian", 2 * n * TWIST_SIZE, 3),
                ("features", 2 * n, 0),
                ("depth", n, 1),
            ):
                self.DeclareVectorOutputPort(name, size, self._output(index), ticket)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.p_WP, other.s_star, other.Z_star, other.interaction, converter=converter)

        def _calc_features(self, context, value):
            s, Z, valid = project_points(self._X_WC.Eval(context), self.p_WP)
            if valid:
                E = s - self.s_star
                L = interaction_matrix(self.interaction, s, Z, self.s_star, self.Z_star).reshape(-1)
            else:
                E, L = 0.0 * s, np.zeros(s.size * TWIST_SIZE)
            value.set_value((s, Z, E, L, np.array([1.0 if valid else 0.0])))

        def _output(self, index):
            def calc(context, output):
                output.set_value(self._cache.Eval(context)[index])

            return calc

    return Impl


PointFeatureMeasurement = PointFeatureMeasurement_[None]
