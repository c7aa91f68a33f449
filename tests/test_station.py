"""The station and its controller (cell/station.py, cell/controller.py): the controller reads the
station's sensor ports only (the connection walk, and a test of it), the station's ports, any
arm, tool and part from the scenario's own files, and the one-line errors of a bad station."""

import math
import textwrap

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from conftest import build_station_alone, home, pose_cell, scenario_path
from partial_servo.cell.controller import LABEL_INPUT, SENSOR_INPUTS, build_controller
from partial_servo.cell.diagram import build_cell_diagram, connect_by_name, sensor_wiring, truth_fed
from partial_servo.cell.force_sensing import ToolContactWrench, contact_wrench
from partial_servo.cell.station import COMMAND_INPUTS, SENSOR_OUTPUTS, TRUTH_PREFIX, build_station
from partial_servo.cell.systems import gravity_torque
from partial_servo.cli import main
from partial_servo.pipeline import run
from partial_servo.scenario import ScenarioError, load_scenario, variant

CELL = scenario_path("rod_insertion.yaml")
CELL_7DOF = scenario_path("rod_insertion_7dof.yaml")
SCENARIO = load_scenario(CELL)


@pytest.fixture(scope="module")
def built():
    return build_cell_diagram(SCENARIO)


def test_the_controller_reads_only_the_stations_sensor_ports(built):
    station, controller = built.systems["station"], built.systems["controller"]
    wiring = sensor_wiring(built.diagram, station, controller)
    assert truth_fed(wiring) == []
    # Every input of the controller is fed, by the station, from the sensor port of its name.
    assert [name for name, _, _ in wiring] == sorted(
        controller.get_input_port(i).get_name() for i in range(controller.num_input_ports())
    )
    assert {(name, source, port) for name, source, port in wiring} == {
        (name, "station", name) for name in SENSOR_INPUTS
    }
    assert all(port in SENSOR_OUTPUTS for _, _, port in wiring)
    # And the station's commands come from the controller's outputs of their names.
    commands = {
        station.get_input_port(sink).get_name(): (source.get_name(), source.get_output_port(port).get_name())
        for (sink_system, sink), (source, port) in built.diagram.connection_map().items()
        if sink_system is station
    }
    assert commands == {name: ("controller", name) for name in COMMAND_INPUTS}


def test_the_label_measurement_is_the_one_allowed_truth_input():
    # camera.cell_image: label measures the renderer's label image (a simulation-only option):
    # the one controller input fed from a truth.* port, and named as the exception.
    built = build_cell_diagram(variant(SCENARIO, {"camera.cell_image": "label"}))
    wiring = sensor_wiring(built.diagram, built.systems["station"], built.systems["controller"])
    assert (LABEL_INPUT, "station", "truth.label_image") in wiring
    assert truth_fed(wiring) == []
    assert truth_fed(wiring, allowed=()) == [(LABEL_INPUT, "station", "truth.label_image")]


def test_the_connection_walk_fails_when_a_truth_port_is_wired_in():
    # A test of the test: the controller's wrist.wrench fed by the station's truth.contact_wrench
    # (the same size: a wiring mistake that would run) is caught by the walk.
    builder = DiagramBuilder()
    station_diagram, cell = build_station(SCENARIO, home(SCENARIO))
    controller_diagram, _ = build_controller(SCENARIO)
    station = builder.AddNamedSystem("station", station_diagram)
    controller = builder.AddNamedSystem("controller", controller_diagram)
    for name in SENSOR_INPUTS:
        source = "truth.contact_wrench" if name == "wrist.wrench" else name
        builder.Connect(station.GetOutputPort(source), controller.GetInputPort(name))
    connect_by_name(builder, controller, station)
    diagram = builder.Build()
    assert truth_fed(sensor_wiring(diagram, station, controller)) == [
        ("wrist.wrench", "station", "truth.contact_wrench")
    ]


def _reachable(system, depth=3):
    """The objects held by a system's attributes, and by theirs, to ``depth`` levels."""
    seen, frontier = [], [system]
    for _ in range(depth):
        nxt = []
        for item in frontier:
            values = vars(item).values() if hasattr(item, "__dict__") else []
            if isinstance(item, (list, tuple)):
                values = item
            if isinstance(item, dict):
                values = item.values()
            for value in values:
                if not any(value is other for other in seen):
                    seen.append(value)
                    nxt.append(value)
        frontier = nxt
    return seen


