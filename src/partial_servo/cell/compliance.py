"""The force-guided insertion (``task.insertion_control: force``): once vision has aligned the
rod above the pipe, the insertion is run by the wrist's sensed force, not by the images.

The rule (:func:`compliance_step`, a pure function of numbers) moves a *commanded offset* from
the pose vision left the rod at, in the believed task frame T, along the rod's upward axis a
(fixed at the start of the insertion) and in the plane across it (unit e1, e2)::

    dP = (-travel a + (l1 + s1) e1 + (l2 + s2) e2,  d_alpha, d_beta)

(l: the lateral compliance; s: the search.) Phases (:data:`PHASES`):

- ``approach``: travel grows at ``approach_speed``, at ``slow_speed`` from ``slow_margin``
  before the expected contact (the hover's height above the pipe), at ``insert_speed`` once
  ``entry_drop`` past it untouched, until the sensed force exceeds ``contact_force_n``;
- ``contact``: admittance. Axial: d travel / dt = clip(k_a (F_target - f_a), -approach_speed,
  insert_speed), f_a = F . a the force pushing the rod back up its axis, regulated at
  F_target = ``search_force_n`` on the pipe's face (light: the friction it makes must not hold
  the rod against the search's small moves, which the arm's own stiffness would absorb) and
  ``target_force_n`` once in the bore. Lateral: d l_i / dt = k_l F . e_i (the command yields to
  the wall's push). Tilt, once in the bore: the command turns about the rod's end with angular
  speed w = k_t M (M the sensed moment about the end), the slopes (alpha, beta) of u = a
  following du = w x u: d alpha = (du_x u_y - u_x du_y) / u_y^2, d beta = (du_z u_y - u_z du_y)
  / u_y^2, each offset within +-``max_tilt``. (In the bore: the rod has gone ``entry_drop``
  deeper than where it first touched, measured from the arm's joints.)

  Search, on the pipe's face (after ``dwell`` in contact): the wrench says where the bore is.
  The rod's flat end, off the bore's axis by e > the clearance, rests on the rim only along the
  crescent of its disc farthest from the bore; for a force f a at a point r across the axis
  from the rod's end, M = r x f a, so the centre of pressure is r_perp = (a x M) / f_a and the
  bore lies the other way. The command slides at ``search_speed`` along -r_perp / |r_perp|
  (s += v dt (-r_perp / |r_perp|) in the e1, e2 plane), whatever e is; with the command's
  lateral offset |l + s| beyond ``search_radius`` the rule gives up. A rod ``catch_drop``
  deeper than its first touch has caught the bore's edge (or the chamfer): the command's lateral
  part is set once to where the rod's end is (measured; the arm lags the command, and a command
  still ahead would drag the rod off the hole), the slide goes on at :data:`CAUGHT_SLIDE` of its speed, and the tilt
  compliance turns the rod as in the bore;
- ``backoff``: the sensed force reached ``backoff_fraction`` of ``task.max_force_n``: travel
  retracts by ``backoff_distance`` at ``approach_speed``, then contact again; after
  ``max_backoffs`` back-offs, or ``give_up_time`` after the first touch, the rule gives up;
- ``gave_up``: retract 5 mm above the first contact and hold (the run stops: not inserted).

Sign convention: F (3,) and M (3,) are the pipe's force on the rod and its moment about the
rod's end (:func:`partial_servo.cell.force_sensing.contact_wrench`), expressed in T.
"""

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import LeafSystem

from partial_servo.cell.systems import ArmCounters
from partial_servo.maths.float_kernels import cross

IDLE, APPROACH, CONTACT, BACKOFF, GAVE_UP = range(5)
PHASES = ("idle", "approach", "contact", "backoff", "gave_up")
# Beyond OVERTRAVEL_FACTOR times the expected contact plus the depth plus OVERTRAVEL [m], an approach without contact
# gives up (the rod went beside the pipe).
OVERTRAVEL = 0.01
OVERTRAVEL_FACTOR = 1.5  # the expected contact is the calibration's: k_hat may be 20 % off
RETREAT = 0.005  # [m] above the first contact, where a rule that gave up holds the rod
# The search slides only where the centre of pressure is at least this far from the rod's end
# [m] (the flat end resting on the rim puts it near the disc's edge, about its 5 mm radius).
SEARCH_MIN_LEVER = 0.0005
# Caught on the bore's edge, the slide goes on at this fraction of the search's speed.
CAUGHT_SLIDE = 0.25

