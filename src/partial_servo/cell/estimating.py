"""The robot cell in few looks: the multi-view estimator of :mod:`partial_servo.maths.estimating` on
the cell's alignment-stage measurements, a hover target computed from its estimate, and an
insertion pushed along the rod in a few long moves.

The estimator's measurement model (:class:`CellAlignmentModel`) is the analytic form of what
:func:`partial_servo.cell.crossing_points.measure` returns in the alignment stage: the rod
task's image error (paper eq. 8, full perspective) with the goal ``goal_offset_px`` above the
pipe's upper end along the pipe's image line (:func:`partial_servo.maths.projection.rod_image_error`
with ``goal_offset``). Its pose is P relative to the pipe's top (the goal pose of the rod
tasks), so the estimate says where the rod is; the hover target is where that goal point is
under the *estimated* calibration, s = goal_offset_px r_est / f_est along the pipe's axis.

:class:`CellEstimatingController` then runs the cell's two stages itself (the measurement's
own switch is off):

- alignment: dP = -lam_e (P_hat - P_hover) once the estimate is confident, the paper's
  dP = -lam pinv(J) E before that. The stage switches when the estimate is confident, within
  the alignment tolerances of the hover (|position| < ``alignment.px`` / k_hat, |slopes| <
  ``alignment.slope``), and the images agree: |ix| < ``alignment.px`` [px], |i_alpha| <
  ``alignment.slope`` on ``alignment.steps`` consecutive images spanning ``alignment.span``
  rad (:func:`partial_servo.cell.crossing_points.next_stage`: at least two views far apart;
  iy is not checked, the push plan takes the height from the estimate);
- insertion: open loop on the estimate, pushes of at most ``task.insertion_push`` [m] (as dY,
  made along the rod's own axis by ArmMotion) until s + the insertion depth (+4 mm) has been
  pushed, then 4 mm per look until the plant's rod end is at depth (the pipeline stops) or has
  jammed.
"""

from dataclasses import dataclass, replace
from functools import partial

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from partial_servo.cell.crossing_points import ALIGNMENT, INSERTION, AlignmentRun, next_stage
from partial_servo.maths.estimating import PoseErrorMeasurement
from partial_servo.maths.measurement_derivatives import rod_linearization
from partial_servo.maths.projection import rod_image_error
from partial_servo.maths.tasks import ROD_3D
from partial_servo.systems.caching import declare_cache_entry
from partial_servo.systems.estimating import ESTIMATE_LAW, PUSH_LAW, SEED_LAW

# Pushes beyond the planned distance [m of dY per look], and the planned overshoot [m].
EXTRA_PUSH = 0.004
PUSH_MARGIN = 0.004

ControllerState = namedview("ControllerState", ["stage", "count", "theta_low", "theta_high", "pushed", "planned"])


@dataclass(frozen=True)
class CellAlignmentModel:
    """The estimator's task: the cell's alignment-stage image error as a function of the pose.

    Has the rod tasks' ``goal_pose`` and ``image_error`` for the estimator's measurement
    :class:`partial_servo.maths.estimating.EstimatorModel`. Pose: absolute (X, Y, Z, alpha, beta) of
    the rod's lower end in the task frame (origin at the pipe's top).
    """

    alpha_d: float
    beta_d: float
    rod_length: float
    pipe_length: float
    goal_offset_px: float

    maths = ROD_3D

    @classmethod
    def of(cls, task):
        return cls(task.alpha_d, task.beta_d, task.rod_length, task.pipe_length, task.goal_offset_px)

    def goal_pose(self):
        return np.array([0.0, 0.0, 0.0, self.alpha_d, self.beta_d])

    def image_error(self, q, X_WC, camera, noise=None):
        return rod_image_error(
            q,
            X_WC,
            camera.f,
            camera.measurement,
            self.alpha_d,
            self.beta_d,
            self.rod_length,
            self.pipe_length,
            (0.0, 0.0, 0.0),
            noise,
            goal_offset=self.goal_offset_px,
        )

    def linearized_image_error(self):
        """:meth:`image_error` of the pose error with its derivatives in closed form, for the
        estimator (:func:`partial_servo.maths.measurement_derivatives.rod_linearization`)."""
        kind = type(self)
        if kind.image_error is not CellAlignmentModel.image_error or kind.goal_pose is not CellAlignmentModel.goal_pose:
            return None  # a subclass measures its own way
        return partial(
            rod_linearization,
            alpha_d=self.alpha_d,
            beta_d=self.beta_d,
            rod_length=self.rod_length,
            pipe_length=self.pipe_length,
            goal_offset=self.goal_offset_px,
        )


def cell_estimator_model(scenario):
    """The scenario's :class:`partial_servo.maths.estimating.EstimatorModel` with the cell's model."""
    return replace(scenario.estimator_model(), measure=PoseErrorMeasurement(CellAlignmentModel.of(scenario.task)))


