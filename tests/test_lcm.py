"""The LCM seam (cell/lcm_interface.py, cell/lockstep.py, cell/recording.py, cell/replay.py): the
station and the controller as two Diagrams over memq:// give the one Diagram's run; a recorded
run replays to its recorded commands, from an LCM log and from a ROS 2 bag alike; a dropped, a
late image and a silent arm channel are handled safely; a recording or a bus that does not fit
is one line, exit 2. Only memq:// and files: nothing here sends to a multicast group."""

import copy
import logging
import os
import re

import numpy as np
import pytest
from drake import lcmt_iiwa_status, lcmt_image_array

from conftest import ROOT, scenario_path
from partial_servo.cell.diagram import build_cell_diagram
from partial_servo.cell.lcm_interface import (
    ARM_COMMAND,
    ARM_STATUS,
    CAMERA,
    COMMAND_CHANNELS,
    SENSOR_CHANNELS,
    TABLE_COMMAND,
    InterfaceError,
    channel_table,
)
from partial_servo.cell.recording import (
    joint_names,
    read_lcm_log,
    read_ros2_bag,
    shift_times,
    write_lcm_log,
    write_ros2_bag,
)
from partial_servo.cell.replay import render_labels, replay
from partial_servo.cli import main
from partial_servo.pipeline import run, run_over_lcm
from partial_servo.report.replay_outputs import write_replay
from partial_servo.scenario import ScenarioError, load_scenario

CELLS = ["rod_insertion.yaml", "rod_insertion_fewest_looks.yaml", "rod_insertion_tight.yaml"]
FEWEST = scenario_path("rod_insertion_fewest_looks.yaml")


def outcome(record):
    s = record.summary
    return record.steps, s["insertion_step"], s["max_axis_offset_mm"], s["insertion_depth_mm"]


@pytest.mark.parametrize("name", CELLS)
def test_two_diagrams_over_lcm_give_the_one_diagrams_run(name):
    one = run(load_scenario(scenario_path(name)))
    two = run(load_scenario(scenario_path(name), ["cell.interface=lcm"]))
    assert two.built.extras["lcm_cell"].lcm is not None  # it did run over LCM
    assert outcome(one) == outcome(two)  # looks, insertion step, axis offset, depth: bit for bit
    for key in ("q_arm", "depth", "axis_offset"):
        assert np.array_equal(one.extra[key], two.extra[key]), key
    assert np.array_equal(one.image_error, two.image_error)
    assert one.summary["inserted"] and two.summary["inserted"]


def test_the_label_measurement_over_lcm_matches_too():
    # The label image is read in Python (Drake's decoder copies half a label16i image's rows).
    overrides = ["camera.cell_image=label", "stop.max_steps=4"]
    one = run(load_scenario(FEWEST, overrides), stop_at_convergence=False)
    two = run(load_scenario(FEWEST, overrides + ["cell.interface=lcm"]), stop_at_convergence=False)
    assert np.all(one.valid) and np.array_equal(one.image_error, two.image_error)
    assert np.array_equal(one.extra["q_arm"], two.extra["q_arm"])