ComplianceState = namedview(
    "ComplianceState",
    [
        "phase",
        "time",  # in the phase [s]
        "travel",  # along -a [m]
        "l1",
        "l2",  # lateral compliance [m]
        "d_alpha",
        "d_beta",  # tilt compliance (slopes)
        "s1",
        "s2",  # the search's slide across the axis [m]
        "contact_travel",  # travel at the first contact [m]
        "contact_progress",  # measured progress at the first contact [m]
        "in_bore",  # 1 once the rod went entry_drop deeper than the first contact
        "contact_time",  # in contact (and back-offs) since the first touch [s]
        "caught",  # 1 while the rod is catch_drop deeper than the first contact (on the bore's edge)
        "backoffs",
        "backoff_to",  # travel at which a back-off ends [m]
    ],
)


def initial_state():
    """The rule's state before the insertion (all zero, ``idle``)."""
    return ComplianceState(np.zeros(len(ComplianceState._fields)))


def started_state():
    """The rule's state at the start of the insertion: ``approach``, no offset."""
    x = initial_state()
    x.phase = APPROACH
    return x


def commanded_offset(x, axis, e1, e2):
    """The command's offset dP (5,) [m, slopes] from the vision pose for rule state ``x``
    (see the module's docstring); axis, e1, e2: (3,) unit vectors in T."""
    position = -x.travel * axis + (x.l1 + x.s1) * e1 + (x.l2 + x.s2) * e2
    return np.array([position[0], position[1], position[2], x.d_alpha, x.d_beta])


def centre_of_pressure(force, moment, axis):
    """r_perp (3,): where across ``axis`` (unit, 3,) from the rod's end the sensed wrench (force
    (3,) [N], moment (3,) about the rod's end [N m]) acts, (a x M) / (F . a) [m]: exact for a
    force along the axis; None where F . a is not positive."""
    axial = float(np.asarray(force) @ axis)
    if axial <= 0.0:
        return None
    return cross(axis, moment) / axial


def slope_rates(omega, up):
    """(d alpha, d beta) / dt of the direction ``up`` (3,) in T turning at angular speed omega (3,)."""
    du = cross(omega, up)
    return (
        (du[0] * up[1] - up[0] * du[1]) / up[1] ** 2,
        (du[2] * up[1] - up[2] * du[1]) / up[1] ** 2,
    )


