"""The robot cell's models from the scenario's station block (:mod:`partial_servo.scenario.tasks.station`):
the directives processed into a plant after the station's frames (:func:`add_cell_models`), and
the names the task gives resolved in it (:class:`CellModels`, :func:`resolve_cell`): the arm's
model instance and joints, the tool's body, tip frame and the wrist sensor's weld, the part's
mouth, the turntable's joint and the camera's mount. Every name the models lack, every directive
that fails and every joint count that does not match is a one-line ScenarioError.

The same models go into three plants, with the same bodies in the same order (the same indices,
hence the same render labels): the station's simulated plant, the camera's kinematic copy of it
(:mod:`partial_servo.cell.station`) and the controller's own plant (:func:`control_plant`, no
scene graph: the robot's model a controller knows).
"""

import copy
from dataclasses import dataclass

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import ModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JointIndex, SpatialInertia, UnitInertia

from partial_servo.cell.model import CellGeometry, _add_pipe, add_anchor_frames, configure_package_map, goal_pose
from partial_servo.scenario import ScenarioError
from partial_servo.scenario.tasks.station import GENERATED_PART_MODEL

# The camera's body, which the station adds to the turntable's model instance.
CAMERA_BODY = "camera"
# The part's mouth frame must stand at the station's frame `goal` to this [m] and [rad].
MOUTH_TOLERANCE = 1e-6
# A model's diffuse colour is the scenario's colour when their directions agree to this [rad]
# (the colour measurement takes a pixel within 0.07 rad of it: cell.colour_image.MAX_ANGLE).
COLOUR_TOLERANCE = 0.02
# The tool's cylinder must have task.rod_radius and task.rod_length to this [m].
SIZE_TOLERANCE = 1e-6


def cell_directives(scenario):
    """The station's directives with the tool's tilt applied (``task.tool_tilt``): the
    ``add_weld`` directive whose child is the tool's body turned by it about its parent frame's
    z axis (ScenarioError where there is none to turn)."""
    station, tilt = scenario.task.station, scenario.task.tool_tilt
    directives = copy.deepcopy(list(station.directives))
    if tilt == 0.0:
        return directives
    welds = [d for d in directives if d.add_weld is not None and d.add_weld.child == station.tool.body]
    if len(welds) != 1:
        raise ScenarioError(
            f"task.tool_tilt turns the tool's weld: task.station.directives needs one add_weld whose child is "
            f"the tool's body {station.tool.body!r} (found {len(welds)})"
        )
    weld = welds[0].add_weld
    if weld.X_PC is not None and not weld.X_PC.IsDeterministic():
        raise ScenarioError(
            "task.tool_tilt turns the tool's weld: its X_PC must be a fixed transform, not a random one"
        )
    X_PC = RigidTransform() if weld.X_PC is None else weld.X_PC.GetDeterministicValue()
    weld.X_PC = Transform(RigidTransform(RotationMatrix.MakeZRotation(tilt)) @ X_PC)
    return directives


def _one_line(error):
    text = " ".join(str(error).split())
    return text[len("error: ") :] if text.startswith("error: ") else text


@dataclass
class CellModels:
    """The names of ``task.station`` resolved in a plant: the arm's model instance and joints
    (in the command's order) and its base (the body its chain of joints starts from), the tool's
    body, tip frame and sensor weld, the part's body and mouth frame, the table's joint and the
    camera's mount and body (None until added)."""

    plant: object
    arm: object
    joints: list
    tool_body: object
    tool_bodies: list
    tip_frame: object
    flange_frame: object
    weld: object
    part_body: object
    mouth_frame: object
    table_joint: object
    mount_frame: object
    camera_body: object = None
    tool_axis: np.ndarray = None
    base_body: object = None

    @property
    def table(self):
        """The turntable's model instance."""
        return self.table_joint.model_instance()

    @property
    def robot_bodies(self):
        """The arm's bodies and the tool's (the contact monitor's robot, never in contact with
        each other)."""
        plant = self.plant
        bodies = [plant.get_body(i) for i in plant.GetBodyIndices(self.arm)]
        return bodies + [body for body in self.tool_bodies if body not in bodies]


def actuated_joints(plant, model_instance):
    """The joints of ``model_instance`` that have an actuator, in the actuators' order (before or
    after Finalize: the plant's per-instance index lists exist only after it)."""
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
    return [actuator.joint() for actuator in actuators if actuator.model_instance() == model_instance]


