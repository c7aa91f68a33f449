"""The robot cell as physics: contact between rod and pipe, gravity held by the arm's
controller, success judged from the plant, the refusal of an unseen start, the cell in few
looks, contact forces in Meshcat."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer

from conftest import home, scenario_path
from partial_servo.cell.arm_kinematics import ArmKinematics
from partial_servo.cell.crossing_points import ALIGNMENT, INSERTION
from partial_servo.cell.diagram import CONTACT_SAMPLE_STEPS
from partial_servo.cell.force_sensing import ContactMonitor
from partial_servo.cell.outcome import JAM_LOOKS, SETTLED, inserted_rows, insertion_geometry, jammed_rows, pipe_axis_W
from partial_servo.cell.station import build_station
from partial_servo.cell.systems import ArmMotion, gravity_torque
from partial_servo.cli import main
from partial_servo.maths.frames import R_WT, camera_pose_in_task_frame
from partial_servo.pipeline import build, run
from partial_servo.scenario import load_scenario, variant

SCENARIO = load_scenario(scenario_path("rod_insertion.yaml"))
TASK = SCENARIO.task
NOMINAL_ARM = home(SCENARIO)
# Gravity compensation holds the arm to this [rad] with no visual feedback (docs/ROBOT_CELL.md).
HOLD_TOLERANCE = 1e-4


class Plant:
    """The cell's station alone, its command inputs fixed directly (no camera loop, no
    controller): the arm's PD towards q_d with the gravity feed-forward, and the contact
    monitor on the station's truth.contact_results."""

    def __init__(self, scenario=SCENARIO):
        builder = DiagramBuilder()
        station_diagram, self.cell = build_station(scenario, home(scenario))
        self.station = builder.AddSystem(station_diagram)
        plant = self.plant = self.cell.plant
        bodies = self.cell.models.robot_bodies
        self.monitor = builder.AddSystem(
            ContactMonitor(
                [b.index() for b in bodies],
                [g for b in bodies for g in plant.GetCollisionGeometriesForBody(b)],
                CONTACT_SAMPLE_STEPS * scenario.task.plant.time_step,
                scenario.camera.period,
                0.0,
            )
        )
        builder.Connect(self.station.GetOutputPort("truth.contact_results"), self.monitor.get_input_port(0))
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.station_context = self.station.GetMyMutableContextFromRoot(self.context)
        self.kinematics = ArmKinematics(plant, self.cell.models, self.cell.params.p_WT)
        self.task = scenario.task
        self.axis_T = R_WT.T @ pipe_axis_W(self.task)

    def above_the_pipe(self, off_axis, height):
        """Arm joints with the rod on the pipe's axis direction, its end ``height`` [m] above
        the pipe's top along the axis and ``off_axis`` [m] from it (horizontally)."""
        side = np.cross(self.axis_T, [0.0, 0.0, 1.0])
        side /= np.linalg.norm(side)
        p = off_axis * side + height * self.axis_T
        target = np.array([*p, self.task.alpha_d, self.task.beta_d])
        result = self.kinematics.solve(NOMINAL_ARM, target, max_iterations=200)
        assert result.success
        return result.q

    def command(self, q_arm, feedforward=True):
        """The station's command inputs: the arm at rest at q_arm, with the gravity torque there
        (or none), the table at 0."""
        station, context, k = self.station, self.station_context, self.kinematics
        station.GetInputPort("arm.position").FixValue(context, q_arm)
        station.GetInputPort("arm.velocity").FixValue(context, np.zeros(q_arm.size))
        torque = gravity_torque(self.plant, k.context, k.position_indices, k.velocity_indices, q_arm)
        station.GetInputPort("arm.torque").FixValue(context, torque if feedforward else np.zeros(q_arm.size))
        station.GetInputPort("table.position").FixValue(context, [0.0])

    def start(self, q_arm, feedforward=True):
        self.plant.SetPositions(self.plant_context, self.cell.arm, q_arm)
        self.command(q_arm, feedforward)
        self.simulator.Initialize()

    def q_arm(self):
        return self.plant.GetPositions(self.plant_context, self.cell.arm)

    def depth(self):
        tip, axis = self.kinematics.tip_and_axis_W(self.q_arm())
        return insertion_geometry(self.task, tip, axis)[0]

    def force(self):
        """[largest in the current window, latest, largest of the run] [N]."""
        return self.monitor.get_output_port(0).Eval(self.monitor.GetMyContextFromRoot(self.context))

    def push(self, off_axis, depth, step=0.002, period=0.4):
        """Lower the rod along the pipe's axis from 10 mm above the top to ``depth``, ``step``
        per ``period``, ``off_axis`` from it; return the depths reached."""
        q = self.above_the_pipe(off_axis, 0.01)
        self.start(q)
        depths = []
        for k, _height in enumerate(np.arange(0.01 - step, -depth - 1e-9, -step), start=1):
            q = self.kinematics.solve(
                q,
                np.concatenate(
                    [self.kinematics.task(q)[:3] - step * self.axis_T, [self.task.alpha_d, self.task.beta_d]]
                ),
            ).q
            self.command(q)
            self.simulator.AdvanceTo(k * period)
            depths.append(self.depth())
        return np.array(depths)