def test_the_controller_knows_the_stations_render_labels():
    built = build_cell_diagram(load_scenario(FEWEST))
    assert render_labels(load_scenario(FEWEST)) == (built.cell.rod_label(), built.cell.pipe_label())


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A recorded run of the fewest-looks cell: (scenario, record, events, log path, bag path)."""
    scenario = load_scenario(FEWEST, ["cell.interface=lcm"])
    events = []
    record = run_over_lcm(scenario, lcm_events=events)
    folder = tmp_path_factory.mktemp("recorded")
    log, bag = folder / "run.lcmlog", folder / "run_bag"
    write_lcm_log(log, events)
    write_ros2_bag(bag, events, scenario, joint_names(record.built.cell.models))
    return scenario, record, events, log, bag


def test_every_channel_is_recorded_in_the_log(recorded):
    scenario, record, events, log, _ = recorded
    channels = {channel for _, channel, _ in read_lcm_log(log)}
    assert channels == set(SENSOR_CHANNELS) | set(COMMAND_CHANNELS)
    assert read_lcm_log(log) == events
    images = [e for e in events if e[1] == CAMERA]
    assert len(images) == record.summary["renders"] + 1  # the start's, and one per look taken
    assert {row.name for row in channel_table(scenario)} == channels


def test_a_replay_reproduces_the_recorded_commands_from_the_log_and_the_bag(recorded, tmp_path):
    scenario, _, events, log, bag = recorded
    from_log = replay(scenario, read_lcm_log(log))
    from_bag = replay(scenario, read_ros2_bag(bag, scenario, joint_names(recorded[1].built.cell.models)))
    assert from_log.compared() > 100 and from_bag.compared() == from_log.compared()
    assert from_log.max_difference() <= 1e-9 and from_bag.max_difference() <= 1e-9
    for name in from_log.replayed:
        assert np.array_equal(from_log.replayed[name], from_bag.replayed[name])
    summary = write_replay(from_log, tmp_path, scenario)
    assert {"replay.csv", "replay.png", "replay.json"} <= set(os.listdir(tmp_path))
    assert summary["commands_compared"] == from_log.compared() and summary["max_abs_difference"] <= 1e-9
    header = (tmp_path / "replay.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t" and "recorded_table_position" in header and "estimate_0" in header
    assert any(column.startswith("covariance_") for column in header)


def _events_without(events, keep):
    return [event for event in events if keep(event)]


def _look_row(result, t):
    return int(np.argmin(np.abs(result.t - t))) + 1  # the signals after the look's update at t


def test_a_dropped_image_makes_that_look_measure_nothing(recorded, caplog):
    scenario, _, events, _, _ = recorded
    look = 2 * scenario.camera.period
    stamp = int(round((look + 0.5 * scenario.task.plant.time_step) * 1e6))
    dropped = _events_without(events, lambda e: not (e[1] == CAMERA and e[0] == stamp))
    assert len(dropped) == len(events) - 1
    with caplog.at_level(logging.WARNING):
        result = replay(scenario, dropped)
    row = _look_row(result, look)
    assert result.signals["valid"][row][0] == 0.0 and result.signals["valid"][row - 21][0] == 1.0
    assert "stale or missing" in caplog.text and "hold their last command" not in caplog.text
    assert all(np.all(np.isfinite(values)) for values in result.replayed.values())
    # The run went on: the arm moved after that look.
    later = result.t > look + 2 * scenario.camera.period
    assert np.ptp(result.replayed["arm_position"][later], axis=0).max() > 1e-6


def test_images_lost_for_longer_than_the_cameras_timeout_hold_the_arm(recorded, caplog):
    scenario, _, events, _, _ = recorded
    lost = (0.9e6, 2.0e6)  # the images of 1.2 and 1.6 s are lost; those of 2.0 and 2.4 s come again
    kept = _events_without(events, lambda e: not (e[1] == CAMERA and lost[0] < e[0] <= lost[1]))
    with caplog.at_level(logging.WARNING):
        result = replay(scenario, kept)
    assert "PARTIAL_SERVO_CAMERA is silent" in caplog.text
    held = result.t > 0.801 + scenario.cell.camera_silence(scenario.camera.period) + 0.01
    assert result.t[held][-1] > lost[1] * 1e-6 + 0.3  # held on past the images' return
    q = result.replayed["arm_position"]
    assert np.all(q[held] == q[held][0]) and np.all(result.replayed["arm_velocity"][held] == 0.0)
    # Not held, the same images would have moved the arm after they came back.
    back = result.t > lost[1] * 1e-6 + 0.1
    assert np.ptp(replay(scenario, events).replayed["arm_position"][back], axis=0).max() > 1e-6


def test_a_late_image_is_not_taken_for_the_current_look(recorded, caplog):
    scenario, _, events, _, _ = recorded
    look = 2 * scenario.camera.period
    stamp = int(round((look + 0.5 * scenario.task.plant.time_step) * 1e6))
    late = []
    for event in events:
        if event[1] == CAMERA and event[0] == stamp:
            message = lcmt_image_array.decode(event[2])
            message.header.utime -= 300_000  # captured 0.3 s before the look: an old image
            event = (event[0], event[1], message.encode())
        late.append(event)
    with caplog.at_level(logging.WARNING):
        result = replay(scenario, late)
    assert result.signals["valid"][_look_row(result, look)][0] == 0.0
    assert re.search(r"captured at t = 0\.501 s", caplog.text)  # its utime, 0.3 s before the look's image
    assert "hold their last command" not in caplog.text  # one late image: that look only


def test_a_silent_arm_channel_holds_the_last_command(recorded, caplog):
    scenario, _, events, _, _ = recorded
    silent_after = 1.0
    silent = _events_without(events, lambda e: not (e[1] == ARM_STATUS and e[0] > silent_after * 1e6))
    with caplog.at_level(logging.WARNING):
        result = replay(scenario, silent)
    timeout = scenario.cell.sensor_timeout
    assert "PARTIAL_SERVO_ARM_STATUS is silent" in caplog.text and "hold their last command" in caplog.text
    held = result.t > silent_after + timeout + 2 * scenario.task.plant.time_step
    assert held.sum() > 50  # the replay went on to the recording's end: no hang
    q = result.replayed["arm_position"]
    assert np.all(q[held] == q[held][0]) and np.all(result.replayed["arm_velocity"][held] == 0.0)
    assert np.all(result.replayed["table_position"][held] == result.replayed["table_position"][held][0])
    before = np.flatnonzero(~held)[-1]
    assert np.array_equal(q[held][0], q[before]) or np.array_equal(q[held][0], q[before - 1])
    assert all(np.all(np.isfinite(values)) for values in result.replayed.values())


def test_a_recording_of_another_cell_is_refused(recorded):
    _, _, events, _, _ = recorded
    with pytest.raises(InterfaceError, match="carries 6 joints, but the scenario's arm has 7"):
        replay(load_scenario(scenario_path("rod_insertion_7dof.yaml")), events)
    with pytest.raises(InterfaceError, match="not a recording of this cell: no PARTIAL_SERVO_WRIST"):
        replay(recorded[0], [e for e in events if e[1] != "PARTIAL_SERVO_WRIST"])
    smaller = load_scenario(FEWEST, ["task.width=320", "task.height=240"])
    with pytest.raises(InterfaceError, match="an image of 640x480 px, but the scenario's camera is 320x240"):
        replay(smaller, events)


def test_a_truncated_or_foreign_log_is_one_line(recorded, tmp_path, capsys):
    _, _, _, log, _ = recorded
    data = log.read_bytes()
    truncated = tmp_path / "truncated.lcmlog"
    truncated.write_bytes(data[: len(data) // 3])
    with pytest.raises(InterfaceError, match="truncated or damaged after"):
        read_lcm_log(truncated)
    assert main(["replay", FEWEST, str(truncated), "--out", str(tmp_path / "r")]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("partial-servo: error:") and "truncated" in error[0]
    assert main(["replay", FEWEST, FEWEST, "--out", str(tmp_path / "r")]) == 2
    assert "not an LCM log" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_a_bag_without_the_topics_is_one_line(recorded, tmp_path, capsys):
    _, _, _, _, bag = recorded
    code = main(["replay", FEWEST, str(bag), "--topic", "image=/elsewhere", "--out", str(tmp_path / "r")])
    assert code == 2
    assert "the bag has no topic /elsewhere" in capsys.readouterr().err


@pytest.mark.parametrize("url", ["nonsense", "file:///tmp/x.lcmlog", "tcp://host"])
def test_a_malformed_url_is_one_line(url, capsys, tmp_path):
    assert main(["simulate", FEWEST, "--lcm", url]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "cell.lcm_url" in error[0]
    with pytest.raises(ScenarioError, match="cell does not apply to a RodTask"):
        load_scenario(scenario_path("rod_3d.yaml"), ["cell.interface=lcm"])


def test_simulate_records_a_log_and_a_bag_that_replay_reads(tmp_path, capsys):
    log, bag, out = tmp_path / "run.lcmlog", tmp_path / "bag", tmp_path / "replay"
    assert main(["-q", "simulate", FEWEST, "--lcm-log", str(log), "--ros2-bag", str(bag)]) == 0
    assert log.is_file() and (bag / "metadata.yaml").is_file()
    assert main(["-q", "replay", FEWEST, str(log), "--out", str(out)]) == 0
    import json

    summary = json.loads((out / "replay.json").read_text())
    assert summary["max_abs_difference"] <= 1e-9 and summary["commands_compared"] > 100
    # A folder that is not a bag is not replaced.
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "mine.txt").write_text("keep")
    assert main(["-q", "simulate", FEWEST, "--ros2-bag", str(tmp_path / "notes")]) == 2
    assert (tmp_path / "notes" / "mine.txt").read_text() == "keep"


@pytest.mark.parametrize("command", ["station", "controller"])
def test_a_side_alone_stops_with_one_line_when_nobody_talks(command, capsys):
    # memq:// in this process: nobody else is on the bus.
    assert main(["-q", command, FEWEST, "--timeout", "0.3"]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("partial-servo: error: no ")


def test_no_test_or_ci_step_sends_to_a_multicast_group():
    multicast = "udpm" + "://"
    places = [os.path.join(ROOT, ".ci", "run"), os.path.join(ROOT, "Makefile")]
    for folder in ("tests", "notebooks", "diagrams"):
        for where, _, names in os.walk(os.path.join(ROOT, folder)):
            places += [os.path.join(where, name) for name in names if name.endswith((".py", ".sh", ".ipynb", ".yaml"))]
    assert len(places) > 50
    for path in places:
        with open(path, encoding="utf-8") as handle:
            assert multicast not in handle.read(), path
    assert load_scenario(FEWEST).cell.lcm_url == "memq://"


def test_the_channel_table_names_the_messages_and_the_arms_joints():
    table = {row.name: row for row in channel_table(load_scenario(FEWEST))}
    assert table[ARM_COMMAND].message.__name__ == "lcmt_panda_command"
    assert table[TABLE_COMMAND].message.__name__ == "lcmt_iiwa_command"
    assert table[CAMERA].message.__name__ == "lcmt_image_array"
    assert "6 joints" in table[ARM_STATUS].content
    assert copy.copy(table[CAMERA]).source == "station"


def test_the_hardware_page_lists_the_channel_table():
    with open(os.path.join(ROOT, "docs", "HARDWARE.md"), encoding="utf-8") as handle:
        rows = [line for line in handle if line.startswith("| `PARTIAL_SERVO_")]
    documented = {
        row.split("|")[1].strip(" `"): (row.split("|")[2].strip(" `"), row.split("|")[3].strip()) for row in rows
    }
    table = channel_table(load_scenario(FEWEST))
    assert documented == {row.name: (row.message.__name__, row.source) for row in table}


def test_a_recording_on_a_real_cells_clock_replays_from_zero(recorded):
    # A lab's log carries microseconds since 1970: the replay starts the controller at its first sensor.
    scenario, _, events, _, _ = recorded
    epoch = 1_766_534_400_000_000  # 2025-12-24, in microseconds
    result = replay(scenario, shift_times(events, epoch))
    assert result.compared() > 100 and result.max_difference() <= 1e-9


def test_a_bags_joints_are_put_in_the_scenarios_order_by_name(recorded):
    from partial_servo.cell.recording import from_ros

    scenario, record, _, _, _ = recorded
    names = joint_names(record.built.cell.models)
    from rosbags.typesys import Stores, get_typestore

    types = get_typestore(Stores.ROS2_HUMBLE).types
    header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="")
    arm = names["arm"]
    message = types["sensor_msgs/msg/JointState"](
        header=header,
        name=list(reversed(arm)),
        position=np.arange(len(arm), dtype=float)[::-1].copy(),
        velocity=np.zeros(len(arm)),
        effort=np.zeros(len(arm)),
    )
    status = lcmt_iiwa_status.decode(from_ros(ARM_STATUS, message, "/arm/joint_states", names))
    assert list(status.joint_position_measured) == list(range(len(arm))) and status.utime == 1_000_000
    message.name = ["elbow"] * len(arm)
    with pytest.raises(InterfaceError, match="but the scenario's arm has"):
        from_ros(ARM_STATUS, message, "/arm/joint_states", names)


def test_a_free_running_recording_starts_from_every_sensors_first_message(recorded):
    # On a free-running cell the channels start apart: the arm's status here comes 1.5 ms late.
    scenario, _, events, _, _ = recorded
    late = [e for e in events if not (e[1] == ARM_STATUS and e[0] == 0)]
    result = replay(scenario, shift_times(late, 1_766_534_400_000_000))
    first, recorded_first = result.replayed["arm_position"][0], result.recorded["arm_position"][0]
    assert np.max(np.abs(first - recorded_first)) < 1e-3  # the arm's start, not zeros
    assert np.max(np.abs(first)) > 0.1


def test_the_lock_step_needs_a_whole_number_of_plant_steps_a_look():
    with pytest.raises(ScenarioError, match="must be a whole number of task.plant.time_step"):
        load_scenario(FEWEST, ["cell.interface=lcm", "camera.period=0.4011"])
    load_scenario(FEWEST, ["camera.period=0.4011"])  # the one Diagram does not mind


def test_a_recording_inside_out_is_refused_before_the_run(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", FEWEST, "--out", str(out), "--lcm-log", str(out / "run.lcmlog")]) == 2
    assert "outside --out" in capsys.readouterr().err and not out.exists()


def test_a_bag_image_whose_data_does_not_fit_its_header_is_one_line(recorded):
    from rosbags.typesys import Stores, get_typestore

    from partial_servo.cell.recording import from_ros

    types = get_typestore(Stores.ROS2_HUMBLE).types
    header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
    image = types["sensor_msgs/msg/Image"](
        header=header, height=4, width=4, encoding="rgba8", is_bigendian=0, step=16, data=np.zeros(40, np.uint8)
    )
    with pytest.raises(InterfaceError, match="does not fit its header"):
        from_ros(CAMERA, image, "/camera/image_raw", joint_names(recorded[1].built.cell.models))
