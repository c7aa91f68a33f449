"""LeafSystems of the robot cell (double only: they sit next to the renderer, which has no
AutoDiff version). Python runs only at the camera rate; the plant reads state outputs.

Timing within one look-and-move period h (t_j = j h):
    t_j            CrossingPointMeasurement renders image j (the plant as it settled) and
                   publishes E_j, valid_j, the stage, as state;
    t_j + offset   CameraPolicy, ArmMotion and TableCommand read E_j (the controller's move
                   dP_j and the camera step are feedthrough) and set the new desired joint
                   positions and table angle; the plant's implicit PD moves there and settles
                   before t_{j+1}.
"""

import logging
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageLabel16I

from partial_servo.crossing_points import ALIGNMENT, INSERTION, measure

_logger = logging.getLogger(__name__)

REASONS = ["", "rod: fewer than two crossing points", "pipe: fewer than two crossing points",
           "rod's lower end out of view", "pipe's upper end out of view", "rod's end out of view"]


@dataclass(frozen=True)
class CrossingPointParameters:
    """Args:
        rod_label, pipe_label: render labels of the two rods.
        center: principal point (cx, cy) [px]; focal: f [px].
        spacing: line spacing [px] (seed: 20); goal_offset: alignment goal above the pipe [px] (80).
        aligned_px, aligned_slope, aligned_steps, aligned_span: the stage switch: |E_x|, |E_y|
            < aligned_px and |E_alpha| < aligned_slope on ``aligned_steps`` consecutive images
            whose camera angles span at least ``aligned_span`` rad. One view cannot tell an
            error along its optical axis, so the switch needs the views of several angles
            (Theorem 1's spanning condition, in the small).
        period: camera period [s].
    """
    rod_label: int
    pipe_label: int
    center: tuple
    focal: float
    spacing: int = 20
    goal_offset: float = 80.0
    aligned_px: float = 2.0
    aligned_slope: float = 0.02
    aligned_steps: int = 6
    aligned_span: float = 0.6
    period: float = 0.4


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

    Update (camera period, offset 0): render, extract crossing points, segments, endpoints
    (:func:`partial_servo.crossing_points.measure`), switch from alignment to insertion when
    aligned. State: [E (3), valid, stage, aligned_count, reason, renders, lowest and highest
    camera angle of the current aligned run].
    """

    def __init__(self, params):
        super().__init__()
        self.params = params
        # Wall-time instrumentation (not state: it never changes what the system computes).
        self.timers = {"render": 0.0, "measurement": 0.0}
        self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
        self.DeclareVectorInputPort("theta", 1)
        self._state = self.DeclareDiscreteState(np.zeros(10))
        self.DeclareVectorOutputPort("image_error", 3, self._calc_error, {self.xd_ticket()})
        self.DeclareVectorOutputPort("valid", 1, lambda c, o: o.set_value(c.get_discrete_state_vector().value()[3:4]),
                                     {self.xd_ticket()})
        self.DeclareVectorOutputPort("stage", 1, lambda c, o: o.set_value(c.get_discrete_state_vector().value()[4:5]),
                                     {self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._update)

    def _calc_error(self, context, output):
        output.set_value(context.get_discrete_state_vector().value()[:3])

    def measure_image(self, labels, stage):
        p = self.params
        return measure(labels, p.rod_label, p.pipe_label, stage, p.center, p.focal, p.spacing,
                       p.spacing // 2, p.goal_offset)

    def _update(self, context, discrete_state):
        x = np.array(context.get_discrete_state_vector().value())
        start = time.perf_counter()
        labels = self.get_input_port(0).Eval(context).data[:, :, 0]  # renders
        rendered = time.perf_counter()
        self.timers["render"] += rendered - start
        theta = self.get_input_port(1).Eval(context)[0]
        stage, aligned = int(x[4]), int(x[5])
        result = self.measure_image(labels, stage)
        if stage == ALIGNMENT and result.valid:
            p = self.params
            close = (abs(result.E[0]) < p.aligned_px and abs(result.E[1]) < p.aligned_px
                     and abs(result.E[2]) < p.aligned_slope)
            if close:
                x[8], x[9] = (theta, theta) if aligned == 0 else (min(x[8], theta), max(x[9], theta))
                aligned += 1
            else:
                aligned = 0
            if aligned >= p.aligned_steps and x[9] - x[8] >= p.aligned_span:
                stage = INSERTION
                _logger.info("t = %.2f s: aligned, insertion starts", context.get_time())
                result = self.measure_image(labels, stage)
        if not result.valid:
            _logger.debug("t = %.2f s: image not measurable: %s", context.get_time(), result.reason)
        x[:3] = result.E
        x[3] = 1.0 if result.valid else 0.0
        x[4], x[5] = stage, aligned
        x[6] = REASONS.index(result.reason) if result.reason in REASONS else len(REASONS)
        x[7] += 1.0
        self.timers["measurement"] += time.perf_counter() - rendered
        discrete_state.get_mutable_vector().set_value(x)


class ArmMotion(LeafSystem):
    """Moves the arm's desired joint positions by the commanded rod move (task-space IK).

    .. pydrake_system::

        name: ArmMotion
        input_ports:
        - move
        - stage
        output_ports:
        - desired_state

    Update (camera period, at ``offset``): target = s(q_d) + dP in the believed task frame,
    solved by damped least squares (:class:`partial_servo.arm_kinematics.ArmKinematics`); on
    failure (no convergence, a joint limit) the arm holds and the failure is counted. With
    ``push_along_rod`` the insertion stage's vertical move dY is made along the rod's own axis,
    dY (alpha, 1, beta) (the robot knows its rod's direction from its joints): a pure vertical
    push into a tilted pipe drifts off its axis by (alpha_d, beta_d) dY per step, which the
    image loop can only correct in the directions the current view sees. State
    group 0: the desired state [q_d (6), 0 (6)] (a state output, read by the plant's implicit
    PD at the plant rate without Python); group 1: [ik_failures, joint_limit_failures, moves].
    """

    def __init__(self, kinematics, q0, period, offset, push_along_rod=True):
        super().__init__()
        self.kinematics = kinematics
        self.push_along_rod = push_along_rod
        self.timers = {"arm_motion_ik": 0.0}  # wall-time instrumentation, not state
        self.DeclareVectorInputPort("move", 5)
        self.DeclareVectorInputPort("stage", 1)
        desired = self.DeclareDiscreteState(np.concatenate([q0, np.zeros(6)]))
        self._counters = self.DeclareDiscreteState(np.zeros(3))
        self.DeclareStateOutputPort("desired_state", desired)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

    def _update(self, context, discrete_state):
        q_d = np.array(context.get_discrete_state(0).value()[:6])
        counters = np.array(context.get_discrete_state(1).value())
        move = np.array(self.get_input_port(0).Eval(context))
        if np.any(move != 0.0):
            current = self.kinematics.task(q_d)
            if self.push_along_rod and self.get_input_port(1).Eval(context)[0] == INSERTION:
                move[0] += move[1] * current[3]
                move[2] += move[1] * current[4]
            target = current + move
            start = time.perf_counter()
            result = self.kinematics.solve(q_d, target)
            self.timers["arm_motion_ik"] += time.perf_counter() - start
            if result.success:
                q_d = result.q
                counters[2] += 1
            else:
                counters[1 if result.reason == "joint limit" else 0] += 1
                _logger.info("t = %.2f s: IK step failed (%s); the arm holds", context.get_time(), result.reason)
        discrete_state.get_mutable_vector(0).set_value(np.concatenate([q_d, np.zeros(6)]))
        discrete_state.get_mutable_vector(1).set_value(counters)


class TableCommand(LeafSystem):
    """The turntable's commanded angle, stepped by the camera policy.

    .. pydrake_system::

        name: TableCommand
        input_ports:
        - camera_step
        output_ports:
        - desired_state
        - theta

    Update (camera period, at ``offset``): theta <- theta + camera_step. ``desired_state`` =
    [theta, 0] for the table joint's implicit PD (state output); ``theta`` [rad].
    """

    def __init__(self, theta0, period, offset):
        super().__init__()
        self.DeclareVectorInputPort("camera_step", 1)
        state = self.DeclareDiscreteState(np.array([theta0, 0.0]))
        self.DeclareStateOutputPort("desired_state", state)
        self.DeclareVectorOutputPort("theta", 1, lambda c, o: o.set_value(c.get_discrete_state_vector().value()[:1]),
                                     {self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

    def _update(self, context, discrete_state):
        x = np.array(context.get_discrete_state_vector().value())
        x[0] += self.get_input_port(0).Eval(context)[0]
        discrete_state.get_mutable_vector().set_value(x)
