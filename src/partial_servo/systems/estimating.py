"""The fewest-looks loop's systems: a multi-view estimator, the controller that moves on its
estimate, and the camera policy that picks the most informative next view. The mathematics is
:mod:`partial_servo.maths.estimating` (batched numpy, batch of one here). Each system is a
scalar-convertible TemplateSystem (float and AutoDiffXd), so the whole fewest-looks diagram can be
linearised by Drake's AD route (:func:`partial_servo.analysis.linearization.one_period_jacobian`);
the discrete decisions (the innovation gate, the confidence, the law, the next view) are made on
values and are constant to first order.

Timing (one period = one look-and-move step j, as in every kinematic diagram): at tick j the
estimator fuses image j into its prior (feedthrough of E_j, valid_j, theta_j and its state), the
controller and the policy read that posterior; at the update the estimator stores the prior of
image j + 1, the posterior moved by the commanded dP_j.
"""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from partial_servo.maths import estimating
from partial_servo.maths.scalar import values_of
from partial_servo.systems.caching import declare_cache_entry

# The law of each move, as the estimating controllers log it (their ``law`` output): the paper's
# law, a move on the multi-view estimate, and (the robot cell's alone) an insertion push made
# open loop on the estimate.
SEED_LAW, ESTIMATE_LAW, PUSH_LAW = 0.0, 1.0, 2.0


