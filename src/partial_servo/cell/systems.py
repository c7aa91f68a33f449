"""LeafSystems of the robot cell (double only: they sit next to the renderer, which has no
AutoDiff version). Python runs only at the camera rate; the plant reads state outputs.

Timing within one look-and-move period h (t_j = j h), with d half a plant step::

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
from pydrake.systems.sensors import ImageLabel16I, ImageRgba8U

from partial_servo.cell.colour_image import NoisyImage, measure_colour
from partial_servo.cell.crossing_points import (
    ALIGNMENT,
    INSERTION,
    AlignmentRun,
    CrossingMeasurement,
    measure,
    next_stage,
    push_along_rod,
)
from partial_servo.maths import imperfect_truth

_logger = logging.getLogger(__name__)

REASONS = [
    "",
    "rod: fewer than two crossing points",
    "pipe: fewer than two crossing points",
    "rod's lower end out of view",
    "pipe's upper end out of view",
    "rod's end out of view",
    "image lost (camera.dropout_probability)",
    "image stale or missing (its capture time is further than cell.max_image_age from the look)",
]
LOST, STALE = REASONS[6], REASONS[7]

MeasurementState = namedview(
    "MeasurementState",
    ["ix", "iy", "i_alpha", "valid", "stage", "aligned_count", "reason", "renders", "theta_low", "theta_high"],
)
ArmCounters = namedview("ArmCounters", ["ik_failures", "joint_limit_failures", "moves", "insertion_moves"])
# ArmMotion's Cartesian waypoints: one per this much of the move's position [m], at most so many.
WAYPOINT_SPACING = 0.005
MAX_WAYPOINTS = 12


@dataclass(frozen=True)
class CrossingPointParameters:
    """The crossing-point measurement's parameters.

    Attributes:
        rod_label, pipe_label: render labels of the two rods (the label image's; a simulation's).
        center: principal point (cx, cy) [px]; focal: fx [px]; aspect: fx / fy.
        spacing: line spacing [px] (paper: 20); goal_offset: alignment goal above the pipe [px].
        alignment: the stage switch (:class:`partial_servo.scenario.Alignment`).
        period: camera period h [s].
        switch: make the stage switch here (the paper's loop); False keeps the alignment
            stage's measurement (the fewest-looks controller runs the stages itself).
        camera: the scenario's camera block, for the imperfect truth's images (its ``seed``,
            ``outlier_probability``, ``outlier_px``, ``dropout_probability``) and the colour
            image's noise (``image_noise``), or None (every image measured as it is).
        cell_image: the image measured: ``label`` (the render's label image, a perfect
            segmentation) or ``colour`` (the colour image, with ``camera.image_noise``;
            :mod:`partial_servo.cell.colour_image`).
        rod_colour, pipe_colour: the tool's and the part's diffuse colours (RGB in [0, 1]:
            ``task.station.tool.colour``, ``part.colour``), for ``colour``.
        max_image_age: over LCM, ``cell.max_image_age`` [s]: a ``capture_time`` input (the
            image's ``utime``), and an image further from the look is not measured (:meth:`stale`).
    """

    rod_label: int
    pipe_label: int
    center: tuple
    focal: float
    spacing: int
    goal_offset: float
    alignment: object
    period: float
    switch: bool = True
    camera: object = None
    cell_image: str = "label"
    rod_colour: tuple = (0.85, 0.10, 0.10)
    pipe_colour: tuple = (0.15, 0.45, 0.85)
    aspect: float = 1.0
    max_image_age: float = None


class CrossingPointMeasurement(LeafSystem):
    """Image error from the rendered label or colour image, two stages (paper sec. 5).

    .. pydrake_system::

        name: CrossingPointMeasurement
        input_ports:
        - color_image (or label_image)
        - theta
        - capture_time (with params.max_image_age)
        output_ports:
        - image_error
        - valid
        - stage
        - renders
        - sweep

    ``sweep``: 1 while the alignment stage has a run of aligned images (the final check is in
    progress), for :class:`TableCommand`.

    The one image input is the image ``params.cell_image`` names: ``color_image`` (the camera's
    RGB image) or ``label_image`` (the renderer's label image: a simulation's only).

    Update (every period at offset 0): render that image, extract crossing points, segments,
    endpoints (:func:`partial_servo.cell.crossing_points.measure` of the label image, or
    :func:`partial_servo.cell.colour_image.measure_colour` of the colour image with
    :func:`measured_image`'s noise),
    and switch from alignment to insertion when aligned
    (:func:`partial_servo.cell.crossing_points.next_stage`). State: :data:`MeasurementState`.

    The imperfect truth (``params.camera``; :func:`corrupted`), before the stage switch reads
    the image: image j (j = the renders so far) may be lost (not measurable), or an outlier
    whose measured rod point, the one E's (ix, iy) reads (the lower end in the alignment stage,
    the lowest crossing point in the insertion), is off by ``camera.outlier_px`` in a uniform
    direction (a crossing point gone wrong).
    """

    def __init__(self, params):
        super().__init__()
        self.params = params
        if params.cell_image == "colour":
            self._image = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U()))
        else:
            self._image = self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
        self._theta = self.DeclareVectorInputPort("theta", 1)
        self._capture = self.DeclareVectorInputPort("capture_time", 1) if params.max_image_age is not None else None
        self.DeclareDiscreteState(len(MeasurementState._fields))
        for name, entries in (
            ("image_error", slice(0, 3)),
            ("valid", slice(3, 4)),
            ("stage", slice(4, 5)),
            ("renders", slice(7, 8)),
        ):
            self.DeclareVectorOutputPort(
                name,
                entries.stop - entries.start,
                lambda context, output, entries=entries: output.set_value(
                    context.get_discrete_state_vector().value()[entries]
                ),
                {self.xd_ticket()},
            )
        self.DeclareVectorOutputPort("sweep", 1, self._sweep, {self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._update)

    @staticmethod
    def _sweep(context, output):
        x = context.get_discrete_state_vector().value()
        output.set_value([float(x[4] == ALIGNMENT and x[5] >= 1)])

    def measured_image(self, colour, labels, j):
        """What image j's measurement reads: the label image (H, W) as it is, or the colour image
        (H, W, 3+) uint8 with ``camera.image_noise``: a :class:`partial_servo.cell.colour_image.NoisyImage`
        (the noise made only where the measurement reads; ``np.asarray`` of it is
        :func:`partial_servo.cell.colour_image.noisy_image`)."""
        camera = self.params.camera
        if self.params.cell_image == "label":
            return labels
        if camera is None or camera.image_noise == 0.0:
            return np.asarray(colour)
        return NoisyImage(colour, camera.image_noise, camera.seed, j)

    def measure_image(self, image, stage):
        """The crossing-point measurement in the given stage of :meth:`measured_image`'s image."""
        p = self.params
        if p.cell_image == "colour":  # the rods found by their colours
            function, objects = measure_colour, (p.rod_colour, p.pipe_colour)
        else:  # by their render labels
            function, objects = measure, (p.rod_label, p.pipe_label)
        return function(
            image, *objects, stage, p.center, p.focal, p.spacing, p.spacing // 2, p.goal_offset, aspect=p.aspect
        )

    def stale(self, context):
        """Whether the input's image is not this look's (one warning): captured more than
        ``params.max_image_age`` from the look's time (the look at t_k reads the image stamped
        t_k + h/2, of the plant's step at t_k). False without a capture time input."""
        if self._capture is None:
            return False
        captured = self._capture.Eval(context)[0]
        if abs(context.get_time() - captured) <= self.params.max_image_age:
            return False
        warning = "t = %.2f s: the camera's image is stale or missing (captured at t = %.3f s, more than %s)"
        _logger.warning(warning, context.get_time(), captured, f"cell.max_image_age = {self.params.max_image_age:g} s")
        return True

    def _update(self, context, discrete_state):
        x = MeasurementState(context.get_discrete_state_vector().CopyToVector())
        image = int(x.renders)
        theta = self._theta.Eval(context)[0]
        run = AlignmentRun(int(x.stage), int(x.aligned_count), x.theta_low, x.theta_high)
        if self.stale(context):  # lost on the way or late: this look measures nothing, as a lost image
            measured, result = None, CrossingMeasurement(np.zeros(3), False, STALE, None, None)
        else:
            data = self._image.Eval(context).data  # renders the one image measured
            colour, labels = (data, None) if self.params.cell_image == "colour" else (None, data[:, :, 0])
            measured = self.measured_image(colour, labels, image)
            result = corrupted(self.measure_image(measured, run.stage), self.params.camera, image)
        after = next_stage(run, result.E, result.valid, theta, self.params.alignment) if self.params.switch else run
        if after.stage != run.stage and measured is not None:
            _logger.info("t = %.2f s: aligned, insertion starts", context.get_time())
            result = corrupted(self.measure_image(measured, after.stage), self.params.camera, image)
        if not result.valid:
            _logger.debug("t = %.2f s: image not measurable: %s", context.get_time(), result.reason)
        x.ix, x.iy, x.i_alpha = result.E
        x.valid = 1.0 if result.valid else 0.0
        x.stage, x.aligned_count = after.stage, after.count
        x.theta_low, x.theta_high = after.theta_low, after.theta_high
        x.reason = REASONS.index(result.reason) if result.reason in REASONS else len(REASONS)
        x.renders += 1.0
        discrete_state.get_mutable_vector().set_value(x[:])


def corrupted(result, camera, j):
    """The crossing-point measurement ``result`` of image j as the imperfect truth's camera
    (the scenario's camera block, or None) delivers it: lost (not valid, E = 0), or with the
    measured rod point's outlier (:func:`partial_servo.maths.imperfect_truth.image_outlier` of
    one 2-D point) added to E's (ix, iy); else as it is."""
    if camera is None or not result.valid:
        return result
    if imperfect_truth.image_dropped(camera.dropout_probability, camera.seed, j):
        return CrossingMeasurement(np.zeros(3), False, LOST, result.rod, result.pipe)
    probability = camera.outlier_probability if camera.outlier_px > 0.0 else 0.0
    outlier = imperfect_truth.image_outlier(probability, camera.outlier_px, camera.seed, j, 2, 2)
    if not outlier.any():
        return result
    E = np.array(result.E, dtype=float)
    E[:2] += outlier
    return CrossingMeasurement(E, True, "", result.rod, result.pipe, result.moving, result.goal)


class ArmMotion(LeafSystem):
    """Moves the arm by the commanded rod move: task-space IK at Cartesian waypoints, and a joint
    trajectory through them, as an industrial arm's trajectory generator does.

    .. pydrake_system::

        name: ArmMotion
        input_ports:
        - move
        - stage
        - arm_position
        output_ports:
        - desired_state
        - target
        - feedforward
        - counters

    Initialisation: the arm's target is its measured joints ``arm_position`` (n,) (the
    station's ``arm.position_measured``), so the first command holds the arm where it is.

    Update (every period at ``offset``, after the image): the move dP (in the insertion stage
    along the rod's axis with ``push_along_rod``,
    :func:`partial_servo.cell.crossing_points.push_along_rod`) is cut into K = ceil(|dP's
    position| / :data:`WAYPOINT_SPACING`) equal parts (at most :data:`MAX_WAYPOINTS`), and each
    waypoint s(q_target) + k dP / K is solved by
    :meth:`partial_servo.cell.arm_kinematics.ArmKinematics.solve` in the believed task frame,
    seeded by the previous one. On a failure (no convergence, a joint limit) the arm holds and
    the failure is counted.

    ``desired_state`` [q (n), v (n)], the station's ``arm.position`` and ``arm.velocity``, read
    by the joint servos at every plant step: the piecewise-linear joint path through the
    waypoints, traversed at constant speed in the first ``motion_fraction`` of the period, then
    the target held. So the rod's end follows the straight line of the move to within the
    joint-space chord of one waypoint interval, rather than the curve a joint step would make (a
    25 mm push stepped at once swung the rod into the pipe's rim). ``target``: [the last waypoint
    (n), 0 (n)] (state). ``feedforward`` (n,): the station's ``arm.torque``, the gravity
    compensation at the target [N m] (:func:`gravity_torque` on the controller's own model; zero
    with ``gravity=False``, where the station's driver compensates): at rest (q = target) the PD
    needs no error to hold the arm (state, updated with the target). ``counters``:
    :data:`ArmCounters`.

    ``force_guided`` (``task.insertion_control: force``): in the insertion stage the arm makes
    only the first move, its dY dropped; the force rule moves the rod from there
    (:class:`partial_servo.cell.compliance.ForceGuidedInsertion`, which passes ``desired_state``
    through until then).

    The imperfect truth (``robot``, the scenario's robot block): the arm executes a non-zero move
    (after the push along the rod) as dP (1 + g) + n_j, with
    :class:`partial_servo.systems.LookAndMoveRobot`'s draws (g once per run, n_j per look j; seed
    ``seed``); it holds on a zero move, as that robot does.

    Args:
        kinematics: the believed :class:`partial_servo.cell.arm_kinematics.ArmKinematics`.
        q_default: (n,) the target in a context that was not initialised (the arm's home).
        gravity: send the gravity compensation (``task.station.arm.gravity_compensation:
            controller``).
    """

    def __init__(
        self,
        kinematics,
        q_default,
        period,
        offset,
        push_along_rod=True,
        robot=None,
        seed=0,
        motion_fraction=0.5,
        force_guided=False,
        gravity=True,
    ):
        super().__init__()
        self.kinematics, self.gravity = kinematics, bool(gravity)
        self.n = n = kinematics.size
        self.push_along_rod, self.force_guided = push_along_rod, force_guided
        self.duration = motion_fraction * period
        self.period, self.offset, self.robot, self.seed = period, offset, robot, int(seed)
        self.move_gains = np.ones(5)
        if robot is not None and robot.move_error > 0.0:
            self.move_gains = imperfect_truth.systematic_gains(robot.move_error, seed, "robot.move_error", 5)
        self._move = self.DeclareVectorInputPort("move", 5)
        self._stage = self.DeclareVectorInputPort("stage", 1)
        self._position = self.DeclareVectorInputPort("arm_position", n)
        q_default = np.asarray(q_default, dtype=float)
        self._target = self.DeclareDiscreteState(np.concatenate([q_default, np.zeros(n)]))
        self._counters = self.DeclareDiscreteState(len(ArmCounters._fields))
        self._feedforward = self.DeclareDiscreteState(self.feedforward(q_default))
        # The path: [start time, K, q_start (n), waypoints (MAX_WAYPOINTS x n)].
        self._path = self.DeclareDiscreteState(self.held_path(q_default))
        self.DeclareVectorOutputPort("desired_state", 2 * n, self._desired, {self.time_ticket(), self.xd_ticket()})
        self.DeclareStateOutputPort("target", self._target)
        self.DeclareStateOutputPort("feedforward", self._feedforward)
        self.DeclareStateOutputPort("counters", self._counters)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

    def held_path(self, q):
        """The path that holds the arm at joints q (n,): no start time, one waypoint at q."""
        return np.concatenate([[-1.0, 1.0], q, np.tile(q, MAX_WAYPOINTS)])

    def feedforward(self, q_arm):
        """The arm's joint torques (n,) that hold it at ``q_arm`` against gravity [N m], or zeros
        (``gravity`` False)."""
        if not self.gravity:
            return np.zeros(self.n)
        k = self.kinematics
        return gravity_torque(k.plant, k.context, k.position_indices, k.velocity_indices, q_arm)

    def _initialize(self, context, discrete_state):
        q = np.array(self._position.Eval(context))
        discrete_state.get_mutable_vector(self._target).set_value(np.concatenate([q, np.zeros(self.n)]))
        discrete_state.get_mutable_vector(self._feedforward).set_value(self.feedforward(q))
        discrete_state.get_mutable_vector(self._path).set_value(self.held_path(q))

    def _desired(self, context, output):
        # Evaluated at every plant step (the servos read it): kept lean.
        n = self.n
        path = context.get_discrete_state(self._path).get_value()  # [start, K, q_start, waypoints]
        start, count = path[0], int(path[1])
        progress = (context.get_time() - start) / self.duration if start >= 0.0 else 1.0
        value = output.get_mutable_value()
        if progress >= 1.0:
            value[:n] = path[2 + n * count : 2 + n * (count + 1)]
            value[n:] = 0.0
            return
        progress = max(progress, 0.0) * count
        k = min(int(progress), count - 1)
        a, b = path[2 + n * k : 2 + n * (k + 1)], path[2 + n * (k + 1) : 2 + n * (k + 2)]
        value[:n] = a + (progress - k) * (b - a)
        value[n:] = (b - a) * (count / self.duration)

    def executed(self, move, j):
        """The move the arm makes of move j: the imperfect truth's dP (1 + g) + n_j (the move
        itself for the ideal robot)."""
        if self.robot is None or not self.robot.imperfect:
            return move
        return move * self.move_gains + imperfect_truth.move_noise(self.robot.move_noise, self.seed, j, 5)

    def waypoints(self, q_target, move):
        """The joints of the waypoints of ``move`` from ``q_target`` ((K, n), None, reason)."""
        current = self.kinematics.task(q_target)
        count = int(min(MAX_WAYPOINTS, max(1, np.ceil(np.linalg.norm(move[:3]) / WAYPOINT_SPACING))))
        points, seed = [], q_target
        for k in range(1, count + 1):
            result = self.kinematics.solve(seed, current + move * k / count)
            if not result.success:
                return None, result.reason
            points.append(result.q)
            seed = result.q
        return np.array(points), ""

    def _update(self, context, discrete_state):
        n = self.n
        q_target = np.array(context.get_discrete_state(self._target).value()[:n])
        counters = ArmCounters(context.get_discrete_state(self._counters).CopyToVector())
        move = np.array(self._move.Eval(context))
        path = self.held_path(q_target)
        if self.force_guided and self._stage.Eval(context)[0] == INSERTION:
            # The force rule runs the insertion (cell.compliance): of vision's insertion moves
            # only the first is made, without its push (the estimate's last lateral correction).
            move = np.zeros(5) if counters.insertion_moves else np.array([move[0], 0.0, move[2], move[3], move[4]])
            counters.insertion_moves += 1
        if np.any(move != 0.0):
            if self.push_along_rod and self._stage.Eval(context)[0] == INSERTION:
                move = push_along_rod(move, self.kinematics.task(q_target)[3:5])
            move = self.executed(move, round((context.get_time() - self.offset) / self.period))
            points, reason = self.waypoints(q_target, move)
            if points is not None:
                counters.moves += 1
                path[0], path[1] = context.get_time(), len(points)
                path[2 + n : 2 + n + n * len(points)] = points.reshape(-1)
                q_target = points[-1]
            else:
                counters.joint_limit_failures += reason == "joint limit"
                counters.ik_failures += reason != "joint limit"
                _logger.info("t = %.2f s: IK step failed (%s); the arm holds", context.get_time(), reason)
        discrete_state.get_mutable_vector(self._target).set_value(np.concatenate([q_target, np.zeros(n)]))
        discrete_state.get_mutable_vector(self._counters).set_value(counters[:])
        discrete_state.get_mutable_vector(self._feedforward).set_value(self.feedforward(q_target))
        discrete_state.get_mutable_vector(self._path).set_value(path)


def gravity_torque(plant, context, position_indices, velocity_indices, q_arm):
    """The arm's joint torques (n,) [N m] that hold ``plant`` still with its arm at ``q_arm``
    (the arm's positions at ``position_indices``, the others as ``context``, a scratch context of
    ``plant``, holds them) against gravity: -tau_g(q) at the arm's ``velocity_indices``, with
    tau_g Drake's ``CalcGravityGeneralizedForces`` (generalized forces on the right-hand side of
    M v' + C v = tau_g + B u; one actuator per joint, B = 1 on its dof)."""
    q = plant.GetPositions(context)
    q[position_indices] = q_arm
    plant.SetPositions(context, q)
    return -plant.CalcGravityGeneralizedForces(context)[velocity_indices]


class TableCommand(LeafSystem):
    """The turntable's commanded angle, stepped by the camera policy, or swept for the check.

    .. pydrake_system::

        name: TableCommand
        input_ports:
        - camera_step
        - sweep
        - table_position
        output_ports:
        - theta

    Initialisation: theta is the measured table angle ``table_position`` (the station's
    ``table.position_measured``). Update (every period at ``offset``, after the image): theta <-
    theta + camera_step; while ``sweep`` is 1 (the paper's loop has a run of aligned images: the
    final check) the step is instead ``sweep_step`` in the direction of the last step, so that
    the aligned run's views spread over the switch's ``alignment.span`` (the paper's camera rule
    may turn back and forth near the goal). ``sweep`` unconnected: never. ``theta`` [rad] (state
    output): the command (the station's ``table.position``) and the camera angle the loop
    believes. State: theta, then the direction.

    Args:
        theta_default: theta in a context that was not initialised [rad].
    """

    def __init__(self, theta_default, period, offset, sweep_step=0.0, first_direction=1.0):
        super().__init__()
        self.sweep_step = float(sweep_step)
        self._camera_step = self.DeclareVectorInputPort("camera_step", 1)
        self._sweep = self.DeclareVectorInputPort("sweep", 1)
        self._position = self.DeclareVectorInputPort("table_position", 1)
        self._theta = self.DeclareDiscreteState(np.array([theta_default]))
        self._direction = self.DeclareDiscreteState(np.array([1.0 if first_direction >= 0 else -1.0]))
        self.DeclareStateOutputPort("theta", self._theta)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

    def _initialize(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._theta).set_value(self._position.Eval(context))

    def _update(self, context, discrete_state):
        theta = context.get_discrete_state(self._theta).value()[0]
        direction = context.get_discrete_state(self._direction).value()[0]
        sweeping = self._sweep.HasValue(context) and self._sweep.Eval(context)[0] > 0.5
        step = direction * self.sweep_step if sweeping else self._camera_step.Eval(context)[0]
        discrete_state.get_mutable_vector(self._theta).set_value([theta + step])
        if step != 0.0:
            discrete_state.get_mutable_vector(self._direction).set_value([np.sign(step)])