def test_the_controller_shares_no_object_with_the_station(built):
    # It could run in another process: its systems hold their own model of the robot (its own
    # plant), never the station's plant, scene graphs or sensor.
    cell, controller = built.cell, built.extras["controller"]
    station_objects = [cell.plant, cell.scene_graph, cell.render_plant, cell.render_scene_graph, cell.sensor]
    assert controller.plant is not cell.plant and controller.kinematics.plant is controller.plant
    for name, system in controller.systems.items():
        assert isinstance(system, LeafSystem)
        for value in _reachable(system):
            assert not any(value is other for other in station_objects), name


def test_the_stations_ports_are_what_a_real_cell_gives():
    cell, diagram, context, kinematics, params = build_station_alone(SCENARIO)
    inputs = {diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())}
    outputs = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert inputs == set(COMMAND_INPUTS)
    assert {name for name in outputs if not name.startswith(TRUTH_PREFIX)} == set(SENSOR_OUTPUTS) - {
        "camera.depth_image"
    }
    assert {name for name in outputs if name.startswith(TRUTH_PREFIX)} == {
        "truth.plant_state",
        "truth.contact_results",
        "truth.label_image",
        "truth.body_poses",
        "truth.contact_wrench",
    }
    q = home(SCENARIO) + np.array([0.1, -0.05, 0.02, 0.3, -0.1, 0.7])
    plant_context = pose_cell(cell, context, q, 0.8)
    velocities = np.linspace(-0.2, 0.3, 6)
    v = cell.plant.GetVelocities(plant_context)
    v[[joint.velocity_start() for joint in cell.models.joints]] = velocities
    cell.plant.SetVelocities(plant_context, v)
    np.testing.assert_array_equal(diagram.GetOutputPort("arm.position_measured").Eval(context), q)
    np.testing.assert_array_equal(diagram.GetOutputPort("arm.velocity_estimated").Eval(context), velocities)
    np.testing.assert_array_equal(diagram.GetOutputPort("table.position_measured").Eval(context), [0.8])
    image = diagram.GetOutputPort("camera.rgb_image").Eval(context)
    assert (image.width(), image.height()) == (SCENARIO.task.width, SCENARIO.task.height)


def test_the_depth_image_is_exported_where_the_camera_config_asks_for_it():
    scenario = variant(
        SCENARIO,
        {"task.station.camera": {"width": 640, "height": 480, "depth": True, "focal": {"x": 500.0, "y": 500.0}}},
    )
    diagram, cell = build_station(scenario, home(scenario))
    context = diagram.CreateDefaultContext()
    depth = np.array(diagram.GetOutputPort("camera.depth_image").Eval(context).data)
    # The pipe's top is at the image's centre, camera.r in front of the camera: 30 rows below it
    # the pipe's outer wall faces the camera about outer_radius nearer.
    cx, cy = cell.params.center
    assert depth[int(cy) + 30, int(cx), 0] == pytest.approx(SCENARIO.camera.r - SCENARIO.task.outer_radius, abs=3e-3)


def test_the_controllers_wrench_is_the_truth_from_the_wrist_reading_and_the_joints():
    # ToolContactWrench (the controller's: its own model, the measured joints) against the
    # station's truth.contact_wrench (the plant's body poses), for readings that are not the
    # tool's weight, at a pose of the arm.
    cell, diagram, context, _, _ = build_station_alone(SCENARIO)
    _, controller = build_controller(SCENARIO)
    wrench = ToolContactWrench(controller.kinematics)
    wrench_context = wrench.CreateDefaultContext()
    q = home(SCENARIO) + np.array([0.2, 0.1, -0.1, 0.4, 0.3, -1.2])
    pose_cell(cell, context, q, 0.0)
    rng = np.random.default_rng(3)
    for _ in range(3):
        reading = rng.normal(size=6)
        wrench.GetInputPort("wrench").FixValue(wrench_context, reading)
        wrench.GetInputPort("arm_position").FixValue(wrench_context, q)
        sensor = diagram.GetSubsystemByName("wrist_sensor")
        X_WS = cell.models.weld.frame_on_child().CalcPoseInWorld(cell.plant.GetMyContextFromRoot(context))
        expected = contact_wrench(reading, X_WS.rotation().matrix(), sensor.mass, sensor.com_S, sensor.tip_S)
        np.testing.assert_allclose(wrench.GetOutputPort("contact_wrench").Eval(wrench_context), expected, atol=1e-12)
    # Held at rest out of contact, the tool's weight is all the wrist reads: no contact wrench.
    k = controller.kinematics
    diagram.GetInputPort("arm.position").FixValue(context, q)
    diagram.GetInputPort("arm.velocity").FixValue(context, np.zeros(6))
    diagram.GetInputPort("arm.torque").FixValue(
        context, gravity_torque(k.plant, k.context, k.position_indices, k.velocity_indices, q)
    )
    diagram.GetInputPort("table.position").FixValue(context, [0.0])
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(0.4)
    np.testing.assert_allclose(diagram.GetOutputPort("truth.contact_wrench").Eval(context), np.zeros(6), atol=1e-6)