@TemplateSystem.define("MultiViewEstimator_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def MultiViewEstimator_(T):

    class Impl(LeafSystem_[T]):
        """The full pose error and the calibration from every image so far and the commanded moves.

        .. pydrake_system::

            name: MultiViewEstimator
            input_ports:
            - image_error
            - valid
            - theta
            - move
            output_ports:
            - estimate
            - state_estimate
            - covariance
            - confident
            - innovation
            - consistent
            - covariance_trace

        Outputs (feedthrough of image j and the state, not of ``move``): the posterior P_hat (p),
        the whole state estimate (P, rho, phi) (n), its covariance (n x n, row-major), ``confident``
        (:func:`partial_servo.maths.estimating.is_confident`), the innovation's d^2 and ``consistent``, and
        the trace of P's covariance weighted by the stop tolerances. Update: the prior of the next
        image (:func:`partial_servo.maths.estimating.predict` with the commanded move). Discrete state:
        [x (n), Sigma (n x n), views].

        Args:
            model: :class:`partial_servo.maths.estimating.EstimatorModel`.
            confident_std: the confidence threshold, in stop tolerances.
            weights: (p,) tolerance weights (:func:`partial_servo.maths.estimating.tolerance_weights`).
            period: the look-and-move period [s]; offset: of the update in the period [s] (the
                robot cell's systems update half a plant step after the image).
        """

        def _construct(self, model, confident_std, weights, period, offset=0.0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.model, self.confident_std, self.weights = model, float(confident_std), np.asarray(weights)
            self.period, self.offset = float(period), float(offset)
            self._trace_weights = np.outer(self.weights, self.weights)
            n, p, m = model.size, model.pose_size, model.error_size
            self._image_error = self.DeclareVectorInputPort("image_error", m)
            self._valid = self.DeclareVectorInputPort("valid", 1)
            self._theta = self.DeclareVectorInputPort("theta", 1)
            self._move = self.DeclareVectorInputPort("move", p)
            x0, sigma0 = estimating.initial_belief(model, 1)
            noise0 = estimating.initial_noise(model, 1)
            self.DeclareDiscreteState(np.concatenate([x0[0], sigma0[0].reshape(-1), [0.0], noise0[0]]))
            image = {self.xd_ticket(), self._image_error.ticket(), self._valid.ticket(), self._theta.ticket()}
            self._posterior = declare_cache_entry(
                self, "posterior of this image", lambda: AbstractValue.Make({}), self._calc_posterior, image
            )
            after = {self._posterior.ticket()}
            outputs = {
                "estimate": (p, lambda post: post["x"][0, :p]),
                "state_estimate": (n, lambda post: post["x"][0]),
                "covariance": (n * n, lambda post: post["sigma"][0].reshape(-1)),
                "confident": (1, lambda post: [float(post["confident"])]),
                "innovation": (1, lambda post: [post["d2"][0]]),
                "consistent": (1, lambda post: [float(post["consistent"][0])]),
                "covariance_trace": (1, lambda post: [post["weighted_trace"]]),
            }
            for name, (size, value) in outputs.items():
                self.DeclareVectorOutputPort(
                    name,
                    size,
                    lambda context, output, value=value: output.set_value(
                        np.asarray(value(self._posterior.Eval(context)))
                    ),
                    after,
                )
            self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other.model, other.confident_std, other.weights, other.period, other.offset, converter=converter
            )

        def _unpack(self, context):
            """(x (1, n), Sigma (1, n, n), views, noise belief (1, 3 + p))."""
            n = self.model.size
            state = context.get_discrete_state_vector().CopyToVector()
            views = n + n * n
            return state[None, :n], state[n:views].reshape(1, n, n), state[views], state[None, views + 1 :]

        def _calc_posterior(self, context, value):
            x, sigma, views, noise = self._unpack(context)
            views = float(values_of(views))
            valid = values_of(self._valid.Eval(context))[0] > 0.5
            post = estimating.update(
                self.model,
                x,
                sigma,
                self._image_error.Eval(context)[None],
                self._theta.Eval(context),
                np.array([valid]),
                values_of(noise),
            )
            post["views"] = views + float(post["fused"][0])
            post["confident"] = bool(
                estimating.is_confident(
                    self.model, post["sigma"], [post["views"]], post["trusted"], self.confident_std, self.weights
                )[0]
            )
            p = self.model.pose_size
            post["weighted_trace"] = np.trace(post["sigma"][0, :p, :p] * self._trace_weights)
            value.set_value(post)

        def _update(self, context, discrete_state):
            post = self._posterior.Eval(context)
            x, sigma, noise = estimating.predict(
                self.model, post["x"], post["sigma"], self._move.Eval(context)[None], post["noise"]
            )
            zero = 0.0 * x[0, 0]  # the scalar type of x (float or AutoDiffXd)
            discrete_state.get_mutable_vector().set_value(
                np.concatenate([x[0], sigma[0].reshape(-1), [zero + post["views"]], zero + noise[0]])
            )

    return Impl


MultiViewEstimator = MultiViewEstimator_[None]


@TemplateSystem.define("EstimatingController_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def EstimatingController_(T):

    class Impl(LeafSystem_[T]):
        """Moves on the multi-view estimate when it is confident, by the paper's law otherwise.

        .. pydrake_system::

            name: EstimatingController
            input_ports:
            - image_error
            - theta
            - valid
            - estimate
            - confident
            output_ports:
            - move
            - law

        Output (feedthrough): dP = -lam_e P_hat when ``confident`` (at least two views, the last
        image consistent, every direction known to within the threshold), else the paper's
        dP = -lam pinv(J_weak(theta)) E (zero when the image is not valid). So every step that is not
        backed by a full-rank, consistent estimate is a step of the paper's controller, and Theorem 1
        covers the run whenever the estimate is never trusted. ``law``: 1 for the estimate, 0 for
        the paper's law.

        On float the paper's law is the closed form of :func:`partial_servo.maths.float_kernels.weak_move`
        where the task has one (as in :class:`partial_servo.systems.JacobianController`).

        Args:
            params: :class:`partial_servo.maths.jacobians.ControllerParameters` (the paper's law).
            lam_estimate: lam_e, the gain on the estimate (1 moves to where the estimate says the
                goal is).
        """

        def _construct(self, params, lam_estimate, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.params, self.lam_estimate = params, float(lam_estimate)
            task = params.task
            self._closed_form = T is float and params.camera_count == 1 and task.float_move is not None
            self._image_error = self.DeclareVectorInputPort("image_error", task.error_size)
            self._theta = self.DeclareVectorInputPort("theta", 1)
            self._valid = self.DeclareVectorInputPort("valid", 1)
            self._estimate = self.DeclareVectorInputPort("estimate", task.pose_size)
            self._confident = self.DeclareVectorInputPort("confident", 1)
            self._decision = declare_cache_entry(
                self,
                "move and law",
                lambda: AbstractValue.Make((None, 0.0)),
                self._calc,
                {self.all_input_ports_ticket()},
            )
            self.DeclareVectorOutputPort(
                "move", task.pose_size, lambda c, o: o.set_value(self._decision.Eval(c)[0]), {self._decision.ticket()}
            )
            self.DeclareVectorOutputPort(
                "law", 1, lambda c, o: o.set_value(np.array([self._decision.Eval(c)[1]])), {self._decision.ticket()}
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other.lam_estimate, converter=converter)

        def _calc(self, context, value):
            if values_of(self._confident.Eval(context))[0] > 0.5:
                value.set_value((-self.lam_estimate * np.asarray(self._estimate.Eval(context)), ESTIMATE_LAW))
                return
            params = self.params
            if self._closed_form:
                move = np.array(
                    params.float_move(self._image_error.Eval(context).tolist(), self._theta.Eval(context)[0])
                )
            else:
                move = params.move(self._image_error.Eval(context), self._theta.Eval(context)[0])
            if not values_of(self._valid.Eval(context))[0] > 0.5:
                move = 0.0 * move
            value.set_value((move, SEED_LAW))

    return Impl


EstimatingController = EstimatingController_[None]


@TemplateSystem.define("ActiveCameraPolicy_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def ActiveCameraPolicy_(T):

    class Impl(LeafSystem_[T]):
        """The camera step that makes the next view the most informative one.

        .. pydrake_system::

            name: ActiveCameraPolicy
            input_ports:
            - state_estimate
            - covariance
            - move
            - theta
            output_ports:
            - camera_step

        Output (feedthrough): :func:`partial_servo.maths.estimating.choose_camera_step`, a full
        step either way, ties going on in the last direction, and on in it once the estimate is
        lost (:func:`partial_servo.maths.next_view.is_lost`: its spread beyond ``confident_std``
        tolerances for :func:`partial_servo.maths.next_view.lost_looks` looks in a row). State:
        the last direction (+1 or -1), first ``first_direction``, and the looks in a row that
        the estimate's spread was beyond the threshold.

        Args:
            model: :class:`partial_servo.maths.estimating.EstimatorModel`; camera_step: the largest step
            [rad]; weights: (p,) tolerance weights; first_direction: +1 or -1; period [s]; offset:
            of the update in the period [s]; confident_std: the estimator's confidence threshold
            in tolerances (None: the choice at every look).
        """

        def _construct(
            self, model, camera_step, weights, first_direction, period, offset=0.0, confident_std=None, converter=None
        ):
            LeafSystem_[T].__init__(self, converter=converter)
            self.confident_std = None if confident_std is None else float(confident_std)
            self.model, self.camera_step, self.weights = model, float(camera_step), np.asarray(weights)
            self.first_direction, self.period, self.offset = float(first_direction), float(period), float(offset)
            n = model.size
            self._state_estimate = self.DeclareVectorInputPort("state_estimate", n)
            self._covariance = self.DeclareVectorInputPort("covariance", n * n)
            self._move = self.DeclareVectorInputPort("move", model.pose_size)
            self._theta = self.DeclareVectorInputPort("theta", 1)
            self.DeclareDiscreteState(np.array([float(first_direction), 0.0]))
            self._camera_step = self.DeclareVectorOutputPort("camera_step", 1, self._calc_step)
            self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.model,
                other.camera_step,
                other.weights,
                other.first_direction,
                other.period,
                other.offset,
                other.confident_std,
                converter=converter,
            )

        def _lost(self, context):
            """(lost (1,), the run of looks not confident, this one included (1,))."""
            if self.confident_std is None:
                return None, np.zeros(1)
            n = self.model.size
            sigma = values_of(self._covariance.Eval(context)).reshape(1, n, n)
            run = values_of(context.get_discrete_state_vector().CopyToVector())[1:2]
            return estimating.is_lost(self.model, sigma, self.weights, self.confident_std, run)

        def _calc_step(self, context, output):
            n = self.model.size
            step, _ = estimating.choose_camera_step(
                self.model,
                values_of(self._state_estimate.Eval(context))[None],
                values_of(self._covariance.Eval(context)).reshape(1, n, n),
                values_of(self._move.Eval(context))[None],
                values_of(self._theta.Eval(context)),
                self.camera_step,
                values_of(context.get_discrete_state_vector().CopyToVector())[0],
                self.weights,
                self._lost(context)[0],
            )
            output.set_value(np.asarray(step, dtype=float))

        def _update(self, context, discrete_state):
            step = values_of(self._camera_step.Eval(context))[0]
            direction = (
                np.sign(step) if step != 0.0 else values_of(context.get_discrete_state_vector().CopyToVector())[0]
            )
            discrete_state.get_mutable_vector().set_value(np.array([direction, self._lost(context)[1][0]]))

    return Impl


ActiveCameraPolicy = ActiveCameraPolicy_[None]
