"""Force sensing in the robot cell: the wrist's force-torque sensor (the station's
``wrist.wrench``: what the robot's sensor reads), the environment's wrench on the tool computed
from it and the measured joints (the controller's, :class:`ToolContactWrench`), and the contact
forces on the robot (what the simulation knows: :class:`ContactMonitor`, for the outcome).

The wrist sensor is MultibodyPlant's reaction force in the weld between the flange (frame E) and
the tool (its body frame R; S the weld's child frame, the sensor's frame: S = R for a tool welded
by its body frame, R = E turned by task.tool_tilt for the shipped rod): Drake's
``reaction_forces`` output holds, per joint, the spatial force F_CJc_Jc that the parent body
exerts on the child through the joint, at the child's joint frame, expressed in it. For the tool
at rest, Newton-Euler gives::

    F_flange + m g + F_contact = m a_cm ~ 0,        (forces on the tool)
    M_flange + c x m g + M_contact = 0               (moments about S's origin; c the tool's CoM)

so the environment's wrench on the tool, its weight removed, is (quasi-static: the 20 g rod's
inertia m a_cm is not removed; it reads up to about 1.6 N during the alignment's fastest moves,
and below 0.2 N in the insertion's steady approach)::

    F_contact = -F_flange - m g,     M_contact(S) = -M_flange - c x m g,
    M_contact(tip) = M_contact(S) - p_tip x F_contact    (p_tip the tool's tip from S's origin).

The controller knows m, c and p_tip from its own model of the tool (the station's directives),
and the sensor's orientation R_WS from the measured joints: nothing of the simulation.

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
    "net_period_max",
    "net_latest",
    "net_run_max",
    "single_period_max",
    "single_run_max",
    "wrist_minus_net_run_max",
)


def contact_wrench(F_flange_R, R_WR, mass, com_R, tip_R):
    """The environment's wrench on the tool from the wrist's reading (see the module's docstring).

    Args:
        F_flange_R: (6,) [torque (3) N m, force (3) N] that the flange exerts on the tool, about
            the sensor frame S's origin, expressed in S (Drake's reaction force of the weld).
        R_WR: (3, 3) the sensor frame's orientation in W.
        mass: the tool's mass [kg]; com_R: (3,) its centre of mass in S [m].
        tip_R: (3,) the tool's tip in S [m].

    Returns:
        (6,) [moment about the tool's tip (3) N m, force (3) N], expressed in W.
    """
    F_flange_R = np.asarray(F_flange_R, float)
    weight_R = R_WR.T @ (mass * GRAVITY_W)
    force_R = -F_flange_R[3:] - weight_R
    moment_R = -F_flange_R[:3] - cross(com_R, weight_R)
    moment_tip_R = moment_R - cross(tip_R, force_R)
    return np.concatenate([R_WR @ moment_tip_R, R_WR @ force_R])


class WristForceSensor(LeafSystem):
    """The wrist's six-axis force-torque sensor between the flange and the tool (the station's).

    .. pydrake_system::

        name: WristForceSensor
        input_ports:
        - reaction_forces
        - body_poses
        output_ports:
        - wrench
        - contact_wrench

    ``wrench`` (6,): the reading (the station's ``wrist.wrench``), [torque, force] that the
    flange exerts on the tool through the weld, about the sensor frame S's origin (the weld's
    child frame), in S [N m, N] (it includes the tool's weight). ``contact_wrench`` (6,): the
    ground truth of what :class:`ToolContactWrench` computes from the reading, with the true
    pose of S (``truth.contact_wrench``: for the outcome, the logs and Meshcat, read at every
    plant step, where the plant's body poses are at hand). Both feedthrough of the plant's
    outputs (which the plant samples at each step: no feedthrough of its inputs).

    Args:
        plant: the station's finalised plant; models: its :class:`partial_servo.cell.cell_models.CellModels`.
    """

    def __init__(self, plant, models):
        super().__init__()
        weld = models.weld
        self.joint = int(weld.index())
        sensor_frame = weld.frame_on_child()  # (not kept: a frame keeps its plant, and the diagram, alive)
        self.body = int(sensor_frame.body().index())
        self.X_BS = RigidTransform(sensor_frame.GetFixedPoseInBodyFrame())
        self.set_tool(plant, models)
        self._reaction = self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce()]))
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareVectorOutputPort("wrench", 6, self._wrench, {self._reaction.ticket()})
        self.DeclareVectorOutputPort(
            "contact_wrench", 6, self._contact_wrench, {self._reaction.ticket(), self._poses.ticket()}
        )

    def set_tool(self, plant, models):
        """The tool's mass, centre of mass and tip in S, from ``plant`` at its default positions
        (as built; again where a reused diagram's defaults change,
        :mod:`partial_servo.cell.retarget`: they agree to round-off only)."""
        context = plant.CreateDefaultContext()
        sensor_frame = models.weld.frame_on_child()
        inertia = plant.CalcSpatialInertia(context, sensor_frame, [b.index() for b in models.tool_bodies])
        self.mass, self.com_S = float(inertia.get_mass()), np.array(inertia.get_com())
        self.tip_S = np.array(models.tip_frame.CalcPose(context, sensor_frame).translation())

    def reading(self, context):
        """The weld's reaction force (6,) [torque, force] on the tool, about S, in S."""
        F = self._reaction.Eval(context)[self.joint]
        return np.concatenate([F.rotational(), F.translational()])

    def _wrench(self, context, output):
        output.SetFromVector(self.reading(context))

    def _contact_wrench(self, context, output):
        R_WS = (self._poses.Eval(context)[self.body] @ self.X_BS).rotation().matrix()
        output.SetFromVector(contact_wrench(self.reading(context), R_WS, self.mass, self.com_S, self.tip_S))


class ToolContactWrench(LeafSystem):
    """The environment's wrench on the tool (:func:`contact_wrench`), from the wrist's reading and
    the measured joints, on the controller's own model of the arm and the tool.

    .. pydrake_system::

        name: ToolContactWrench
        input_ports:
        - wrench
        - arm_position
        output_ports:
        - contact_wrench

    ``contact_wrench`` (6,): [moment about the tool's tip (3) N m, force (3) N] on the tool, in W,
    its weight removed; feedthrough of both inputs.

    Args:
        kinematics: the controller's :class:`partial_servo.cell.arm_kinematics.ArmKinematics`
            (its plant is the controller's, its models name the sensor's weld and the tool).
    """

    def __init__(self, kinematics):
        super().__init__()
        plant, models = kinematics.plant, kinematics.models
        self.plant, self.position_indices = plant, kinematics.position_indices
        self.context = plant.CreateDefaultContext()  # scratch: kinematics only, holds no state
        self.sensor_frame = models.weld.frame_on_child()
        inertia = plant.CalcSpatialInertia(self.context, self.sensor_frame, [b.index() for b in models.tool_bodies])
        self.mass, self.com_S = float(inertia.get_mass()), np.array(inertia.get_com())
        X_SK = models.tip_frame.CalcPose(self.context, self.sensor_frame)  # K in S
        self.tip_S = np.array(X_SK.translation())
        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self._position = self.DeclareVectorInputPort("arm_position", kinematics.size)
        self.DeclareVectorOutputPort("contact_wrench", 6, self._calc)

    def _calc(self, context, output):
        q = self.plant.GetPositions(self.context)
        q[self.position_indices] = self._position.Eval(context)
        self.plant.SetPositions(self.context, q)
        R_WS = self.sensor_frame.CalcPoseInWorld(self.context).rotation().matrix()
        output.SetFromVector(contact_wrench(self._wrench.Eval(context), R_WS, self.mass, self.com_S, self.tip_S))


def robot_contact_forces(contact_results, robot_bodies, robot_geometries):
    """(the sum of the contact forces' magnitudes, the net force (3,) in W, the largest single
    contact force) [N] on the robot (the arm's bodies and the rod) from the rest of the world,
    from a plant's ``ContactResults``: point pairs whose body A or B is in ``robot_bodies`` (body
    indices; Drake's ``contact_force()`` acts on B), and hydroelastic surfaces one of whose
    geometries is in ``robot_geometries`` (the GeometryIds' integer values; ``F_Ac_W`` acts on
    the body of M). The net force is what the wrist senses (less the tool's inertia and weight);
    the sum of magnitudes is not a force: one touch of a polygonal bore's overlapping pieces, or a
    rod pinched on two sides, counts each contact (a contact within the robot counts in the sum
    and the largest, not in the net)."""
    total, largest, net = 0.0, 0.0, np.zeros(3)
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        on_a, on_b = info.bodyA_index() in robot_bodies, info.bodyB_index() in robot_bodies
        if on_a or on_b:
            force = np.asarray(info.contact_force())
            magnitude = float(np.linalg.norm(force))
            total, largest = total + magnitude, max(largest, magnitude)
            if on_a != on_b:
                net += force if on_b else -force
    for i in range(contact_results.num_hydroelastic_contacts()):
        info = contact_results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        on_m, on_n = surface.id_M().get_value() in robot_geometries, surface.id_N().get_value() in robot_geometries
        if on_m or on_n:
            force = np.asarray(info.F_Ac_W().translational())
            magnitude = float(np.linalg.norm(force))
            total, largest = total + magnitude, max(largest, magnitude)
            if on_m != on_n:
                net += force if on_m else -force
    return total, net, largest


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
        - net_contact_force

    Update (every ``time_step``): from :func:`robot_contact_forces` of the plant's contact
    results, f the sum of the magnitudes, g = |net force| and c the largest single contact; s =
    |force| of the wrist's ``contact_wrench`` (the station's ``truth.contact_wrench``,
    :class:`WristForceSensor`'s, which :class:`ToolContactWrench` computes alike; 0 if
    unconnected). ``contact_force`` = [the largest f of the current window, the latest f, the
    largest f of the run] [N]; ``wrist_force`` = [the window's largest s, the latest s, the
    run's largest s [N], the window's and the run's largest |moment| about the rod's end [N m]];
    ``net_contact_force`` = [the window's largest g, the latest g, the run's largest g, the
    window's and the run's largest c, the run's largest |s - g| (how the wrist agrees with the
    net force: its inertia error, and a contact on the arm's links, which the wrist does not
    see)] [N].
    Window j holds the plant steps in (t_{j-1} + d, t_j + d] (d = ``offset``, the pipeline's
    sampling instant): the motion that led to image j, so row j of the logs holds it. State: :data:`MONITOR_FIELDS`.
    """

    def __init__(self, robot_bodies, robot_geometries, time_step, period, offset):
        super().__init__()
        self.robot_bodies = frozenset(robot_bodies)
        # The ids' values: the GeometryIds a plant returns keep the plant (and its diagram) alive.
        self.robot_geometries = frozenset(
            int(g) if isinstance(g, int) else int(g.get_value()) for g in robot_geometries
        )
        self.period, self.offset = period, offset
        self._results = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._wrist = self.DeclareVectorInputPort("contact_wrench", 6)
        self.DeclareDiscreteState(len(MONITOR_FIELDS))
        for name, entries in (
            ("contact_force", [0, 1, 3]),
            ("wrist_force", [4, 5, 6, 7, 8]),
            ("net_contact_force", [9, 10, 11, 12, 13, 14]),
        ):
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
        if results.num_point_pair_contacts() or results.num_hydroelastic_contacts():
            force, net_force, single = robot_contact_forces(results, self.robot_bodies, self.robot_geometries)
            net = float(np.linalg.norm(net_force))
        else:
            force = net = single = 0.0
        wrench = self._wrist.Eval(context) if self._wrist.HasValue(context) else np.zeros(6)
        wrist, torque = float(np.linalg.norm(wrench[3:])), float(np.linalg.norm(wrench[:3]))
        x = discrete_state.get_mutable_vector().get_mutable_value()  # MONITOR_FIELDS, in place
        window = math.ceil((context.get_time() - self.offset) / self.period)
        if window != x[2]:
            x[2], x[0], x[4], x[7], x[9], x[12] = window, 0.0, 0.0, 0.0, 0.0, 0.0
        x[1], x[5], x[10] = force, wrist, net
        x[0], x[3] = max(x[0], force), max(x[3], force)
        x[4], x[6] = max(x[4], wrist), max(x[6], wrist)
        x[7], x[8] = max(x[7], torque), max(x[8], torque)
        x[9], x[11] = max(x[9], net), max(x[11], net)
        x[12], x[13] = max(x[12], single), max(x[13], single)
        x[14] = max(x[14], abs(wrist - net))


# Meshcat's wrist arrow: its length per newton [m/N], its radius [m], and the smallest force drawn [N].
ARROW_SCALE = 0.005
ARROW_RADIUS = 0.0012
ARROW_MIN_FORCE = 0.05
ARROW_PATH = "wrist_force"


class WristForceArrow(LeafSystem):
    """Meshcat: the wrist's sensed contact force (the station's ``truth.contact_wrench``)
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

    def __init__(self, meshcat, rod_body, tip_R, period, path=ARROW_PATH):
        super().__init__()
        self.meshcat, self.path, self.body, self.tip_R = meshcat, path, int(rod_body.index()), np.asarray(tip_R)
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
        X, length = self.arrow_pose(force, X_WR @ self.tip_R)
        self.meshcat.SetTransform(self.path, X, recording)
        self.meshcat.SetProperty(self.path, "scale", [1.0, 1.0, length], recording)
        self.meshcat.SetProperty(self.path, "visible", True, recording)