# A user's own cell, written by the test alone: a renamed copy of the 7-joint arm, a peg and a
# part with a bore, in a folder of its own with its own package map; nothing of the package's
# models but the turntable.
PART_SDF = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="socket">
    <link name="socket">
      <inertial><mass>1.0</mass></inertial>
{pieces}
    </link>
    <frame name="mouth" attached_to="socket"><pose>0 0 0 0 0 0</pose></frame>
  </model>
</sdf>
"""
PIECE = """      <visual name="wall_{k}"><pose>{x} {y} {z} 0 0 {angle}</pose>
        <geometry><box><size>{size}</size></box></geometry>
        <material><diffuse>0.15 0.45 0.85 1</diffuse></material></visual>
      <collision name="wall_{k}"><pose>{x} {y} {z} 0 0 {angle}</pose>
        <geometry><box><size>{size}</size></box></geometry></collision>"""


def own_cell(folder, bore=0.007, outer=0.010, length=0.12, pieces=16):
    """Write a user's cell into ``folder``: my_cell/{package.xml, my_arm.urdf, peg.urdf,
    socket.sdf} and my_cell.yaml (a scenario naming them); returns the scenario's path."""
    models = folder / "my_cell"
    models.mkdir()
    arm = scenario_path("..") + "/models/arm7.urdf"
    text = open(arm, encoding="utf-8").read().replace('name="arm7"', 'name="my_arm"')
    for i in range(1, 8):
        text = text.replace(f'"link{i}"', f'"segment{i}"').replace(f'"joint{i}"', f'"axis{i}"')
    (models / "my_arm.urdf").write_text(text)
    rod = open(scenario_path("..") + "/models/rod.urdf", encoding="utf-8").read()
    (models / "peg.urdf").write_text(rod.replace('name="rod"', 'name="peg"'))
    width = 2 * math.pi * outer / pieces * 1.05
    walls = []
    for k in range(pieces):
        angle = 2 * math.pi * k / pieces
        mid = 0.5 * (bore + outer)
        walls.append(
            PIECE.format(
                k=k,
                x=mid * math.cos(angle),
                y=mid * math.sin(angle),
                z=-0.5 * length,
                angle=angle,
                size=f"{outer - bore} {width} {length}",
            )
        )
    (models / "socket.sdf").write_text(PART_SDF.format(pieces="\n".join(walls)))
    (models / "package.xml").write_text(
        '<?xml version="1.0"?><package format="2"><name>my_cell</name><version>0.0.1</version>'
        "<description>a test's own cell</description><maintainer email='a@b.c'>me</maintainer>"
        "<license>BSD</license></package>"
    )
    base = open(CELL_7DOF, encoding="utf-8").read()
    station = textwrap.dedent(
        """\
          station:
            package_map: {my_cell: my_cell}
            directives:
            - add_model: {name: my_arm, file: package://my_cell/my_arm.urdf}
            - add_weld: {parent: arm_base, child: my_arm::base, X_PC: {translation: [0.0, 0.0, 0.35]}}
            - add_frame:
                name: my_arm::flange
                X_PF:
                  base_frame: my_arm::segment7
                  translation: [0.0, 0.0, 0.045]
                  rotation: !Rpy {deg: [0.0, -90.0, 0.0]}
            - add_model: {name: peg, file: package://my_cell/peg.urdf}
            - add_weld: {parent: my_arm::flange, child: peg::peg}
            - add_frame: {name: peg::tip, X_PF: {base_frame: peg::peg, translation: [0.13, 0.0, 0.0]}}
            - add_model: {name: socket, file: package://my_cell/socket.sdf}
            - add_weld: {parent: goal, child: socket::mouth}
            - add_model: {name: turntable, file: package://partial_servo_models/turntable.urdf}
            - add_weld: {parent: table_axis, child: turntable::table_base}
            arm: {model: my_arm, joints: [], gains: [], home: [0.06, 0.86, 0.0, 1.72, 0.0, 0.56, 0.0]}
            tool: {flange: my_arm::flange, body: peg::peg, tip: peg::tip, axis: [1, 0, 0], colour: [0.85, 0.1, 0.1]}
            part: {generate: false, mouth: socket::mouth, colour: [0.15, 0.45, 0.85]}
            table: {joint: turntable::table_joint, mount: turntable::platter, gains: {p: 400.0, d: 15.0}}
        """
    )
    start, end = base.index("  station:"), base.index("  visualization:")
    path = folder / "my_cell.yaml"
    path.write_text(base[:start] + textwrap.indent(station, "  ") + base[end:])
    return str(path)


