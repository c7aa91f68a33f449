"""Force sensing in the robot cell: the contact forces on the robot (what the simulation knows)
and the wrist's force-torque sensor (what the robot knows).

The wrist sensor is MultibodyPlant's reaction force in the weld ``rod_weld`` between the
flange (link6, frame E) and the rod (frame R, the weld's child frame: R = E for the straight tool, E
turned by task.tool_tilt otherwise): Drake's
``reaction_forces`` output holds, per joint, the spatial force F_CJc_Jc that the parent body
exerts on the child through the joint, at the child's joint frame, expressed in it. For the rod
at rest, Newton-Euler gives::

    F_flange + m g + F_contact = m a_cm ~ 0,        (forces on the rod)
    M_flange + c x m g + M_contact = 0               (moments about R's origin; c the rod's CoM)

so the environment's wrench on the rod, its weight removed, is (quasi-static: the 20 g rod's
inertia m a_cm is not removed; it reads up to about 1.6 N during the alignment's fastest moves,
and below 0.2 N in the insertion's steady approach)::

    F_contact = -F_flange - m g,     M_contact(R) = -M_flange - c x m g,
    M_contact(tip) = M_contact(R) - p_tip x F_contact    (p_tip the rod's end from R's origin).

Sign convention: the contact wrench is the force *on the rod* from the pipe (a rod pressed down
onto the pipe's face feels +F along its upward axis), in W, its moment about the rod's end.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import LeafSystem

from partial_servo.cell.model import ROD_TIP_R
from partial_servo.maths.float_kernels import cross

GRAVITY_W = np.array([0.0, 0.0, -9.81])
# ContactMonitor's state: the contact force on the robot (the largest of the current window,
# the latest, the window's index, the largest of the run) [N], the wrist's sensed force (the
# window's largest, the latest, the run's largest) [N] and its moment about the rod's end (the
# window's largest, the run's largest) [N m].
MONITOR_FIELDS = (
    "period_max",
    "latest",
    "window",
    "run_max",
    "wrist_period_max",
    "wrist_latest",
    "wrist_run_max",
    "torque_period_max",
    "torque_run_max",
)


def contact_wrench(F_flange_R, R_WR, mass, com_R, tip_R=ROD_TIP_R):
    """The environment's wrench on the rod from the wrist's reading (see the module's docstring).

    Args:
        F_flange_R: (6,) [torque (3) N m, force (3) N] that the flange exerts on the rod, about
            R's origin, expressed in R (Drake's reaction force of the weld).
        R_WR: (3, 3) the rod's orientation in W.
        mass: the rod's mass [kg]; com_R: (3,) its centre of mass in R [m].
        tip_R: (3,) the rod's end in R [m].

    Returns:
        (6,) [moment about the rod's end (3) N m, force (3) N], expressed in W.
    """
    F_flange_R = np.asarray(F_flange_R, float)
    weight_R = R_WR.T @ (mass * GRAVITY_W)
    force_R = -F_flange_R[3:] - weight_R
    moment_R = -F_flange_R[:3] - cross(com_R, weight_R)
    moment_tip_R = moment_R - cross(tip_R, force_R)
    return np.concatenate([R_WR @ moment_tip_R, R_WR @ force_R])


class WristForceSensor(LeafSystem):
    """The wrist's six-axis force-torque sensor between the flange and the rod.

    .. pydrake_system::

        name: WristForceSensor
        input_ports:
        - reaction_forces
        - body_poses
        output_ports:
        - wrench
        - contact_wrench

    ``wrench`` (6,): the raw reading, [torque, force] that the flange exerts on the rod through
    the weld, about the flange's origin, in the flange frame E [N m, N] (it includes the rod's
    weight). ``contact_wrench`` (6,): :func:`contact_wrench`, the pipe's wrench on the rod about
    its end, in W, weight removed. Both feedthrough of the plant's outputs (which the plant
    samples at each step: no feedthrough of its inputs).

    Args:
        plant: the cell's finalised plant; rod_body: the rod's body; weld: the flange-rod weld joint.
    """

    def __init__(self, plant, rod_body, weld):
        super().__init__()
        self.joint = int(weld.index())
        self.body = int(rod_body.index())
        self.mass = rod_body.default_mass()
        self.com_R = np.array(rod_body.default_com())
        self._reaction = self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce()]))
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareVectorOutputPort("wrench", 6, self._wrench, {self._reaction.ticket()})
        self.DeclareVectorOutputPort(
            "contact_wrench", 6, self._contact_wrench, {self._reaction.ticket(), self._poses.ticket()}
        )

    def reading(self, context):
        """The weld's reaction force (6,) [torque, force] on the rod, in R."""
        F = self._reaction.Eval(context)[self.joint]
        return np.concatenate([F.rotational(), F.translational()])

    def _wrench(self, context, output):
        output.SetFromVector(self.reading(context))

    def _contact_wrench(self, context, output):
        R_WR = self._poses.Eval(context)[self.body].rotation().matrix()
        output.SetFromVector(contact_wrench(self.reading(context), R_WR, self.mass, self.com_R))