def test_a_rod_sliding_down_the_bore_on_axis_makes_no_contact():
    plant = Plant()
    depths = plant.push(off_axis=0.0, depth=TASK.insertion_depth)
    assert depths[-1] == pytest.approx(TASK.insertion_depth, abs=2e-4)
    assert plant.force()[2] == 0.0


def test_a_rod_within_the_clearance_but_off_axis_enters_without_contact():
    plant = Plant()
    depths = plant.push(off_axis=0.0015, depth=TASK.insertion_depth)
    assert depths[-1] == pytest.approx(TASK.insertion_depth, abs=2e-4) and plant.force()[2] == 0.0


def test_a_rod_3_mm_off_axis_hits_the_rim_and_does_not_reach_the_depth():
    plant = Plant()
    depths = plant.push(off_axis=0.003, depth=TASK.insertion_depth)
    # Beyond the 2 mm clearance: the rim stops it at the top, pressed harder with each push.
    assert np.all(depths < 0.5e-3)
    assert plant.force()[1] > TASK.jam_force_n
    # Without contact geometry the rod would have gone through the wall to the commanded depth.


def test_gravity_compensation_holds_the_arm_still_without_visual_feedback():
    plant = Plant()
    q = plant.above_the_pipe(0.0, 0.05)
    # Released 5 mrad away from the commanded joints: it returns and holds there.
    plant.start(q + 0.005)
    plant.command(q)
    plant.simulator.AdvanceTo(2.0)
    assert np.max(np.abs(plant.q_arm() - q)) < HOLD_TOLERANCE
    # Gravity is on: without the feed-forward the same PD sags by centiradians.
    sagging = Plant()
    sagging.start(q, feedforward=False)
    sagging.simulator.AdvanceTo(2.0)
    assert np.max(np.abs(sagging.q_arm() - q)) > 100 * HOLD_TOLERANCE


def test_the_insertion_rule_on_constructed_logs():
    depth = np.array([-0.01, 0.01, 0.021, 0.021])
    # In the bore (within the clearance of the axis) at the depth: inserted; beside the pipe
    # at the same depth (its axis 22 mm from the pipe's): not.
    inside = inserted_rows(TASK, depth, np.array([0.0, 0.001, 0.0015, 0.002]))
    beside = inserted_rows(TASK, depth, np.full(4, 0.022))
    assert list(inside) == [False, False, True, True] and not np.any(beside)


def test_the_jam_rule_on_constructed_logs():
    n = 12
    stage = np.array([ALIGNMENT] * 4 + [INSERTION] * 8)
    depth = np.array([-0.05] * 4 + [-0.03, -0.01, 0.0, 0.0001, 0.0002, 0.0002, 0.0003, 0.0003])
    force = np.array([0.0] * 6 + [5.0] * 6)
    rows = jammed_rows(depth, force, stage, jam_force=2.0)
    # Pressed above 2 N on JAM_LOOKS moves in a row with less than 0.5 mm progress over them:
    # the rod stalls at row 6, so row 6 + JAM_LOOKS is the first jammed one.
    assert not np.any(rows[: 6 + JAM_LOOKS]) and np.all(rows[6 + JAM_LOOKS :])
    # Progressing (sliding along the wall) is not jammed, nor is pressing below the threshold.
    sliding = np.concatenate([depth[:6], 0.002 * np.arange(1, 7)])
    assert not np.any(jammed_rows(sliding, force, stage, 2.0))
    assert not np.any(jammed_rows(depth, 0.5 * force / 5.0 * 2.0, stage, 2.0))
    # No jam in the alignment stage, whatever the force.
    assert not np.any(jammed_rows(depth, force, np.full(n, ALIGNMENT), 2.0))


