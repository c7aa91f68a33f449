"""LeafSystems of the robot cell (double only: they sit next to the renderer, which has no
AutoDiff version). Python runs only at the camera rate; the plant reads state outputs.

Timing within one look-and-move period h (t_j = j h), with d half a plant step:
    t_j            CrossingPointMeasurement renders image j (the plant as it settled after
                   move j - 1) and publishes E_j, valid_j and the stage as state;
    t_j + d        the pipeline samples step j (the true state, E_j, the controller's move dP_j
                   and the policy's camera step, both feedthrough of E_j: ``sample_offset``);
                   then CameraPolicy, ArmMotion and TableCommand update (their ``offset`` d):
                   the new desired joint positions and table angle, which the plant's implicit
                   PD reaches before t_{j+1}.
So row j of every log holds step j's quantities, as in the kinematic diagrams.
"""

import logging
from dataclasses import dataclass

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageLabel16I

from partial_servo.cell.crossing_points import INSERTION, AlignmentRun, measure, next_stage, push_along_rod

_logger = logging.getLogger(__name__)

REASONS = ["", "rod: fewer than two crossing points", "pipe: fewer than two crossing points",
           "rod's lower end out of view", "pipe's upper end out of view", "rod's end out of view"]

MeasurementState = namedview("MeasurementState", ["ix", "iy", "i_alpha", "valid", "stage", "aligned_count",
                                                  "reason", "renders", "theta_low", "theta_high"])
ArmCounters = namedview("ArmCounters", ["ik_failures", "joint_limit_failures", "moves"])


@dataclass(frozen=True)
class CrossingPointParameters:
    """Args:
        rod_label, pipe_label: render labels of the two rods.
        center: principal point (cx, cy) [px]; focal: f [px].
        spacing: line spacing [px] (seed: 20); goal_offset: alignment goal above the pipe [px].
        alignment: the stage switch (:class:`partial_servo.scenario.Alignment`).
        period: camera period h [s].
    """
    rod_label: int
    pipe_label: int
    center: tuple
    focal: float
    spacing: int
    goal_offset: float
    alignment: object
    period: float


