"""Benchmark: the default robot-cell insertion (640x480 images) on this machine.

    .venv/bin/python bench/bench_insertion.py [--scenario FILE] [--out out/bench] [--repeats 3] [--set KEY=VALUE ...]

Runs the cell once with the pipeline (:func:`partial_servo.pipeline.run`) for the total time,
then splits the wall time per look-and-move step *outside* the systems (they carry no timers):
the renders (the image the loop measures, evaluated again at every logged state: the colour
image in its window, or the label image), the crossing-point measurement (on those images, in
each row's stage, with the colour image's noise), the arm's IK
(``ArmKinematics.solve`` on the logged moves, seeded at the logged joints, with the gravity
feed-forward), the contact monitor (the plant's contact results and their sum, as often per
step as the monitor reads them, at the logged states), and the plant simulation (SAP contact,
gravity) with the framework's overhead as the remainder. Prints them with the number of
renders and the real-time factor, and writes them to OUT/bench_insertion.json.

The look-and-move step's budget: one look (``per_look_s``: the simulation's wall time per
look-and-move step) against one render plus one crossing-point measurement (``render_s``,
``crossing_points_s``, re-timed in the same run as above), and their ratio
``look_over_render_and_crossing`` (docs/ROBOT_CELL.md, "Speed": at most 2). The machine is
shared and its timings noisy: the whole measurement is repeated ``--repeats`` times and the
repeat with the fastest look is kept (every repeat's numbers are in ``repeats``, and the median
ratio over them in ``look_over_render_and_crossing_median``).
"""

import argparse
import os
import time

import numpy as np
from benchkit import add_set_option, write_result

from partial_servo.cell.crossing_points import INSERTION, push_along_rod
from partial_servo.cell.diagram import CONTACT_SAMPLE_STEPS
from partial_servo.cell.force_sensing import robot_contact_force
from partial_servo.pipeline import run
from partial_servo.scenario import load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(HERE, "..", "diagrams", "rod_insertion.yaml")


def measured_images(record):
    """(seconds, images): the image the loop measures rendered again at every logged state, as
    the loop did (same diagram, a fresh context): the colour image in the rod's and the pipe's
    window (``camera.cell_image: colour``, cell/render_window.py; the noise is added by the
    measurement, timed with it) or the label image (``label``)."""
    built = record.built
    cell = built.cell
    plant = cell.plant
    context = built.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    if built.systems["measurement"].params.cell_image == "colour":
        source = built.systems["station"].GetSubsystemByName("windowed_colour_camera")
        port = source.GetOutputPort("color_image")
    else:
        source, port = cell.sensor, cell.sensor.label_image_output_port()
    source_context = source.GetMyContextFromRoot(context)
    arm, table = cell.arm_position_indices(), cell.table_position_index()
    images, seconds = [], 0.0
    for q_arm, angle in zip(record.extra["q_arm"], record.extra["table_angle"]):
        q = plant.GetPositions(plant_context)
        q[arm], q[table] = q_arm, angle
        plant.SetPositions(plant_context, q)
        start = time.perf_counter()
        image = np.array(port.Eval(source_context).data)
        seconds += time.perf_counter() - start
        images.append(image)
    return seconds, images


def measurement_seconds(record, images):
    """Seconds of the crossing-point measurements of ``images`` in each row's stage (with the
    colour image's noise, as the loop adds it)."""
    measurement = record.built.systems["measurement"]
    start = time.perf_counter()
    for j, (image, stage) in enumerate(zip(images, record.extra["stage"])):
        colour, labels = (image, None) if measurement.params.cell_image == "colour" else (None, image[:, :, 0])
        measurement.measure_image(measurement.measured_image(colour, labels, j), int(stage))
    return time.perf_counter() - start


def ik_seconds(record):
    """Seconds of the arm's IK on the logged moves, as ArmMotion makes them (the waypoints of
    each move in the believed task frame, along the rod in the insertion stage, and the gravity
    feed-forward), seeded at the logged joints."""
    arm_motion = record.built.systems["arm_motion"]
    kinematics = arm_motion.kinematics
    start = time.perf_counter()
    for q_arm, move, stage in zip(record.extra["q_arm"], record.move, record.extra["stage"]):
        if not np.any(move != 0.0):
            continue
        if arm_motion.push_along_rod and stage == INSERTION:
            move = push_along_rod(move, kinematics.task(q_arm)[3:5])
        points, _ = arm_motion.waypoints(q_arm, move)
        arm_motion.feedforward(q_arm if points is None else points[-1])
    return time.perf_counter() - start