def test_a_cell_of_the_users_own_files_inserts(tmp_path):
    scenario = load_scenario(own_cell(tmp_path), ["stop.max_steps=80"])
    assert scenario.task.station.package_map == {"my_cell": str(tmp_path / "my_cell")}
    record = run(scenario, progress=False)
    cell = record.built.cell
    assert [joint.name() for joint in cell.models.joints] == [f"axis{i}" for i in range(1, 8)]
    assert cell.rod_body.scoped_name().get_full() == "peg::peg"
    assert cell.pipe_body.scoped_name().get_full() == "socket::socket"
    s = record.summary
    assert s["inserted"] and s["ik_failures"] == 0 and s["max_axis_offset_mm"] < s["clearance_mm"]


def scenario_with(tmp_path, old, new, source=CELL_7DOF):
    text = open(source, encoding="utf-8").read()
    assert old in text
    path = tmp_path / "cell.yaml"
    path.write_text(text.replace(old, new))
    return str(path)


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("arm7.urdf}", "arm8.urdf}", "task.station.directives: URI 'package://partial_servo_models/arm8.urdf'"),
        (
            "child: rod::rod}",
            "child: pin::rod}",
            "task.station.directives: GetModelInstanceByName(): There is no model instance named 'pin'",
        ),
        (
            "tip: rod::tip",
            "tip: rod::end",
            "task.station.tool.tip names the frame 'rod::end', which the cell's models lack",
        ),
        (
            "mount: turntable::platter",
            "mount: turntable::plate",
            "task.station.table.mount names the frame 'turntable::plate'",
        ),
        ("joint: turntable::table_joint", "joint: turntable::axle", "task.station.table.joint: the cell has no joint"),
        ("flange: arm7::tool_flange", "flange: arm7::link5", "must be welded to the flange's body 'arm7::link5'"),
        ("package_map: {}", "package_map: {mine: no_such_folder}", "task.station.package_map.mine: the folder"),
        ("model: arm7\n", "model: arm9\n", "task.station.arm.model: the cell has no model instance 'arm9'"),
        (
            "    - add_weld: {parent: arm_base, child: pedestal::pedestal}\n",
            "",
            "the joint 'pedestal::pedestal' (quaternion_floating) moves the tool but is not one of",
        ),
        (
            "    - add_model: {name: rod, file: package://partial_servo_models/rod.urdf}\n",
            "    - add_model: {name: rod, file: package://partial_servo_models/rod.urdf}\n"
            "    - add_model: {name: pipe, file: package://partial_servo_models/pedestal.urdf}\n",
            "a model is named 'pipe', the name of the pipe the station builds",
        ),
        (
            "joints: [joint1, joint2,",
            "joints: [joint1, joint1, joint2,",
            "task.station.arm.joints lists ['joint1'] more than once",
        ),
        (
            "home: [0.06, 0.86, 0.0, 1.72, 0.0, 0.56, 0.0]",
            "home: [0.06, 0.86, 0.0]",
            "the joints, gains and home configuration must have one entry per joint; got 7 joints, 7 gains, 3 home",
        ),
    ],
)
def test_a_bad_station_is_one_line_and_exit_2(tmp_path, capsys, old, new, message):
    path = scenario_with(tmp_path, old, new)
    assert main(["simulate", path, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("partial-servo: error:"), err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["task.p0=[0.03, 0.2, -0.03, 0.3, -0.25]"], "not in the camera's view"),
        (
            ["task.station.arm.joints=[]", "task.station.arm.gains=[]", "task.station.arm.home=[0, 0]"],
            "task.station.arm.home has 2 entries but the arm 'arm7' has 7 joints",
        ),
        (["task.station.camera={width: 800, height: 480}"], "task.station.camera is 800 x 480 px"),
        (["task.station.camera={width: 640, height: 480, focal: !FocalLength {x: 600, y: 600}}"], "set camera.f: 600"),
        (["task.station.camera={width: 640, height: 480, focal: !FocalLength {x: 500}, fps: 30}"], "fps is not used"),
        (["task.station.tool.colour=[0.9, 0.1]"], "task.station.tool.colour must have 3 entries"),
        (["task.station.directives=[]"], "task.station.directives is empty"),
        (["task.station.tool.colour=[0.8, 0.3, 0.1]"], "the colour measurement finds the tool by its colour"),
        (["task.rod_radius=0.004"], "task.rod_radius is 0.004 m but the tool's cylinder is 0.005 m"),
        (
            ["task.station.part.generate=false", "task.station.part.mouth=turntable::platter"],
            "task.station.part.mouth 'turntable::platter' stands 300.00 mm",
        ),
    ],
)
def test_bad_station_overrides_are_one_line(overrides, message, capsys, tmp_path):
    argv = ["simulate", CELL_7DOF, "--out", str(tmp_path / "out")] + sum((["--set", o] for o in overrides), [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def test_the_tool_tilt_needs_the_tools_weld_among_the_directives(tmp_path):
    # The tilt turns the add_weld directive whose child is the tool's body; a weld inside a model
    # file cannot be turned: refused by name.
    path = scenario_with(tmp_path, "child: rod::rod}", "child: rod::rod, X_PC: {translation: [0, 0, 0]}}")
    scenario = load_scenario(path, ["task.tool_tilt=0.4"])
    from partial_servo.cell.cell_models import cell_directives

    (weld,) = [
        d.add_weld for d in cell_directives(scenario) if d.add_weld is not None and d.add_weld.child == "rod::rod"
    ]
    R = weld.X_PC.GetDeterministicValue().rotation().matrix()
    np.testing.assert_allclose(R[:, 0], [math.cos(0.4), math.sin(0.4), 0.0], atol=1e-12)
    other = load_scenario(path, ["task.tool_tilt=0.4", "task.station.tool.body=turntable::platter"])
    with pytest.raises(ScenarioError, match="needs one add_weld whose child is the tool's body"):
        cell_directives(other)


STRETCHED = {"width": 640, "height": 480, "focal": {"x": 500.0, "y": 560.0}, "center_x": 331.0, "center_y": 228.5}


def test_a_camera_of_its_own_intrinsics_measures_what_a_square_centred_one_does():
    # Non-square pixels (fy = 1.12 fx) and an off-centre principal point: the measurement reads
    # the image in the columns' pixels about the principal point (iy and the slope scaled by
    # fx / fy), so that E is the square, centred camera's.
    from partial_servo.cell.colour_image import measure_colour
    from partial_servo.cell.crossing_points import ALIGNMENT

    scenarios = (SCENARIO, variant(SCENARIO, {"task.station.camera": STRETCHED}))
    _, controller = build_controller(SCENARIO)
    kinematics = controller.kinematics
    q = kinematics.solve(
        home(SCENARIO), SCENARIO.task.goal_pose() + np.array([0.01, 0.06, 0.005, 0.1, -0.05]), max_iterations=200
    ).q
    errors = []
    for scenario in scenarios:
        diagram, cell = build_station(scenario, q)
        context = diagram.CreateDefaultContext()
        pose_cell(cell, context, q, -0.4636)
        image = np.array(diagram.GetOutputPort("camera.rgb_image").Eval(context).data)
        station = scenario.task.station
        p = cell.params
        m = measure_colour(
            image, station.tool.colour, station.part.colour, ALIGNMENT, p.center, p.f, 20, 10, 80.0, p.aspect
        )
        assert m.valid
        errors.append(m.E)
    assert cell.params.aspect == pytest.approx(500.0 / 560.0) and cell.params.center == (331.0, 228.5)
    np.testing.assert_allclose(errors[1][:2], errors[0][:2], atol=1.5)
    assert errors[1][2] == pytest.approx(errors[0][2], abs=0.01)


def test_the_stretched_camera_cell_inserts():
    record = run(variant(SCENARIO, {"task.station.camera": STRETCHED}), progress=False)
    assert record.summary["inserted"] and record.summary["max_axis_offset_mm"] < record.summary["clearance_mm"]


def test_a_station_block_in_a_file_inherits_nothing_of_the_shipped_cell(tmp_path):
    # A user's station block replaces the shipped one whole: a key it leaves out is refused as
    # unset, not taken from arm6's (whose joint names a user's arm may well share).
    text = open(CELL_7DOF, encoding="utf-8").read()
    start, end = text.index("    tool:\n"), text.index("    part:\n")
    path = tmp_path / "partial.yaml"
    path.write_text(text[:start] + text[end:])
    with pytest.raises(ScenarioError, match="task.station.tool.flange must name a frame of the cell"):
        load_scenario(str(path))
    # While --set changes one key of the station a file has (the shipped cell's here).
    assert (
        load_scenario(CELL, ["task.station.arm.home=[0.1, -0.4, 0.5, 0.0, 1.9, 0.0]"]).task.station.tool.body
        == "rod::rod"
    )


def test_the_commands_reach_the_joints_in_any_listed_order():
    # arm.joints listed in another order than the model's actuators: the station's driver puts
    # each command on its own joint (the plant's desired state and actuation are in the
    # actuators' order) and arm.position_measured answers in the listed order.
    order = [3, 1, 2, 6, 4, 5]
    shipped = SCENARIO.task.station.arm
    scenario = variant(
        SCENARIO,
        {
            "task.station.arm.joints": [f"joint{i}" for i in order],
            "task.station.arm.gains": [{"p": shipped.gains[i - 1].p, "d": shipped.gains[i - 1].d} for i in order],
            "task.station.arm.home": [shipped.home[i - 1] for i in order],
        },
    )
    diagram, cell = build_station(scenario, np.array(scenario.task.station.arm.home))
    context = diagram.CreateDefaultContext()
    command = np.arange(1.0, 7.0)  # joint{order[k]} gets k + 1
    diagram.GetInputPort("arm.position").FixValue(context, command)
    diagram.GetInputPort("arm.velocity").FixValue(context, 10 * command)
    diagram.GetInputPort("arm.torque").FixValue(context, 100 * command)
    diagram.GetInputPort("table.position").FixValue(context, [0.0])
    plant_context = cell.plant.GetMyContextFromRoot(context)
    desired = cell.plant.get_desired_state_input_port(cell.arm).Eval(plant_context)
    by_joint = {f"joint{i}": k + 1.0 for k, i in enumerate(order)}
    expected = np.array([by_joint[f"joint{i}"] for i in range(1, 7)])  # the actuators' order: a1..a6
    np.testing.assert_array_equal(desired, np.concatenate([expected, 10 * expected]))
    actuation = cell.plant.get_actuation_input_port().Eval(plant_context)
    np.testing.assert_array_equal(actuation, np.concatenate([100 * expected, [0.0]]))
    np.testing.assert_array_equal(
        diagram.GetOutputPort("arm.position_measured").Eval(context), scenario.task.station.arm.home
    )
    # The gains went to their joints too.
    for i in order:
        actuator = cell.plant.GetJointActuatorByName(f"a{i}")
        assert actuator.get_controller_gains().p == shipped.gains[i - 1].p


def test_a_campaigns_trials_find_the_users_models_from_the_scenarios_folder(tmp_path, monkeypatch):
    # A campaign ships its base scenario's text to the workers with the folder its relative
    # paths start from (campaign.trial.ScenarioSource): a worker whose working folder is
    # elsewhere still finds package_map's models.
    from partial_servo.campaign.spec import load_campaign
    from partial_servo.campaign.trial import _base_scenario

    own_cell(tmp_path)
    (tmp_path / "campaign.yaml").write_text(
        "scenario: my_cell.yaml\ntrials: 2\nseed: 1\ndistributions:\n"
        "  camera.theta0: !Uniform {low: -0.2, high: 0.2}\nvariants:\n  only: {}\n"
    )
    campaign = load_campaign(str(tmp_path / "campaign.yaml"))
    monkeypatch.chdir(tmp_path.parent)
    scenario = _base_scenario(campaign.scenario_source)
    assert scenario.task.station.package_map == {"my_cell": str(tmp_path / "my_cell")}
