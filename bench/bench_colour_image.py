"""Benchmark: the robot cell's crossing-point measurement from the colour image against the
label image's, on renders of diagrams/rod_insertion.yaml's cell.

    .venv/bin/python bench/bench_colour_image.py [--views 20] [--seed 2026] [--noise 2] [--out out/bench]

Draws ``--views`` alignment views (the rod's end 3 to 8 cm above the pipe's top, within +-2 cm
sideways, slopes within +-0.2, the camera anywhere on its circle) and as many insertion views
(the rod's end up to 1 cm inside the pipe, within 1 mm of its axis), renders each (the colour
and the label image, each timed), and measures each: the label image
(:func:`partial_servo.cell.crossing_points.measure`) and the colour image
(:func:`partial_servo.cell.colour_image.measure_colour`) without noise and with ``--noise``
grey levels (the noise's draw included in the time). Each render follows a change of the
plant's state, as in the loop (the camera's scene graph re-posed first). Views that either image cannot measure
are counted and skipped. Prints, and writes to OUT/bench_colour_image.json: per stage and
noise, the colour-minus-label difference of E (|d ix|, |d iy| [px], |d i_alpha|) and of the
fitted lines over the label's crossing rows [px], mean and max; the time per image of each
render and each measurement [ms] (medians).
"""

import argparse
import json
import os
import platform
import time

import numpy as np
from benchkit import write_result

from partial_servo.cell.colour_image import measure_colour, noisy_image
from partial_servo.cell.crossing_points import ALIGNMENT, INSERTION, measure
from partial_servo.cell.diagram import build_cell_diagram
from partial_servo.cell.model import principal_point
from partial_servo.scenario import load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(HERE, "..", "diagrams", "rod_insertion.yaml")


def views(rng, count):
    """(stage, pose offset from the goal (5,), camera angle [rad]) of ``count`` views per stage."""
    for _ in range(count):
        offset = np.concatenate([rng.uniform(-0.02, 0.02, 1), rng.uniform(0.03, 0.08, 1), rng.uniform(-0.02, 0.02, 1)])
        yield ALIGNMENT, np.concatenate([offset, rng.uniform(-0.2, 0.2, 2)]), rng.uniform(-3.0, 3.0)
    for _ in range(count):
        offset = np.array([rng.uniform(-0.001, 0.001), rng.uniform(-0.01, 0.0), rng.uniform(-0.001, 0.001)])
        yield INSERTION, np.concatenate([offset, [0.0, 0.0]]), rng.uniform(-3.0, 3.0)


def timed(function, *args):
    start = time.perf_counter()
    value = function(*args)
    return value, time.perf_counter() - start


def rendered(port, context):
    """The image (H, W, C) of a sensor's output ``port``, rendered for ``context``."""
    return np.array(port.Eval(context).data)


def measure_noisy(image, noise, seed, j, stage, center, focal, colours):
    """The colour measurement of ``image`` with image j's noise of std ``noise`` [grey levels];
    ``colours``: the tool's and the part's (task.station)."""
    return measure_colour(noisy_image(image, noise, seed, j), *colours, stage, center, focal)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=20, help="views per stage (default 20)")
    parser.add_argument("--seed", type=int, default=2026, help="seed of the views and the noise (default 2026)")
    parser.add_argument("--noise", type=float, default=2.0, help="image noise [grey levels] (default 2)")
    parser.add_argument("--out", default="out/bench", help="folder for bench_colour_image.json (default out/bench)")
    args = parser.parse_args()
    scenario = load_scenario(SCENARIO)
    built = build_cell_diagram(scenario)
    cell, kinematics = built.cell, built.extras["kinematics"]
    context = built.diagram.CreateDefaultContext()
    plant_context = cell.plant.GetMyMutableContextFromRoot(context)
    sensor_context = cell.sensor.GetMyContextFromRoot(context)
    center, f = principal_point(cell.params), cell.params.f
    station = scenario.task.station
    colours, home = (tuple(station.tool.colour), tuple(station.part.colour)), np.array(station.arm.home)
    cell.sensor.color_image_output_port().Eval(sensor_context)  # the first render of a process is slow
    rng = np.random.default_rng(args.seed)
    differences = {(stage, noise): [] for stage in (ALIGNMENT, INSERTION) for noise in (0.0, args.noise)}
    times = {
        "render_colour": [],
        "render_label": [],
        "measure_label": [],
        "measure_colour": [],
        "measure_colour_noisy": [],
    }
    skipped = 0
    for j, (stage, P, theta) in enumerate(views(rng, args.views)):
        result = kinematics.solve(home, scenario.task.goal_pose() + P, max_iterations=200)
        if not result.success:
            skipped += 1
            continue
        q = cell.plant.GetPositions(plant_context)
        q[cell.arm_position_indices()], q[cell.table_position_index()] = result.q, theta
        cell.plant.SetPositions(plant_context, q)
        image, seconds = timed(rendered, cell.sensor.color_image_output_port(), sensor_context)
        times["render_colour"].append(seconds)
        cell.plant.SetPositions(plant_context, q)  # each render after a state change, as in the loop
        labels, seconds = timed(rendered, cell.sensor.label_image_output_port(), sensor_context)
        labels = labels[:, :, 0]
        times["render_label"].append(seconds)
        label, seconds = timed(measure, labels, cell.rod_label(), cell.pipe_label(), stage, center, f)
        times["measure_label"].append(seconds)
        if not label.valid:
            skipped += 1
            continue
        for noise, name in ((0.0, "measure_colour"), (args.noise, "measure_colour_noisy")):
            colour, seconds = timed(measure_noisy, image, noise, args.seed, j, stage, center, f, colours)
            times[name].append(seconds)
            if not colour.valid:
                differences[(stage, noise)].append(None)
                continue
            lines = max(
                float(np.max(np.abs(ours.u_at(truth.points[:, 0]) - truth.u_at(truth.points[:, 0]))))
                for ours, truth in ((colour.rod, label.rod), (colour.pipe, label.pipe))
            )
            differences[(stage, noise)].append([*np.abs(colour.E - label.E), lines])
    report = {
        "processor": platform.processor() or platform.machine(),
        "views_per_stage": args.views,
        "skipped": skipped,
        "noise_grey_levels": args.noise,
        "time_ms_median": {name: 1000.0 * float(np.median(values)) for name, values in times.items()},
        "differences": {},
    }
    for (stage, noise), rows in differences.items():
        valid = np.array([row for row in rows if row is not None]).reshape(-1, 4)
        name = f"{'alignment' if stage == ALIGNMENT else 'insertion'}_noise_{noise:g}"
        report["differences"][name] = {
            "images": len(rows),
            "colour_not_valid": sum(row is None for row in rows),
            **{
                f"{quantity}_{statistic}": float(function(valid[:, k])) if valid.size else None
                for k, quantity in enumerate(("ix_px", "iy_px", "i_alpha", "line_px"))
                for statistic, function in (("mean", np.mean), ("max", np.max))
            },
        }
    write_result(args.out, "bench_colour_image.json", report)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