def contact_monitor_seconds(record):
    """Seconds of the contact monitor's readings: the plant's contact results evaluated (and
    summed over the robot) at every logged state, times the readings per look-and-move step."""
    built = record.built
    cell, monitor = built.cell, built.systems["contact_monitor"]
    plant = cell.plant
    context = built.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    arm = cell.arm_position_indices()
    port = plant.get_contact_results_output_port()
    readings = round(record.scenario.camera.period / (CONTACT_SAMPLE_STEPS * record.scenario.task.plant.time_step))
    seconds = 0.0
    for q_arm in record.extra["q_arm"]:
        q = plant.GetPositions(plant_context)
        q[arm] = q_arm
        plant.SetPositions(plant_context, q)
        start = time.perf_counter()
        robot_contact_force(port.Eval(plant_context), monitor.robot_bodies, monitor.robot_geometries)
        seconds += time.perf_counter() - start
    return seconds * readings


def measure(scenario):
    """One run of ``scenario`` and its split per look-and-move step: (record, per_step dict [s])."""
    record = run(scenario, progress=False)
    timing = record.timing
    n = max(int(record.step.size), 1)
    render, images = measured_images(record)
    measured = measurement_seconds(record, images)
    ik = ik_seconds(record)
    contact = contact_monitor_seconds(record) if "contact_monitor" in record.built.systems else 0.0
    simulation = timing["simulation_s"]
    per_step = {
        "render": render / n,
        "image_measurement": measured / n,
        "arm_motion_ik": ik / n,
        "contact_monitor": contact / n,
        "plant_simulation_and_framework": max(simulation - render - measured - ik - contact, 0.0) / n,
        "total": simulation / n,
    }
    return record, per_step


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenario", default=SCENARIO, help="the cell's scenario file (default diagrams/rod_insertion.yaml)"
    )
    parser.add_argument("--out", default="out/bench", help="folder for bench_insertion.json (default out/bench)")
    parser.add_argument(
        "--repeats", type=int, default=3, help="measure this many times and keep the fastest look (default 3)"
    )
    add_set_option(parser, "task.plant.time_step=0.002")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario, args.set)
    repeats = [measure(scenario) for _ in range(max(args.repeats, 1))]
    record, per_step = min(repeats, key=lambda item: item[1]["total"])
    timing, summary = record.timing, record.summary
    simulation = timing["simulation_s"]
    look, render, crossing = per_step["total"], per_step["render"], per_step["image_measurement"]
    ratio = look / (render + crossing)
    task = scenario.task
    result = {
        "scenario": os.path.relpath(args.scenario, os.path.join(HERE, "..")),
        "overrides": args.set,
        "image": [task.width, task.height],
        "inserted": summary["inserted"],
        "steps": int(record.step.size),
        "wall_time_s": timing["build_s"] + simulation,
        "build_time_s": timing["build_s"],
        "simulation_time_s": simulation,
        "renders": summary["renders"],
        "simulated_time_s": timing["simulated_time_s"],
        "real_time_factor": timing["real_time_factor"],
        "per_step_s": per_step,
        "per_step_method": "total from pipeline.run; render, measurement, IK and the contact monitor "
        "re-timed outside the systems on the logged states; plant and framework the remainder",
        "contact": {key: summary.get(key) for key in ("first_contact_step", "max_contact_force_n", "jammed")},
        "time_step_s": task.plant.time_step,
        "camera_period_s": scenario.camera.period,
        "plant_steps_per_look": round(scenario.camera.period / task.plant.time_step),
        "per_look_s": look,
        "render_s": render,
        "crossing_points_s": crossing,
        "look_over_render_and_crossing": ratio,
        "look_over_render_and_crossing_median": float(
            np.median([p["total"] / (p["render"] + p["image_measurement"]) for _, p in repeats])
        ),
        "settling": {
            key: summary.get(key)
            for key in (
                "max_settling_error_rad",
                "max_settling_error_mm",
                "max_table_settling_error_rad",
                "unsettled_images",
            )
        },
        "insertion": {
            key: summary.get(key)
            for key in ("insertion_step", "max_axis_offset_mm", "insertion_depth_mm", "final_angle_error_deg")
        },
        "repeats": [
            {
                "per_look_s": p["total"],
                "render_s": p["render"],
                "crossing_points_s": p["image_measurement"],
                "look_over_render_and_crossing": p["total"] / (p["render"] + p["image_measurement"]),
            }
            for _, p in repeats
        ],
    }
    print(
        f"insertion: inserted={summary['inserted']} at step {record.steps} ({record.step.size} images), "
        f"{summary['renders']} renders, wall {result['wall_time_s']:.2f} s (build included), "
        f"{timing['simulated_time_s']:.1f} s simulated, real-time factor {timing['real_time_factor']:.1f}; "
        f"plant step {1000 * task.plant.time_step:g} ms, {result['plant_steps_per_look']} per look "
        f"(the fastest of {len(repeats)} repeats)"
    )
    for key, value in per_step.items():
        print(f"  per step {key:32s} {1000 * value:8.2f} ms")
    print(
        f"  one look {1000 * look:.2f} ms = {ratio:.2f} x (one render {1000 * render:.2f} ms + one crossing-point "
        f"measurement {1000 * crossing:.2f} ms); median ratio over the repeats "
        f"{result['look_over_render_and_crossing_median']:.2f}"
    )
    return write_result(args.out, "bench_insertion.json", result)


if __name__ == "__main__":
    main()