def _frame(plant, name, what):
    """The frame ``name`` (``model::frame``, or a world frame) of ``plant``, or ScenarioError
    naming the frames its model has (or the models there are)."""
    model, _, frame = name.rpartition("::")
    try:
        if model:
            return plant.GetFrameByName(frame, plant.GetModelInstanceByName(model))
        return plant.GetFrameByName(name)
    except Exception:
        if model and plant.HasModelInstanceNamed(model):
            instance = plant.GetModelInstanceByName(model)
            names = sorted(plant.get_frame(i).name() for i in plant.GetFrameIndices(instance))
            known = f"the model {model!r} has the frames {', '.join(names)}"
        else:
            known = f"the models are {', '.join(_model_names(plant))}"
        raise ScenarioError(f"{what} names the frame {name!r}, which the cell's models lack ({known})") from None


def _model_names(plant):
    """The names of the plant's model instances but the world's and the default's."""
    from pydrake.multibody.tree import ModelInstanceIndex

    names = [plant.GetModelInstanceName(ModelInstanceIndex(i)) for i in range(plant.num_model_instances())]
    return [name for name in names if name not in ("WorldModelInstance", "DefaultModelInstance")]


def _tool_subtree(plant, tool_body, weld):
    """The tool's body and every body welded to it beyond the sensor's ``weld`` (the load the
    wrist sensor carries)."""
    bodies, grown = [tool_body], True
    while grown:
        grown = False
        for index in range(plant.num_joints()):
            joint = plant.get_joint(JointIndex(index))
            if joint.index() == weld.index() or joint.num_velocities() != 0:
                continue
            for a, b in ((joint.parent_body(), joint.child_body()), (joint.child_body(), joint.parent_body())):
                if a in bodies and b not in bodies and b.index() != plant.world_body().index():
                    bodies.append(b)
                    grown = True
    return bodies


def resolve_cell(plant, scenario):
    """:class:`CellModels` of ``task.station`` in ``plant`` (its models added, before or after
    Finalize); ScenarioError, one line, for a name the models lack, a joint count that does not
    match the gains or home configuration, or a tool not welded to the flange."""
    station = scenario.task.station
    try:
        arm = plant.GetModelInstanceByName(station.arm.model)
    except Exception:
        raise ScenarioError(f"task.station.arm.model: the cell has no model instance {station.arm.model!r}") from None
    actuated = actuated_joints(plant, arm)
    if station.arm.joints:
        joints = []
        for name in station.arm.joints:
            if not plant.HasJointNamed(name, arm):
                raise ScenarioError(f"task.station.arm.joints: the model {station.arm.model!r} has no joint {name!r}")
            joints.append(plant.GetJointByName(name, arm))
        extra = [j.name() for j in actuated if j.name() not in station.arm.joints]
        if extra:
            raise ScenarioError(
                f"task.station.arm.joints must list every actuated joint of {station.arm.model!r}; missing {extra}"
            )
    else:
        joints = actuated
    if len(joints) < 5:
        raise ScenarioError(
            f"task.station.arm: the arm {station.arm.model!r} drives {len(joints)} joints; the rod task is 5-D "
            "(the rod's end and direction): it needs at least 5"
        )
    for joint in joints:
        if joint.num_positions() != 1 or joint.num_velocities() != 1:
            raise ScenarioError(f"task.station.arm: joint {joint.name()!r} is not a one-degree-of-freedom joint")
        if joint.name() not in [j.name() for j in actuated]:
            raise ScenarioError(f"task.station.arm: joint {joint.name()!r} has no actuator")
    n = len(joints)
    for name, values in (("gains", station.arm.gains), ("home", station.arm.home)):
        if values and len(values) != n:
            raise ScenarioError(
                f"task.station.arm.{name} has {len(values)} entries but the arm {station.arm.model!r} has {n} joints"
            )
    tip = _frame(plant, station.tool.tip, "task.station.tool.tip")
    flange = _frame(plant, station.tool.flange, "task.station.tool.flange")
    tool_body = _frame(plant, station.tool.body, "task.station.tool.body").body()
    welds = [
        plant.get_joint(JointIndex(i))
        for i in range(plant.num_joints())
        if plant.get_joint(JointIndex(i)).child_body().index() == tool_body.index()
        and plant.get_joint(JointIndex(i)).num_velocities() == 0
    ]
    if len(welds) != 1 or welds[0].parent_body().index() != flange.body().index():
        raise ScenarioError(
            f"task.station.tool: the tool's body {station.tool.body!r} must be welded to the flange's body "
            f"{flange.body().scoped_name().get_full()!r} (the wrist sensor's weld, e.g. add_weld {{parent: "
            f"{station.tool.flange}, child: {station.tool.body}}})"
        )
    if tip.body().index() != tool_body.index():
        raise ScenarioError(
            f"task.station.tool.tip {station.tool.tip!r} must be a frame of the tool's body {station.tool.body!r}"
        )
    try:
        table_joint = plant.GetJointByName(
            station.table.joint.rpartition("::")[2],
            plant.GetModelInstanceByName(station.table.joint.rpartition("::")[0]),
        )
    except Exception:
        raise ScenarioError(f"task.station.table.joint: the cell has no joint {station.table.joint!r}") from None
    if table_joint.type_name() != "revolute":
        raise ScenarioError(f"task.station.table.joint {station.table.joint!r} must be a revolute joint")
    mouth = _frame(plant, station.part.mouth, "task.station.part.mouth") if station.part.generate is False else None
    children = {joint.child_body().index() for joint in joints}
    roots = [joint for joint in joints if joint.parent_body().index() not in children]
    if len(roots) != 1:
        raise ScenarioError(
            f"task.station.arm.joints do not form one chain: {[j.name() for j in roots]} each start from a body "
            "no other arm joint moves"
        )
    return CellModels(
        plant=plant,
        arm=arm,
        joints=joints,
        tool_body=tool_body,
        tool_bodies=_tool_subtree(plant, tool_body, welds[0]),
        tip_frame=tip,
        flange_frame=flange,
        weld=welds[0],
        part_body=mouth.body() if mouth is not None else None,
        mouth_frame=mouth,
        table_joint=table_joint,
        mount_frame=_frame(plant, station.table.mount, "task.station.table.mount"),
        tool_axis=np.asarray(station.tool.axis, float) / np.linalg.norm(station.tool.axis),
        base_body=roots[0].parent_body(),
    )