def across_axis(axis):
    """Unit e1, e2 (3,) with (e1, e2, axis) orthonormal: e1 the T x axis made normal to ``axis``."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    e1 = np.array([1.0, 0.0, 0.0]) - axis[0] * axis
    e1 /= np.linalg.norm(e1)
    return e1, cross(axis, e1)


def compliance_step(x, force, moment, progress, geometry, params, max_force, dt, lateral=(0.0, 0.0)):
    """One step of the force-guided insertion's rule.

    Args:
        x: :data:`ComplianceState` (or its vector) before the step.
        force, moment: (3,) the sensed contact force on the rod [N] and moment about its end
            [N m], in T.
        progress: how far the rod's end has gone down the axis since the insertion started,
            measured from the arm's joints [m].
        lateral: (2,) where the rod's end is across the axis (along e1, e2) from where vision
            commands it (the offset's origin), measured from the arm's joints [m].
        geometry: (axis, e1, e2, expected_contact, depth): the rod's upward axis and the
            plane across it (3,) in T, the expected travel to the pipe's face and the insertion
            depth [m].
        params: the scenario's ``task.compliance``; max_force: ``task.max_force_n`` [N].
        dt: the step [s].

    Returns:
        The :data:`ComplianceState` after the step (a new one).
    """
    x = ComplianceState(np.array(x[:], dtype=float))
    axis, e1, e2, expected_contact, depth = geometry
    phase = int(x.phase)
    sensed = float(np.linalg.norm(force))
    x.time += dt
    if phase in (IDLE, GAVE_UP):
        if phase == GAVE_UP:
            x.travel = max(x.travel - params.approach_speed * dt, x.contact_travel - RETREAT)
        return x
    if phase in (CONTACT, BACKOFF):
        x.l1 += params.lateral_admittance * float(force @ e1) * dt
        x.l2 += params.lateral_admittance * float(force @ e2) * dt
    if phase == APPROACH:
        if x.travel >= expected_contact + params.entry_drop:  # past the expected face untouched
            speed = params.insert_speed
        elif x.travel >= expected_contact - params.slow_margin:
            speed = params.slow_speed
        else:
            speed = params.approach_speed
        x.travel += speed * dt
        if sensed > params.contact_force_n:
            x.phase, x.time = CONTACT, 0.0
            x.contact_travel, x.contact_progress = x.travel, progress
        elif x.travel > OVERTRAVEL_FACTOR * expected_contact + depth + OVERTRAVEL:
            x.phase, x.time, x.contact_travel = GAVE_UP, 0.0, expected_contact
        return x
    if phase == BACKOFF:
        x.travel -= params.approach_speed * dt
        if x.travel <= x.backoff_to:
            x.travel, x.phase, x.time = x.backoff_to, CONTACT, 0.0
        return x
    # CONTACT
    x.contact_time += dt
    if x.contact_time > params.give_up_time:
        x.phase, x.time = GAVE_UP, 0.0
        return x
    if sensed >= params.backoff_fraction * max_force:
        x.backoffs += 1
        x.phase, x.time = (GAVE_UP if x.backoffs > params.max_backoffs else BACKOFF), 0.0
        x.backoff_to = x.travel - params.backoff_distance
        return x
    axial = float(force @ axis)
    target = params.target_force_n if x.in_bore else params.search_force_n
    rate = params.axial_admittance * (target - axial)
    x.travel += float(np.clip(rate, -params.approach_speed, params.insert_speed)) * dt
    if progress - x.contact_progress >= params.entry_drop:
        x.in_bore = 1.0
    if x.in_bore or x.caught:  # partly or wholly in the bore: turn with the moment
        d_alpha, d_beta = slope_rates(params.tilt_admittance * np.asarray(moment, float), axis)
        x.d_alpha = float(np.clip(x.d_alpha + d_alpha * dt, -params.max_tilt, params.max_tilt))
        x.d_beta = float(np.clip(x.d_beta + d_beta * dt, -params.max_tilt, params.max_tilt))
    if not x.in_bore:
        deeper = progress - x.contact_progress
        if deeper >= params.catch_drop and not x.caught:
            # Caught on the bore's edge: the command's lateral part is set once to where the rod's
            # end is (the arm lags the command; one still ahead would drag the rod off the hole);
            # from there the compliance and a slower slide work it in.
            x.caught = 1.0
            x.l1, x.l2 = lateral[0] - x.s1, lateral[1] - x.s2
        elif deeper < 0.5 * params.catch_drop:
            x.caught = 0.0
        if x.time >= params.dwell and axial > params.contact_force_n:
            r_perp = centre_of_pressure(force, moment, axis)
            towards = -np.array([float(r_perp @ e1), float(r_perp @ e2)])
            norm = float(np.hypot(*towards))
            speed = params.search_speed * (CAUGHT_SLIDE if x.caught else 1.0)
            if norm > SEARCH_MIN_LEVER:
                x.s1 += speed * dt * towards[0] / norm
                x.s2 += speed * dt * towards[1] / norm
            if np.hypot(x.s1 + x.l1, x.s2 + x.l2) > params.search_radius:
                x.phase, x.time = GAVE_UP, 0.0
    return x


class ForceGuidedInsertion(LeafSystem):
    """The force-guided insertion on the arm's joint command: :func:`compliance_step` on the
    wrist's sensed wrench, its commanded offset turned into joints by one damped-least-squares
    step per update (differential IK in the believed task frame).

    .. pydrake_system::

        name: ForceGuidedInsertion
        input_ports:
        - contact_wrench
        - arm_counters
        - vision_state
        - arm_position
        output_ports:
        - desired_state
        - phase
        - offset

    ``vision_state`` (2n,): :class:`partial_servo.cell.systems.ArmMotion`'s desired state (the
    look-and-move path); ``arm_position`` (n,): the measured joints (the station's
    ``arm.position_measured``); ``contact_wrench`` (6,): the wrench on the rod computed from the
    wrist's reading (:class:`partial_servo.cell.force_sensing.ToolContactWrench`). Until the arm
    has made its insertion-stage move (``arm_counters``: ArmMotion's
    :data:`partial_servo.cell.systems.ArmCounters`, a state, so the start does not depend on
    when within a look the stage is read) ``desired_state`` passes it through; from
    then on, it is [q_cmd, dq_cmd / period], q_cmd tracking
    s(q_vision) + dP (:func:`commanded_offset`) with one step q += J^T (J J^T + mu^2 I)^-1
    (P_cmd - s(q)) per update. ``phase`` (1,): the rule's phase (:data:`PHASES`); ``offset``
    (5,): dP. Update: every ``params.period`` [s].

    Args:
        kinematics: the believed :class:`partial_servo.cell.arm_kinematics.ArmKinematics`.
        params: ``task.compliance``; max_force: ``task.max_force_n`` [N]; depth:
            ``task.insertion_depth`` [m]; expected_contact: the travel to the pipe's face the
            rule expects (the hover's height) [m].
    """

    def __init__(self, kinematics, params, max_force, depth, expected_contact):
        super().__init__()
        self.kinematics, self.n = kinematics, kinematics.size
        self.params, self.max_force = params, float(max_force)
        self.depth, self.expected_contact = float(depth), float(expected_contact)
        self._wrench = self.DeclareVectorInputPort("contact_wrench", 6)
        self._counters = self.DeclareVectorInputPort("arm_counters", len(ArmCounters._fields))
        self._vision = self.DeclareVectorInputPort("vision_state", 2 * self.n)
        self._position = self.DeclareVectorInputPort("arm_position", self.n)
        self._rule = self.DeclareDiscreteState(initial_state()[:])
        self._command = self.DeclareDiscreteState(2 * self.n)
        # The insertion's frame: the measured tip at its start (3), the axis, e1, e2 (3 each), in T.
        self._frame = self.DeclareDiscreteState(12)
        self.DeclareVectorOutputPort(
            "desired_state", 2 * self.n, self._desired, {self.xd_ticket(), self._vision.ticket()}
        )
        self.DeclareVectorOutputPort(
            "phase", 1, lambda c, o: o.set_value(c.get_discrete_state(self._rule).value()[:1]), {self.xd_ticket()}
        )
        self.DeclareVectorOutputPort("offset", 5, self._offset, {self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0, self._update)

    def _desired(self, context, output):
        if context.get_discrete_state(self._rule).value()[0] == IDLE:
            output.set_value(self._vision.Eval(context))
        else:
            output.set_value(context.get_discrete_state(self._command).value())

    def _offset(self, context, output):
        x = ComplianceState(context.get_discrete_state(self._rule).CopyToVector())
        frame = context.get_discrete_state(self._frame).value()
        output.set_value(commanded_offset(x, frame[3:6], frame[6:9], frame[9:12]))

    def _update(self, context, discrete_state):
        x = ComplianceState(context.get_discrete_state(self._rule).CopyToVector())
        n = self.n
        q_vision = np.array(self._vision.Eval(context)[:n])
        if x.phase == IDLE and ArmCounters(self._counters.Eval(context)).insertion_moves < 1:
            return
        kinematics = self.kinematics
        q_measured = np.asarray(self._position.Eval(context))
        tip_T = kinematics.task(q_measured)[:3]
        if x.phase == IDLE:  # the insertion starts: the frame from vision's pose
            pose = kinematics.task(q_vision)
            axis = np.array([pose[3], 1.0, pose[4]]) / np.hypot(np.hypot(pose[3], 1.0), pose[4])
            e1, e2 = across_axis(axis)
            frame = np.concatenate([tip_T, axis, e1, e2])
            discrete_state.get_mutable_vector(self._frame).set_value(frame)
            x, q_command = started_state(), q_vision
        else:
            frame = context.get_discrete_state(self._frame).value()
            q_command = np.array(context.get_discrete_state(self._command).value()[:n])
        axis, e1, e2 = frame[3:6], frame[6:9], frame[9:12]
        wrench = np.asarray(self._wrench.Eval(context))
        R_TW = kinematics.R_WT.T
        # Progress along the axis from where the rod's end was at the start; across it, from
        # where vision commands it now (the command's lateral offset is from there).
        vision_pose = kinematics.task(q_vision)
        across = tip_T - vision_pose[:3]
        progress, lateral = float(-(tip_T - frame[:3]) @ axis), (float(across @ e1), float(across @ e2))
        geometry = (axis, e1, e2, self.expected_contact, self.depth)
        force, moment = R_TW @ wrench[3:], R_TW @ wrench[:3]
        x = compliance_step(
            x, force, moment, progress, geometry, self.params, self.max_force, self.params.period, lateral
        )
        target = vision_pose + commanded_offset(x, axis, e1, e2)
        q_next = differential_ik_step(kinematics, q_command, target)
        discrete_state.get_mutable_vector(self._rule).set_value(x[:])
        discrete_state.get_mutable_vector(self._command).set_value(
            np.concatenate([q_next, (q_next - q_command) / self.params.period])
        )


# The differential IK's task scaling (metres against slopes, as ArmKinematics.solve) and damping.
IK_SCALE = np.array([1.0, 1.0, 1.0, 0.1, 0.1])
IK_DAMPING = 1e-3


def differential_ik_step(kinematics, q, target):
    """One damped-least-squares step from joints q (n,) towards the task pose ``target`` (5,):
    q + J^T (J J^T + mu^2 I)^-1 (target - s(q)) in scaled task units, plus the kinematics'
    joint-limit avoidance step where it has one, clamped to the joint limits
    (:class:`partial_servo.cell.arm_kinematics.ArmKinematics`)."""
    pose, J = kinematics.task_and_jacobian(q)
    Js = J / IK_SCALE[:, None]
    error = (np.asarray(target) - pose) / IK_SCALE
    dq = Js.T @ np.linalg.solve(Js @ Js.T + IK_DAMPING**2 * np.eye(5), error)
    secondary = kinematics.avoidance_step(q, Js, dq)  # the joint-limit avoidance, in the task's null space
    if secondary is not None:
        dq = dq + secondary
    return np.clip(q + dq, kinematics.lower, kinematics.upper)