def test_the_default_insertion_is_judged_from_the_plant():
    record = run(SCENARIO, progress=False)
    s = record.summary
    assert s["inserted"] and not s["jammed"] and s["first_contact_step"] is None
    assert s["max_contact_force_n"] == 0.0 and s["max_axis_offset_mm"] < s["clearance_mm"]
    assert record.extra["depth"][record.steps] >= TASK.insertion_depth
    assert np.all(record.extra["depth"][: record.steps] < TASK.insertion_depth)


def test_a_rod_pushed_onto_the_rim_jams_and_is_not_inserted():
    # The paper's loop with one view only (a static camera, the switch on the first image): the
    # rod starts on the pipe's axis line but 4 mm off it along the camera's optical axis, which
    # that view cannot see. It is pushed onto the rim and the run stops jammed.
    _, p_TC = camera_pose_in_task_frame(0.0, SCENARIO.camera.r)
    towards_camera = p_TC / np.linalg.norm(p_TC)
    height = 0.05
    start = height * np.array([TASK.alpha_d, 1.0, TASK.beta_d]) + 0.004 * towards_camera
    blind = variant(
        SCENARIO,
        {
            "policy.name": "static",
            "task.alignment.px": 40.0,
            "task.alignment.slope": 0.2,
            "task.alignment.steps": 1,
            "task.alignment.span": 0.0,
            "task.p0": [*start, 0.0, 0.0],
        },
        warn=False,
    )
    record = run(blind, progress=False)
    s = record.summary
    assert s["jammed"] and not s["inserted"] and not record.converged
    assert s["first_contact_step"] is not None and s["max_contact_force_n"] > TASK.jam_force_n
    assert np.all(record.extra["contact_force_n"][: s["first_contact_step"]] == 0.0)
    assert record.step.size < blind.stop.max_steps  # the run stopped at the jam
    assert np.all(record.extra["depth"] < 0.001)


def test_a_start_the_camera_cannot_see_is_refused(capsys):
    code = main(["simulate", scenario_path("rod_insertion.yaml"), "--set", "task.p0=[0.03,0.2,-0.03,0.3,-0.25]"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("partial-servo: error: the start pose task.p0") and "not in the camera's view" in err[0]


def test_a_rod_passing_beside_the_pipe_is_not_inserted():
    # One static view, the start 22 mm off the pipe's axis along the optical axis: the rod goes
    # down beside the pipe to the depth. Not inserted; the run stops there.
    _, p_TC = camera_pose_in_task_frame(0.0, SCENARIO.camera.r)
    start = 0.05 * np.array([TASK.alpha_d, 1.0, TASK.beta_d]) + 0.022 * p_TC / np.linalg.norm(p_TC)
    blind = variant(
        SCENARIO,
        {
            "policy.name": "static",
            "task.alignment.px": 40.0,
            "task.alignment.slope": 0.2,
            "task.alignment.steps": 1,
            "task.alignment.span": 0.0,
            "task.p0": [*start, 0.0, 0.0],
        },
        warn=False,
    )
    record = run(blind, progress=False)
    s = record.summary
    assert not s["inserted"] and not record.converged and s["max_axis_offset_mm"] > 20.0
    assert record.extra["depth"][-1] >= TASK.insertion_depth


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["task.p0=[0.0085, -0.005, 0.0, 0.0, 0.0]"], "puts the arm inside another body"),
        (["task.plant.contact_model=hydroelastic"], "point-contact shapes only"),
        (["task.pipe_top_height=0.125"], "must clear the turntable's platter"),
        (["camera.period=0.3"], "camera.period must hold at least 20 plant steps"),  # 15 steps of 20 ms
        (["camera.period=0.25", "task.plant.time_step=0.002"], "camera.period must be at least 0.3 s"),
    ],
)
def test_cell_inputs_that_cannot_work_are_refused(overrides, message, capsys):
    code = main(["simulate", scenario_path("rod_insertion.yaml")] + sum((["--set", o] for o in overrides), []))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err


def test_periods_measured_settled_are_accepted():
    # Measured settled (docs/ROBOT_CELL.md, "The plant's step"): 0.3 s looks with 15 or 2 ms steps.
    for step in (0.015, 0.002):
        overrides = ["camera.period=0.3", f"task.plant.time_step={step}"]
        scenario = load_scenario(scenario_path("rod_insertion.yaml"), overrides)
        assert scenario.camera.period == 0.3