def add_cell_models(plant, scenario, params, parser=None, camera_copy=False, illustrated=True, X_MC=None):
    """The cell's models in ``plant``: the station's frames, the directives, the generated pipe
    (``task.station.part.generate``) and, with ``X_MC`` (the camera in its mount frame), the
    camera body welded to the mount. Called for the plant, for the camera's kinematic copy of it
    (``camera_copy``: the pipe's perception shapes only, no camera housing) and for the
    controller's own plant (no scene graph), so that all have the same bodies, in the same
    order: the same indices, hence the same render labels (:mod:`partial_servo.cell.station`).
    ``illustrated``: the plant's pipe has illustration shapes (:func:`_add_pipe`).

    Returns:
        :class:`CellModels` (ScenarioError, one line, for a directive or name that fails).
    """
    station = scenario.task.station
    parser = parser if parser is not None else Parser(plant)
    configure_package_map(parser.package_map(), station)
    add_anchor_frames(plant, params)
    try:
        ProcessModelDirectives(ModelDirectives(directives=cell_directives(scenario)), plant, parser)
    except ScenarioError:
        raise
    except Exception as error:  # Drake's message names the file, model or frame
        raise ScenarioError(f"task.station.directives: {_one_line(error)}") from None
    models = resolve_cell(plant, scenario)
    if station.part.generate and plant.HasModelInstanceNamed(GENERATED_PART_MODEL):
        raise ScenarioError(
            f"task.station.directives: a model is named {GENERATED_PART_MODEL!r}, the name of the pipe the station "
            "builds (task.station.part.generate: true): rename it, or set generate: false to use it as the part"
        )
    if X_MC is not None and plant.HasBodyNamed(CAMERA_BODY, models.table):
        raise ScenarioError(
            f"task.station.table: the turntable's model has a body named {CAMERA_BODY!r}, the name of the camera body "
            "the station adds to it: rename it"
        )
    if station.part.generate:
        models.part_body = _add_pipe(plant, params, station.part.colour, camera_copy, illustrated)
        models.mouth_frame = plant.GetFrameByName("mouth", models.part_body.model_instance())
    if X_MC is not None:
        mount = models.mount_frame
        camera = plant.AddRigidBody(
            CAMERA_BODY,
            models.table,
            SpatialInertia(0.2, np.zeros(3), UnitInertia.SolidBox(0.05, 0.05, 0.05)),
        )
        plant.WeldFrames(mount, camera.body_frame(), X_MC)
        models.camera_body = camera
    return models


def control_plant(scenario):
    """(plant, CellModels): a finalised MultibodyPlant of the cell's models with no scene graph
    (the directives and the generated pipe's body): the kinematics and the dynamics the
    controller knows (the robot's own model), the start's checks and the camera's mount."""
    plant = MultibodyPlant(0.0)
    models = add_cell_models(plant, scenario, CellGeometry.of(scenario))
    plant.Finalize()
    check_chain(plant, models)
    return plant, models


def check_chain(plant, models):
    """Only the arm's joints move the tool: a mobile joint of a finalised ``plant`` that is not
    one of them (a passive joint, an actuated one left out, a floating base that no directive
    welds) but moves the tool's body is a ScenarioError naming it (it would get no command, and
    the controller's model would take it for fixed)."""
    arm = {joint.index() for joint in models.joints}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_velocities() == 0 or index in arm:
            continue
        if models.tool_body.index() in plant.GetBodiesKinematicallyAffectedBy([index]):
            raise ScenarioError(
                f"the joint {plant.GetModelInstanceName(joint.model_instance()) + '::' + joint.name()!r} "
                f"({joint.type_name()}) moves the tool but is not one of "
                "task.station.arm.joints: list it, or weld what it frees (a model left unwelded floats)"
            )