class CrossingPointMeasurement(LeafSystem):
    """Image error from the rendered label image, two stages (seed sec. 5).

    .. pydrake_system::

        name: CrossingPointMeasurement
        input_ports:
        - label_image
        - theta
        output_ports:
        - image_error
        - valid
        - stage
        - renders

    Update (every period at offset 0): render, extract
    crossing points, segments, endpoints (:func:`partial_servo.cell.crossing_points.measure`),
    and switch from alignment to insertion when aligned
    (:func:`partial_servo.cell.crossing_points.next_stage`). State: :data:`MeasurementState`.
    """

    def __init__(self, params):
        super().__init__()
        self.params = params
        self._label_image = self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
        self._theta = self.DeclareVectorInputPort("theta", 1)
        self.DeclareDiscreteState(len(MeasurementState._fields))
        for name, entries in (("image_error", slice(0, 3)), ("valid", slice(3, 4)), ("stage", slice(4, 5)),
                              ("renders", slice(7, 8))):
            self.DeclareVectorOutputPort(
                name, entries.stop - entries.start,
                lambda context, output, entries=entries: output.set_value(
                    context.get_discrete_state_vector().value()[entries]),
                {self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._update)

    def measure_image(self, labels, stage):
        """The crossing-point measurement of a label image (H, W) in the given stage."""
        p = self.params
        return measure(labels, p.rod_label, p.pipe_label, stage, p.center, p.focal, p.spacing,
                       p.spacing // 2, p.goal_offset)

    def _update(self, context, discrete_state):
        x = MeasurementState(context.get_discrete_state_vector().CopyToVector())
        labels = self._label_image.Eval(context).data[:, :, 0]  # renders
        theta = self._theta.Eval(context)[0]
        run = AlignmentRun(int(x.stage), int(x.aligned_count), x.theta_low, x.theta_high)
        result = self.measure_image(labels, run.stage)
        after = next_stage(run, result.E, result.valid, theta, self.params.alignment)
        if after.stage != run.stage:
            _logger.info("t = %.2f s: aligned, insertion starts", context.get_time())
            result = self.measure_image(labels, after.stage)
        if not result.valid:
            _logger.debug("t = %.2f s: image not measurable: %s", context.get_time(), result.reason)
        x.ix, x.iy, x.i_alpha = result.E
        x.valid = 1.0 if result.valid else 0.0
        x.stage, x.aligned_count = after.stage, after.count
        x.theta_low, x.theta_high = after.theta_low, after.theta_high
        x.reason = REASONS.index(result.reason) if result.reason in REASONS else len(REASONS)
        x.renders += 1.0
        discrete_state.get_mutable_vector().set_value(x[:])


class ArmMotion(LeafSystem):
    """Moves the arm's desired joint positions by the commanded rod move (task-space IK).

    .. pydrake_system::

        name: ArmMotion
        input_ports:
        - move
        - stage
        output_ports:
        - desired_state
        - counters

    Update (every period at ``offset``, after the image): target = s(q_d) + dP in the believed task frame, solved
    by :meth:`partial_servo.cell.arm_kinematics.ArmKinematics.solve`; on failure (no
    convergence, a joint limit) the arm holds and the failure is counted. With
    ``push_along_rod`` the insertion stage's move follows the rod's axis
    (:func:`partial_servo.cell.crossing_points.push_along_rod`). State group 0: the desired
    state [q_d (6), 0 (6)] (a state output, read by the plant's implicit PD at the plant rate
    without Python); group 1: :data:`ArmCounters`.
    """

    def __init__(self, kinematics, q0, period, offset, push_along_rod=True):
        super().__init__()
        self.kinematics = kinematics
        self.push_along_rod = push_along_rod
        self._move = self.DeclareVectorInputPort("move", 5)
        self._stage = self.DeclareVectorInputPort("stage", 1)
        desired = self.DeclareDiscreteState(np.concatenate([q0, np.zeros(6)]))
        counters = self.DeclareDiscreteState(len(ArmCounters._fields))
        self.DeclareStateOutputPort("desired_state", desired)
        self.DeclareStateOutputPort("counters", counters)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

    def _update(self, context, discrete_state):
        q_d = np.array(context.get_discrete_state(0).value()[:6])
        counters = ArmCounters(context.get_discrete_state(1).CopyToVector())
        move = np.array(self._move.Eval(context))
        if np.any(move != 0.0):
            current = self.kinematics.task(q_d)
            if self.push_along_rod and self._stage.Eval(context)[0] == INSERTION:
                move = push_along_rod(move, current[3:5])
            result = self.kinematics.solve(q_d, current + move)
            if result.success:
                q_d = result.q
                counters.moves += 1
            elif result.reason == "joint limit":
                counters.joint_limit_failures += 1
            else:
                counters.ik_failures += 1
            if not result.success:
                _logger.info("t = %.2f s: IK step failed (%s); the arm holds", context.get_time(), result.reason)
        discrete_state.get_mutable_vector(0).set_value(np.concatenate([q_d, np.zeros(6)]))
        discrete_state.get_mutable_vector(1).set_value(counters[:])


class TableCommand(LeafSystem):
    """The turntable's commanded angle, stepped by the camera policy.

    .. pydrake_system::

        name: TableCommand
        input_ports:
        - camera_step
        output_ports:
        - desired_state
        - theta

    Update (every period at ``offset``, after the image): theta <- theta + camera_step. ``desired_state`` =
    [theta, 0] for the table joint's implicit PD (state output); ``theta`` [rad].
    """

    def __init__(self, theta0, period, offset):
        super().__init__()
        self._camera_step = self.DeclareVectorInputPort("camera_step", 1)
        state = self.DeclareDiscreteState(np.array([theta0, 0.0]))
        self.DeclareStateOutputPort("desired_state", state)
        self.DeclareVectorOutputPort("theta", 1, lambda c, o: o.set_value(c.get_discrete_state_vector().value()[:1]),
                                     {self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

    def _update(self, context, discrete_state):
        x = np.array(context.get_discrete_state_vector().value())
        x[0] += self._camera_step.Eval(context)[0]
        discrete_state.get_mutable_vector().set_value(x)
