"""The robot cell's station (after manipulation's ``MakeHardwareStation`` and Drake's
``examples/hardware_sim``): everything a real cell is, built from the scenario's station block
(:mod:`partial_servo.scenario.tasks.station`), as one Diagram with named ports.

What a real cell gives (the controller reads these only, :mod:`partial_servo.cell.controller`)::

    inputs   arm.position (n)            the arm's commanded joint positions [rad]
             arm.velocity (n)            their commanded velocities (the trajectory's feed-forward) [rad/s]
             arm.torque (n)              a feed-forward joint torque added to the servos' [N m]
             table.position (1)          the turntable's commanded angle (the camera angle theta) [rad]
    outputs  camera.rgb_image            the camera's colour image (ImageRgba8U)
             camera.depth_image          its depth image (ImageDepth32F), where task.station.camera.depth
             arm.position_measured (n)   the arm's joints, in the order of task.station.arm.joints (an
                                         empty list: the model's actuators' order) [rad]
             arm.velocity_estimated (n)  their velocities [rad/s]
             table.position_measured (1) the turntable's angle [rad]
             wrist.wrench (6)            the wrist sensor's reading: [torque, force] the flange exerts
                                         on the tool, about the sensor frame's origin, in it [N m, N]

Ground truth, for the outcome, the figures and the tests alone (never the controller's; the one
allowed exception is the simulation-only label-image measurement, ``camera.cell_image: label``)::

    truth.plant_state      the plant's whole state [q; v]
    truth.contact_results  the plant's ContactResults
    truth.label_image      the renderer's label image (ImageLabel16I): a perfect segmentation
    truth.body_poses       every body's pose in W
    truth.contact_wrench   the environment's wrench on the tool, about its tip, in W [N m, N]:
                           what the controller computes from wrist.wrench, with the true poses

Inside: the MultibodyPlant and its SceneGraph (contact, Meshcat); the camera's own SceneGraph
with a kinematic copy of the cell (the same models, bodies and render labels, in a plant that is
never simulated) posed from the plant's state by Drake's ``MultibodyPositionToGeometryPose``, so
that the renderer's geometry is re-posed only when the sensor renders, once per look (SceneGraph
re-poses every dynamic geometry of its render engines whenever its query is evaluated: on the
plant's scene graph that is every plant step); the RgbdSensor on the turntable (Drake's
``CameraConfig``), its colour image rendered only in the window of the tool and the part
(:mod:`partial_servo.cell.render_window`; an ROI readout, as machine-vision cameras do); the
wrist sensor (:class:`partial_servo.cell.force_sensing.WristForceSensor`); and the joint
drivers of a position-controlled industrial arm: the plant's implicit PD of each joint
(``set_controller_gains``, gains from ``task.station.arm.gains``) towards [arm.position,
arm.velocity], plus the feed-forward torque arm.torque (as Drake's iiwa driver's
``iiwa.torque``) and, with ``task.station.arm.gravity_compensation: driver``, the driver's own
gravity compensation at the measured joints (Drake's ``InverseDynamics`` in
gravity-compensation mode), the sum clamped by the plant to the models' effort limits; the
table's PD towards [table.position, 0]. Gravity is on. By default
(``gravity_compensation: controller``) the controller sends the gravity torque at its target as
arm.torque, as the 6-joint cell has always done (its numbers are those; the driver's
compensation at the measured joints changes the transient of every move, which the 0.25 mm
cell's contact feels: 8 looks instead of 9 on its default start, docs/ROBOT_CELL.md). The
7-joint cell's driver compensates: the controller's torque is held at vision's target, and
there the force rule's moves of a few centimetres left the heavier arm 0.5 mm off.

A port of the driver's that only has positions (no velocity feed-forward) gets its velocity by
Drake's ``StateInterpolatorWithDiscreteDerivative``; the controller here sends both.
"""

import logging
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    Box,
    CollisionFilterDeclaration,
    MakeRenderEngineVtk,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.lcm import DrakeLcm
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, PdControllerGains
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain, Multiplexer
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.systems.sensors import RgbdSensor