def robot_contact_force(contact_results, robot_bodies, robot_geometries):
    """The sum of the magnitudes of the contact forces [N] on the robot (the arm's bodies and
    the rod), from a plant's ``ContactResults``: point pairs whose body A or B is in
    ``robot_bodies`` (body indices), and hydroelastic surfaces one of whose geometries is in
    ``robot_geometries`` (GeometryIds). A sum of magnitudes, not the net force: a rod pinched
    on two sides of the bore counts both."""
    total = 0.0
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        if info.bodyA_index() in robot_bodies or info.bodyB_index() in robot_bodies:
            total += float(np.linalg.norm(info.contact_force()))
    for i in range(contact_results.num_hydroelastic_contacts()):
        info = contact_results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        if surface.id_M() in robot_geometries or surface.id_N() in robot_geometries:
            total += float(np.linalg.norm(info.F_Ac_W().translational()))
    return total


class ContactMonitor(LeafSystem):
    """The contact force on the robot and the wrist's sensed force, read every ``time_step``
    (a multiple of the plant's), kept per look-and-move period.

    .. pydrake_system::

        name: ContactMonitor
        input_ports:
        - contact_results
        - contact_wrench
        output_ports:
        - contact_force
        - wrist_force

    Update (every ``time_step``): f = :func:`robot_contact_force` of the plant's contact
    results, and s = |force| of the wrist's ``contact_wrench`` (:class:`WristForceSensor`; 0 if
    unconnected). ``contact_force`` = [the largest f of the current window, the latest f, the
    largest f of the run] [N]; ``wrist_force`` = [the window's largest s, the latest s, the
    run's largest s [N], the window's and the run's largest |moment| about the rod's end [N m]].
    Window j holds the plant steps in (t_{j-1} + d, t_j + d] (d = ``offset``, the pipeline's
    sampling instant): the motion that led to image j, so row j of the logs holds it. State: :data:`MONITOR_FIELDS`.
    """

    def __init__(self, robot_bodies, robot_geometries, time_step, period, offset):
        super().__init__()
        self.robot_bodies = frozenset(robot_bodies)
        self.robot_geometries = frozenset(robot_geometries)
        self.period, self.offset = period, offset
        self._results = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._wrist = self.DeclareVectorInputPort("contact_wrench", 6)
        self.DeclareDiscreteState(len(MONITOR_FIELDS))
        for name, entries in (("contact_force", [0, 1, 3]), ("wrist_force", [4, 5, 6, 7, 8])):
            self.DeclareVectorOutputPort(
                name,
                len(entries),
                lambda context, output, entries=entries: output.set_value(
                    context.get_discrete_state_vector().value()[entries]
                ),
                {self.xd_ticket()},
            )
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)

    def _update(self, context, discrete_state):
        # Runs at every plant step: kept lean (no namedview, no copies; the update's
        # discrete_state arrives holding the current state, written in place).
        results = self._results.Eval(context)
        force = (
            robot_contact_force(results, self.robot_bodies, self.robot_geometries)
            if results.num_point_pair_contacts() or results.num_hydroelastic_contacts()
            else 0.0
        )
        wrench = self._wrist.Eval(context) if self._wrist.HasValue(context) else np.zeros(6)
        wrist, torque = float(np.linalg.norm(wrench[3:])), float(np.linalg.norm(wrench[:3]))
        x = discrete_state.get_mutable_vector().get_mutable_value()  # MONITOR_FIELDS, in place
        window = math.ceil((context.get_time() - self.offset) / self.period)
        if window != x[2]:
            x[2], x[0], x[4], x[7] = window, 0.0, 0.0, 0.0
        x[1], x[5] = force, wrist
        x[0], x[3] = max(x[0], force), max(x[3], force)
        x[4], x[6] = max(x[4], wrist), max(x[6], wrist)
        x[7], x[8] = max(x[7], torque), max(x[8], torque)