def image_after_move(time_step, move):
    """The cell's plant driven by ArmMotion (as in the loop: the move taken at half a plant
    step, the trajectory, the gravity feed-forward) for one look from a rest 5 cm above the
    pipe: (arm joints at the next image, their command, the rod's end there [m])."""
    scenario = variant(SCENARIO, {"task.plant.time_step": time_step}, warn=False)
    builder = DiagramBuilder()
    start = Plant(scenario)
    q0 = start.kinematics.solve(
        NOMINAL_ARM, np.array([0.0, 0.05, 0.0, TASK.alpha_d, TASK.beta_d]), max_iterations=200
    ).q
    station_diagram, cell = build_station(scenario, q0)
    station = builder.AddSystem(station_diagram)
    plant, period = cell.plant, scenario.camera.period
    kinematics = ArmKinematics(plant, cell.models, cell.params.p_WT)
    arm = builder.AddSystem(ArmMotion(kinematics, q0, period, 0.5 * time_step))
    split = builder.AddSystem(Demultiplexer([6, 6]))
    builder.Connect(arm.GetOutputPort("desired_state"), split.get_input_port())
    builder.Connect(split.get_output_port(0), station.GetInputPort("arm.position"))
    builder.Connect(split.get_output_port(1), station.GetInputPort("arm.velocity"))
    builder.Connect(arm.GetOutputPort("feedforward"), station.GetInputPort("arm.torque"))
    builder.Connect(station.GetOutputPort("arm.position_measured"), arm.GetInputPort("arm_position"))
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    plant_context, arm_context = plant.GetMyContextFromRoot(context), arm.GetMyContextFromRoot(context)
    station.GetInputPort("table.position").FixValue(station.GetMyContextFromRoot(context), [0.0])
    arm.GetInputPort("stage").FixValue(arm_context, [ALIGNMENT])
    arm.GetInputPort("move").FixValue(arm_context, move)
    simulator.AdvanceTo(0.5 * time_step + 1e-9)  # ArmMotion has taken the move
    arm.GetInputPort("move").FixValue(arm_context, np.zeros(5))
    simulator.AdvanceTo(period)
    q = plant.GetPositions(plant_context, cell.arm)
    return q, arm.GetOutputPort("target").Eval(arm_context)[:6], kinematics.tip_and_axis_W(q)[0]


def test_the_plant_step_follows_a_move_as_a_fine_step_does():
    # A 25 mm move with a slope change, at the scenario's plant step and at 0.5 ms: at the next
    # image both have settled to SETTLED, and the rod's end is where the fine step puts it to
    # within 0.5 mm (measured: 0.31 mm at 20 ms, 0.02 mm at 2 ms; the step's numerical damping
    # slows the arm's settling, docs/ROBOT_CELL.md).
    move = np.array([0.0, -0.025, 0.01, 0.05, -0.05])
    q, target, tip = image_after_move(TASK.plant.time_step, move)
    q_fine, target_fine, tip_fine = image_after_move(0.0005, move)
    np.testing.assert_allclose(target, target_fine, atol=1e-12)
    assert np.max(np.abs(q - target)) < SETTLED and np.max(np.abs(q_fine - target_fine)) < SETTLED
    assert 0.0 < np.linalg.norm(tip - tip_fine) < 0.0005


def test_the_images_are_taken_with_the_arm_and_the_table_settled():
    record = run(SCENARIO, progress=False)
    s = record.summary
    assert (
        s["unsettled_images"] == 0 and s["max_settling_error_rad"] < 1e-3 and s["max_table_settling_error_rad"] < 1e-3
    )


def test_the_cell_in_few_looks():
    scenario = load_scenario(scenario_path("rod_insertion_fewest_looks.yaml"))
    record = run(scenario, progress=False)
    s = record.summary
    assert s["inserted"] and not s["jammed"] and s["first_contact_step"] is None
    assert s["renders"] <= 15 and s["max_axis_offset_mm"] < s["clearance_mm"]
    law = record.extra["law"]
    assert law[0] == 0 and np.all(law[s["insertion_step"] :] == 2)  # the paper's law, the estimate, the pushes
    assert np.all(record.extra["confident"][1 : s["insertion_step"] + 1])


def test_meshcat_gets_drakes_contact_visualizer():
    from pydrake.multibody.meshcat import ContactVisualizer

    from partial_servo.report.meshcat import make_meshcat

    built = build(SCENARIO, meshcat=make_meshcat("localhost"))
    systems = built.systems["station"].GetSystems()  # the visualizers draw the station's plant
    assert any(isinstance(system, ContactVisualizer) for system in systems)