from partial_servo.cell.camera import camera_config, camera_mount, check_mount
from partial_servo.cell.cell_models import actuated_joints, add_cell_models, check_looks, check_mouth, control_plant
from partial_servo.cell.force_sensing import WristForceSensor
from partial_servo.cell.model import CellGeometry, _register_visual
from partial_servo.cell.render_window import add_windowed_camera

_logger = logging.getLogger(__name__)

# The station's ports (the module's docstring): what a real cell gives, and the ground truth.
SENSOR_OUTPUTS = (
    "camera.rgb_image",
    "camera.depth_image",
    "arm.position_measured",
    "arm.velocity_estimated",
    "table.position_measured",
    "wrist.wrench",
)
COMMAND_INPUTS = ("arm.position", "arm.velocity", "arm.torque", "table.position")
TRUTH_PREFIX = "truth."
# Default servo gains of a joint the scenario gives none for: p from the joint's effort limit
# (its full torque at this error [rad]); without one, DEFAULT_STIFFNESS; d for critical damping
# of the joint's inertia at home (the mass matrix's diagonal).
DEFAULT_FULL_EFFORT_ERROR = 0.2
DEFAULT_STIFFNESS = 100.0


@dataclass
class Cell:
    """Handles of the built station: the plant and its scene graph (contact, Meshcat), the
    sensor, the camera's kinematic copy of the plant with its own scene graph
    (``render_plant``, ``render_scene_graph``: the renderer), the resolved names
    (:class:`partial_servo.cell.cell_models.CellModels`) and the geometry (``params``)."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    sensor: RgbdSensor
    models: object
    params: CellGeometry
    render_plant: MultibodyPlant = None
    render_scene_graph: SceneGraph = None
    render_models: object = None
    camera_config: object = None

    @property
    def arm(self):
        return self.models.arm

    @property
    def table(self):
        return self.models.table

    @property
    def rod_body(self):
        """The tool's body (the rod)."""
        return self.models.tool_body

    @property
    def pipe_body(self):
        """The part's body (the pipe)."""
        return self.models.part_body

    @property
    def camera_body(self):
        return self.models.camera_body

    def rod_label(self):
        """The tool's render label (its body's index: the label image's value)."""
        return int(self.rod_body.index())

    def pipe_label(self):
        """The part's render label."""
        return int(self.pipe_body.index())

    def arm_position_indices(self):
        """(n,) the arm's joints' indices in the plant's positions, in the command's order."""
        return np.array([joint.position_start() for joint in self.models.joints])

    def table_position_index(self):
        return self.models.table_joint.position_start()

    def clear_colour(self):
        """The renderer's background (RGB in [0, 1]): the CameraConfig's."""
        rgba = self.camera_config.background
        return (rgba.r(), rgba.g(), rgba.b())

    def fresh_renderer(self, root_context):
        """Give the camera's scene graph in ``root_context`` (the diagram's that holds the
        station) a new RenderEngineVtk of the camera's parameters, the cell's shapes registered
        in it afresh, in place of the clone the context was made with.

        Why: the engine's images of one scene differ at a handful of edge pixels with the
        engine's provenance (the first clone of the model's engine, a later clone, one
        registered afresh: up to 103 grey levels at one pixel; docs/PERFORMANCE.md). Each run
        starts with an engine registered afresh, so that a run's images do not depend on how its
        context was made: a diagram built for it, or one reused from another trial
        (:mod:`partial_servo.cell.retarget`)."""
        name = self.camera_config.renderer_name
        context = self.render_scene_graph.GetMyMutableContextFromRoot(root_context)
        self.render_scene_graph.RemoveRenderer(context, name)
        self.render_scene_graph.AddRenderer(context, name, _render_engine(self.camera_config))


def default_gains(plant, models, home):
    """Each arm joint's servo gains where the scenario gives none: p = effort limit /
    :data:`DEFAULT_FULL_EFFORT_ERROR` (:data:`DEFAULT_STIFFNESS` without a limit), d = 2
    sqrt(p M_ii(home)) (critical damping of the joint alone), on a finalised ``plant``."""
    context = plant.CreateDefaultContext()
    q = plant.GetPositions(context)
    for joint, value in zip(models.joints, home):
        q[joint.position_start()] = value
    plant.SetPositions(context, q)
    M = plant.CalcMassMatrix(context)
    gains = []
    actuators = {
        plant.get_joint_actuator(i).joint().index(): plant.get_joint_actuator(i)
        for i in plant.GetJointActuatorIndices()
    }
    for joint in models.joints:
        limit = actuators[joint.index()].effort_limit()
        p = limit / DEFAULT_FULL_EFFORT_ERROR if np.isfinite(limit) else DEFAULT_STIFFNESS
        inertia = M[joint.velocity_start(), joint.velocity_start()]
        gains.append(PdControllerGains(p=p, d=2.0 * np.sqrt(p * inertia)))
    return gains