def check_mouth(scenario, plant, models, params):
    """A part of the directives (``part.generate: false``) must have its mouth frame at the
    station's frame ``goal`` (ScenarioError naming how far off it is)."""
    if scenario.task.station.part.generate:
        return
    context = plant.CreateDefaultContext()
    X_WP = models.mouth_frame.CalcPoseInWorld(context)
    X_goal = goal_pose(params)
    off = float(np.linalg.norm(X_WP.translation() - X_goal.translation()))
    angle = float(np.arccos(np.clip(X_WP.rotation().matrix()[:, 2] @ X_goal.rotation().matrix()[:, 2], -1.0, 1.0)))
    if off > MOUTH_TOLERANCE or angle > MOUTH_TOLERANCE:
        raise ScenarioError(
            f"task.station.part.mouth {scenario.task.station.part.mouth!r} stands {1000 * off:.2f} mm and {angle:.4g} "
            "rad from the frame goal (the pipe top at task.pipe_top_height, z along (task.alpha_d, 1, task.beta_d)): "
            f"weld it there (add_weld {{parent: goal, child: {scenario.task.station.part.mouth}}}) or set the task's "
            "geometry to the part's"
        )


def _direction_angle(a, b):
    a, b = np.asarray(a, float)[:3], np.asarray(b, float)[:3]
    return float(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0)))


def check_looks(scenario, scene_graph, plant, models):
    """The tool's and the part's rendered geometry (the perception shapes of the camera's copy of
    the cell, in ``scene_graph``, of ``plant``) is what the scenario says: each of their diffuse
    colours within :data:`COLOUR_TOLERANCE` of ``task.station.tool.colour`` / ``part.colour`` (the
    colour measurement finds them by these), and a tool drawn as one cylinder of radius
    ``task.rod_radius`` and length ``task.rod_length``. ScenarioError otherwise, naming the shape."""
    from pydrake.geometry import Cylinder, RenderLabel, Role

    station, task = scenario.task.station, scenario.task
    inspector = scene_graph.model_inspector()
    tool_frames = {plant.GetBodyFrameIdOrThrow(body.index()) for body in models.tool_bodies}
    part_label = RenderLabel(int(models.part_body.index()))
    tool_shapes, part_shapes = [], []
    for geometry in inspector.GetAllGeometryIds(Role.kPerception):
        properties = inspector.GetPerceptionProperties(geometry)
        if inspector.GetFrameId(geometry) in tool_frames:
            tool_shapes.append(geometry)
        elif properties.GetPropertyOrDefault("label", "id", RenderLabel.kDontCare) == part_label:
            part_shapes.append(geometry)
    for what, shapes, colour in (
        ("tool", tool_shapes, station.tool.colour),
        ("part", part_shapes, station.part.colour),
    ):
        if not shapes:
            raise ScenarioError(
                f"task.station.{what}: the camera sees no shape of the {what} (it has no visual geometry)"
            )
        if scenario.camera.cell_image != "colour":
            continue
        for geometry in shapes:
            properties = inspector.GetPerceptionProperties(geometry)
            rgb = None
            if properties.HasProperty("phong", "diffuse"):
                diffuse = properties.GetProperty("phong", "diffuse")
                rgb = (diffuse.r(), diffuse.g(), diffuse.b())
            if rgb is None or not _direction_angle(rgb, colour) <= COLOUR_TOLERANCE:  # NaN for black: refused
                drawn = None if rgb is None else [round(c, 3) for c in rgb]
                raise ScenarioError(
                    f"task.station.{what}.colour is {list(colour)} but the {what}'s shape "
                    f"{inspector.GetName(geometry)!r} is drawn in {drawn}: the colour measurement finds the "
                    f"{what} by its colour (set task.station.{what}.colour, or the model's)"
                )
    cylinders = [inspector.GetShape(g) for g in tool_shapes if isinstance(inspector.GetShape(g), Cylinder)]
    if len(cylinders) == 1 and len(tool_shapes) == 1:
        cylinder = cylinders[0]
        for name, model, value in (
            ("rod_radius", cylinder.radius(), task.rod_radius),
            ("rod_length", cylinder.length(), task.rod_length),
        ):
            if abs(model - value) > SIZE_TOLERANCE:
                raise ScenarioError(
                    f"task.{name} is {value} m but the tool's cylinder is {model} m: set task.{name}: {model}"
                )