# Meshcat's wrist arrow: its length per newton [m/N], its radius [m], and the smallest force drawn [N].
ARROW_SCALE = 0.005
ARROW_RADIUS = 0.0012
ARROW_MIN_FORCE = 0.05
ARROW_PATH = "wrist_force"


class WristForceArrow(LeafSystem):
    """Meshcat: the wrist's sensed contact force (:class:`WristForceSensor`'s ``contact_wrench``)
    as a yellow arrow from the rod's end along the force on the rod, :data:`ARROW_SCALE` m per
    newton (20 N: 10 cm), hidden below :data:`ARROW_MIN_FORCE`. Published every ``period``
    (the visualizer's); while Meshcat records, each pose, scale and visibility is also saved in
    the recording at the context's time, so the replay shows it.

    .. pydrake_system::

        name: WristForceArrow
        input_ports:
        - contact_wrench
        - body_poses
    """

    def __init__(self, meshcat, rod_body, period, path=ARROW_PATH):
        super().__init__()
        self.meshcat, self.path, self.body = meshcat, path, int(rod_body.index())
        self._wrench = self.DeclareVectorInputPort("contact_wrench", 6)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareInitializationPublishEvent(self._create)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)

    def _create(self, context):
        # At the simulator's initialisation, after the visualizers have cleared their trees.
        self.meshcat.SetObject(self.path, Cylinder(ARROW_RADIUS, 1.0), Rgba(1.0, 0.85, 0.0, 1.0))
        self.meshcat.SetProperty(self.path, "visible", False)

    def arrow_pose(self, force_W, tip_W):
        """(X_W of the unit cylinder, its length [m]) for the force (3,) at the rod's end (3,)."""
        magnitude = float(np.linalg.norm(force_W))
        length = ARROW_SCALE * magnitude
        direction = force_W / magnitude
        X = RigidTransform(RotationMatrix.MakeFromOneVector(direction, 2), tip_W + 0.5 * length * direction)
        return X, length

    def _publish(self, context):
        force = np.asarray(self._wrench.Eval(context))[3:]
        recording = context.get_time()  # saved in the recording only while Meshcat records
        if np.linalg.norm(force) < ARROW_MIN_FORCE:
            self.meshcat.SetProperty(self.path, "visible", False, recording)
            return
        X_WR = self._poses.Eval(context)[self.body]
        X, length = self.arrow_pose(force, X_WR @ ROD_TIP_R)
        self.meshcat.SetTransform(self.path, X, recording)
        self.meshcat.SetProperty(self.path, "scale", [1.0, 1.0, length], recording)
        self.meshcat.SetProperty(self.path, "visible", True, recording)