def _set_gains(plant, models, station, home, reference):
    """The arm's and the table's joint servos (before Finalize); ``reference``: a finalised
    plant of the same models, for the default gains' inertia."""
    given = [PdControllerGains(p=g.p, d=g.d) for g in station.arm.gains]
    gains = given or default_gains(*reference, home)
    actuators = {plant.get_joint_actuator(i).joint().index(): i for i in plant.GetJointActuatorIndices()}
    for joint, pd in zip(models.joints, gains):
        plant.get_mutable_joint_actuator(actuators[joint.index()]).set_controller_gains(pd)
    if models.table_joint.index() not in actuators:
        from partial_servo.scenario import ScenarioError

        raise ScenarioError(f"task.station.table.joint {station.table.joint!r} has no actuator")
    table = station.table.gains
    plant.get_mutable_joint_actuator(actuators[models.table_joint.index()]).set_controller_gains(
        PdControllerGains(p=table.p, d=table.d)
    )


def _add_camera_visuals(plant, models, X_MC):
    """Meshcat's camera: a housing on the camera body, a post and a bar from the mount up to it,
    behind it (outside its view: illustration only)."""
    black = np.array([0.05, 0.05, 0.05, 1.0])
    _register_visual(
        plant, models.camera_body, RigidTransform([0.0, 0.0, -0.04]), Box(0.05, 0.04, 0.05), "camera_housing", black
    )
    mount = models.mount_frame
    X_BM = mount.GetFixedPoseInBodyFrame()
    p_BC = (X_BM @ X_MC).translation()
    radial = np.array([p_BC[0], p_BC[1], 0.0]) / max(np.hypot(p_BC[0], p_BC[1]), 1e-9)
    post_xy = p_BC[:2] + 0.06 * radial[:2]
    post_height = p_BC[2] - 0.03
    grey = np.array([0.3, 0.3, 0.32, 1.0])
    body = mount.body()
    _register_visual(
        plant,
        body,
        RigidTransform([post_xy[0], post_xy[1], 0.02 + post_height / 2]),
        Box(0.03, 0.03, post_height),
        "post",
        grey,
    )
    _register_visual(
        plant,
        body,
        RigidTransform([post_xy[0] - 0.03 * radial[0], post_xy[1] - 0.03 * radial[1], post_height + 0.01]),
        Box(0.06, 0.06, 0.02),
        "bar",
        grey,
    )


def _render_engine(config):
    """RenderEngineVtk with the CameraConfig's background (and its renderer_class parameters)."""
    params = (
        config.renderer_class if isinstance(config.renderer_class, RenderEngineVtkParams) else RenderEngineVtkParams()
    )
    if config.background is not None:
        rgba = config.background
        params.default_clear_color = [rgba.r(), rgba.g(), rgba.b()]
    return MakeRenderEngineVtk(params)


def _selection(rows, size):
    """(len(rows), size): the matrix whose row i picks entry rows[i]."""
    S = np.zeros((len(rows), size))
    S[np.arange(len(rows)), rows] = 1.0
    return S