def hover_offset(model, task, state_estimate):
    """P_hover - P_goal (5,): the point ``goal_offset_px`` above the pipe's top along its axis
    under the estimated calibration (r_hat e^rho, f_hat e^phi): s (alpha_d, 1, beta_d, 0, 0) with
    s = goal_offset_px r / f (the camera's distance to the pipe's top is r)."""
    p = model.pose_size
    r = model.r_hat * np.exp(state_estimate[p])
    f = model.f_hat * np.exp(state_estimate[p + 1])
    s = task.goal_offset_px * r / f
    return np.array([s * task.alpha_d, s, s * task.beta_d, 0.0, 0.0])


class CellEstimatingController(LeafSystem):
    """The cell's two stages on the multi-view estimate (see the module's docstring).

    .. pydrake_system::

        name: CellEstimatingController
        input_ports:
        - image_error
        - theta
        - valid
        - state_estimate
        - confident
        output_ports:
        - move
        - stage
        - law

    Outputs (feedthrough of image j and the state): the move dP_j, the stage in which it is made
    (the switch decided on image j applies to move j) and the law (:data:`SEED_LAW`,
    :data:`ESTIMATE_LAW`, :data:`PUSH_LAW`). Update (every period at ``offset``, with the arm):
    the stage, the run of aligned images, the distance pushed and planned
    (:data:`ControllerState`).

    Args:
        params: the paper's law (:class:`partial_servo.maths.jacobians.ControllerParameters`).
        lam_estimate: lam_e; model: the estimator's model (:func:`cell_estimator_model`).
        task: the InsertionCell (alignment tolerances, insertion depth and push).
        period, offset: the look-and-move period and the update's offset [s].
    """

    def __init__(self, params, lam_estimate, model, task, period, offset):
        super().__init__()
        self.params, self.lam_estimate, self.model, self.task = params, float(lam_estimate), model, task
        self._image_error = self.DeclareVectorInputPort("image_error", 3)
        self._theta = self.DeclareVectorInputPort("theta", 1)
        self._valid = self.DeclareVectorInputPort("valid", 1)
        self._state_estimate = self.DeclareVectorInputPort("state_estimate", model.size)
        self._confident = self.DeclareVectorInputPort("confident", 1)
        self.DeclareDiscreteState(np.array([ALIGNMENT, 0.0, 0.0, 0.0, 0.0, 0.0]))
        # decide() once per image: its three outputs and the update read the one decision.
        self._decision = declare_cache_entry(
            self,
            "move, state and law",
            lambda: AbstractValue.Make((None, None, 0.0)),
            self._calc_decision,
            {self.all_input_ports_ticket(), self.xd_ticket()},
        )
        ticket = {self._decision.ticket()}
        self.DeclareVectorOutputPort("move", 5, lambda c, o: o.set_value(self._decision.Eval(c)[0]), ticket)
        self.DeclareVectorOutputPort("stage", 1, lambda c, o: o.set_value([self._decision.Eval(c)[1].stage]), ticket)
        self.DeclareVectorOutputPort("law", 1, lambda c, o: o.set_value([self._decision.Eval(c)[2]]), ticket)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

    def _calc_decision(self, context, value):
        value.set_value(self.decide(context))

    def decide(self, context):
        """(move (5,), the state after image j (ControllerState), law) for the image at hand."""
        x = ControllerState(context.get_discrete_state_vector().CopyToVector())
        E = np.asarray(self._image_error.Eval(context))
        valid = self._valid.Eval(context)[0] > 0.5
        theta = self._theta.Eval(context)[0]
        estimate = np.asarray(self._state_estimate.Eval(context))
        confident = self._confident.Eval(context)[0] > 0.5
        task, alignment = self.task, self.task.alignment
        if x.stage == ALIGNMENT:
            error = estimate[:5] - hover_offset(self.model, self.task, estimate)
            k_hat = self.params.k
            close = bool(
                confident
                and np.all(np.abs(error[:3]) < alignment.px / k_hat)
                and np.all(np.abs(error[3:]) < alignment.slope)
            )
            run = next_stage(
                AlignmentRun(ALIGNMENT, int(x.count), x.theta_low, x.theta_high),
                E,
                valid,
                theta,
                alignment,
                confirmed=close,
            )
            x.count, x.theta_low, x.theta_high = run.count, run.theta_low, run.theta_high
            if run.stage == ALIGNMENT:
                if confident:
                    return -self.lam_estimate * error, x, ESTIMATE_LAW
                move = self.params.move(E, theta) if valid else np.zeros(5)
                return move, x, SEED_LAW
            # Switch: plan the push down to the depth from where the estimate puts the rod's end
            # (P_hat's Y is its height above the pipe's top); the first push also removes the
            # remaining lateral and slope errors.
            x.stage = INSERTION
            axis = np.array([task.alpha_d, 1.0, task.beta_d])
            x.planned = float(estimate[1] + task.insertion_depth / np.linalg.norm(axis) + PUSH_MARGIN)
            correction = -self.lam_estimate * error
        else:
            correction = np.zeros(5)
        remaining = x.planned - x.pushed
        push = min(task.insertion_push, remaining) if remaining > EXTRA_PUSH else EXTRA_PUSH
        x.pushed += push
        correction[1] = -push
        return correction, x, PUSH_LAW

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector().set_value(self._decision.Eval(context)[1][:])