def build_station(scenario, q0, meshcat=None, render_window=True, reference=None):
    """The station of ``scenario`` (an InsertionCell) as a Diagram with the module's ports.

    Args:
        scenario: a validated :class:`partial_servo.scenario.Scenario`.
        q0: (n,) the arm's joints at the start (the plant's default positions); the table starts
            at camera.theta0.
        meshcat: a ``Meshcat`` to draw the cell in (``task.visualization``), or None.
        render_window: the colour image rendered in the tool's and the part's window only
            (:mod:`partial_servo.cell.render_window`); False renders it whole.
        reference: (plant, CellModels) of the cell's models alone, finalised
            (:func:`partial_servo.cell.cell_models.control_plant`), for the checks of the mount and
            the part and the default gains; None: made here.

    Returns:
        (station Diagram, :class:`Cell`). ScenarioError (one line) for a station the scenario
        describes wrongly (a missing file, model or frame, a part or mount that is not where the
        task puts it).
    """
    task, camera, station = scenario.task, scenario.camera, scenario.task.station
    params = CellGeometry.of(scenario)
    config = camera_config(scenario)
    reference = reference if reference is not None else control_plant(scenario)
    check_mouth(scenario, *reference, params)
    X_MC = camera_mount(params, check_mount(scenario, *reference, params))
    home = station.arm.home or np.zeros(len(reference[1].joints))

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(task.plant, builder)
    models = add_cell_models(plant, scenario, params, illustrated=meshcat is not None, X_MC=X_MC)
    _add_camera_visuals(plant, models, X_MC)
    _set_gains(plant, models, station, home, reference)
    plant.Finalize()
    robot = plant.CollectRegisteredGeometries(models.robot_bodies)
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(robot))
    for joint, value in zip(models.joints, q0):
        joint.set_default_positions([value])
    models.table_joint.set_default_angle(camera.theta0)

    # The camera's own scene graph (see the module's docstring): a kinematic copy of the cell
    # posed from the plant's state only when it is queried, i.e. when the sensor renders.
    render_scene_graph = builder.AddNamedSystem("render_scene_graph", SceneGraph())
    render_plant = MultibodyPlant(0.0)
    render_plant.RegisterAsSourceForSceneGraph(render_scene_graph)
    render_models = add_cell_models(render_plant, scenario, params, camera_copy=True, X_MC=X_MC)
    render_plant.Finalize()
    same = (
        render_plant.num_bodies() == plant.num_bodies()
        and render_plant.num_positions() == plant.num_positions()
        and all(
            render_plant.get_body(BodyIndex(i)).scoped_name().get_full()
            == plant.get_body(BodyIndex(i)).scoped_name().get_full()
            for i in range(plant.num_bodies())
        )
    )
    if not same:
        raise RuntimeError("the camera's copy of the cell does not match the plant")  # a programming error
    check_looks(scenario, render_scene_graph, render_plant, render_models)
    render_scene_graph.AddRenderer(config.renderer_name, _render_engine(config))
    poses = builder.AddNamedSystem(
        "render_poses", MultibodyPositionToGeometryPose(render_plant, input_multibody_state=True)
    )
    builder.Connect(plant.get_state_output_port(), poses.get_input_port())
    builder.Connect(poses.get_output_port(), render_scene_graph.get_source_pose_port(render_plant.get_source_id()))
    color_camera, depth_camera = config.MakeCameras()
    sensor = RgbdSensor(
        render_plant.GetBodyFrameIdOrThrow(render_models.camera_body.index()),
        RigidTransform(),
        color_camera,
        depth_camera,
    )
    sensor.set_name("camera_sensor")
    builder.AddSystem(sensor)
    builder.Connect(render_scene_graph.get_query_output_port(), sensor.query_object_input_port())
    cell = Cell(
        plant=plant,
        scene_graph=scene_graph,
        sensor=sensor,
        models=models,
        params=params,
        render_plant=render_plant,
        render_scene_graph=render_scene_graph,
        render_models=render_models,
        camera_config=config,
    )
    if render_window and scenario.camera.cell_image == "colour":
        rgb = add_windowed_camera(builder, cell).GetOutputPort("color_image")
    else:
        rgb = sensor.color_image_output_port()
    builder.ExportOutput(rgb, "camera.rgb_image")
    if config.depth:
        builder.ExportOutput(sensor.depth_image_32F_output_port(), "camera.depth_image")

    # The drivers: each joint's implicit PD towards the command, gravity compensated.
    n = len(models.joints)
    command = builder.AddNamedSystem("arm_command", Multiplexer([n, n]))
    builder.ExportInput(command.get_input_port(0), "arm.position")
    builder.ExportInput(command.get_input_port(1), "arm.velocity")
    actuated = [joint.index() for joint in actuated_joints(plant, models.arm)]
    order = [[j.index() for j in models.joints].index(index) for index in actuated]
    if order == list(range(n)):
        builder.Connect(command.get_output_port(), plant.get_desired_state_input_port(models.arm))
    else:  # the desired state in the actuators' order
        permute = builder.AddNamedSystem(
            "arm_command_order", MatrixGain(_selection(order + [n + k for k in order], 2 * n))
        )
        builder.Connect(command.get_output_port(), permute.get_input_port())
        builder.Connect(permute.get_output_port(), plant.get_desired_state_input_port(models.arm))
    table = builder.AddNamedSystem("table_command", MatrixGain(np.array([[1.0], [0.0]])))
    builder.ExportInput(table.get_input_port(), "table.position")
    builder.Connect(table.get_output_port(), plant.get_desired_state_input_port(models.table))
    # arm.torque into the plant's actuation vector (the actuators' order; the table's is 0).
    feedforward = np.zeros((plant.num_actuators(), n))
    for j, joint in enumerate(models.joints):
        (actuator,) = [
            plant.get_joint_actuator(i)
            for i in plant.GetJointActuatorIndices()
            if plant.get_joint_actuator(i).joint().index() == joint.index()
        ]
        feedforward[actuator.input_start(), j] = 1.0  # its entry of the plant's actuation vector
    torque = builder.AddNamedSystem("arm_torque", MatrixGain(feedforward))
    builder.ExportInput(torque.get_input_port(), "arm.torque")
    if station.arm.gravity_compensation == "driver":
        gravity = builder.AddNamedSystem(
            "gravity_compensation", InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation)
        )
        actuation = builder.AddNamedSystem("gravity_actuation", MatrixGain(plant.MakeActuationMatrix().T))
        total = builder.AddNamedSystem("actuation", Adder(2, plant.num_actuators()))
        builder.Connect(plant.get_state_output_port(), gravity.get_input_port_estimated_state())
        builder.Connect(gravity.get_output_port_generalized_force(), actuation.get_input_port())
        builder.Connect(actuation.get_output_port(), total.get_input_port(0))
        builder.Connect(torque.get_output_port(), total.get_input_port(1))
        builder.Connect(total.get_output_port(), plant.get_actuation_input_port())
    else:
        builder.Connect(torque.get_output_port(), plant.get_actuation_input_port())

    # What the sensors read.
    nx, positions = plant.num_multibody_states(), cell.arm_position_indices()
    velocities = plant.num_positions() + np.array([joint.velocity_start() for joint in models.joints])
    for name, rows in (
        ("arm.position_measured", positions),
        ("arm.velocity_estimated", velocities),
        ("table.position_measured", [cell.table_position_index()]),
    ):
        pick = builder.AddNamedSystem(name.replace(".", "_"), MatrixGain(_selection(list(rows), nx)))
        builder.Connect(plant.get_state_output_port(), pick.get_input_port())
        builder.ExportOutput(pick.get_output_port(), name)
    wrist = builder.AddNamedSystem("wrist_sensor", WristForceSensor(plant, models))
    builder.Connect(plant.get_reaction_forces_output_port(), wrist.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_body_poses_output_port(), wrist.GetInputPort("body_poses"))
    builder.ExportOutput(wrist.GetOutputPort("wrench"), "wrist.wrench")

    # Ground truth.
    builder.ExportOutput(plant.get_state_output_port(), "truth.plant_state")
    builder.ExportOutput(plant.get_contact_results_output_port(), "truth.contact_results")
    builder.ExportOutput(sensor.label_image_output_port(), "truth.label_image")
    builder.ExportOutput(plant.get_body_poses_output_port(), "truth.body_poses")
    builder.ExportOutput(wrist.GetOutputPort("contact_wrench"), "truth.contact_wrench")
    if meshcat is not None:
        from pydrake.visualization import ApplyVisualizationConfig

        # Meshcat only: the LCM half of the visualisation goes to an in-memory bus. The
        # publishers hold a bare pointer to it: it is kept beside the diagram (the Cell).
        cell.visualization_lcm = DrakeLcm("memq://")
        ApplyVisualizationConfig(task.visualization, builder, meshcat=meshcat, lcm=cell.visualization_lcm)
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram, cell
