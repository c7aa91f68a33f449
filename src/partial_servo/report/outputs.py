"""What ``simulate`` and ``sweep`` write: summary.json, trajectory.csv, sweep.csv, figures."""

import csv
import json
import logging
import os

import matplotlib.pyplot as plt
import numpy as np

from partial_servo.analysis.theorem1 import block_margins, theorem1_report
from partial_servo.plotting import plot_rows, plot_sweep, run_figures
from partial_servo.scenario import scenario_as_dict
from partial_servo.simulation import controller_jacobians
from partial_servo.tasks import get_task

_logger = logging.getLogger(__name__)


def summarise(record):
    """The summary of one run as a plain-JSON dictionary."""
    scenario = record.scenario
    final = {key: float(value[-1]) for key, value in record.errors().items()}
    summary = {
        "task": scenario.task,
        "converged": record.converged,
        "steps": record.steps,
        "travel": record.travel,
        "final_image_error": record.image_error[-1].tolist(),
        "final_pose_error": record.pose_error[-1].tolist(),
        "unmeasurable_steps": int(np.sum(~np.any(record.valid.reshape(record.step.size, -1), axis=1))),
        "wall_time_s": record.wall_time_s,
        "steps_simulated": int(record.step.size),
    }
    if scenario.task == "stereo_rod_3d":
        summary["camera_available_fraction"] = record.valid.mean(axis=0).tolist()
    if scenario.task == "point_2d":
        summary["final_distance"] = final["distance"]
    else:
        summary["final_position_error_m"] = final["position"]
        summary["final_angle_error_deg"] = final["angle_deg"]
    summary["theorem1"] = theorem1_report(controller_jacobians(record), len(scenario.p0))
    summary.update(record.extra)
    summary["scenario"] = scenario_as_dict(scenario)
    return summary


def error_labels(scenario):
    """Names of the image-error components (per camera for the stereo pair)."""
    if scenario.task == "stereo_rod_3d":
        return [f"{label}_{i + 1}" for i in range(len(scenario.camera_angles))
                for label in get_task("rod_3d").error_labels]
    return list(get_task(scenario.task).error_labels)


def trajectory_columns(scenario):
    task = get_task("rod_3d" if scenario.task == "stereo_rod_3d" else scenario.task)
    cameras = len(scenario.camera_angles) if scenario.task == "stereo_rod_3d" else 0
    angles = [f"theta_{i + 1}" for i in range(cameras)] if cameras else ["theta"]
    valid = [f"valid_{i + 1}" for i in range(cameras)] if cameras else ["valid"]
    return (["step"] + angles + [f"E_{label}" for label in error_labels(scenario)]
            + [f"P_{label}" for label in task.pose_labels]
            + [f"dP_{label}" for label in task.pose_labels] + ["camera_step"] + valid + ["block_margin"])


def write_trajectory(record, path):
    """trajectory.csv: one row per step j (step, theta, E, true pose error P, dP, camera step,
    valid, and Theorem 1's margin of the block of the N-partition that step j belongs to, N
    the smallest block length that spans; blank where no complete block covers j)."""
    jacobians = controller_jacobians(record)
    pose_size = len(record.scenario.p0)
    report = theorem1_report(jacobians, pose_size)
    margins = {}
    if report["block_length"]:
        N = report["block_length"]
        for block, margin in enumerate(block_margins(jacobians, N, pose_size)):
            for j in range(block * N, (block + 1) * N):
                margins[j] = repr(float(margin))
    with open(path, "w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(trajectory_columns(record.scenario))
        theta = record.theta.reshape(record.step.size, -1)
        valid = record.valid.reshape(record.step.size, -1)
        for j in range(record.step.size):
            writer.writerow([int(record.step[j])] + [repr(float(v)) for v in theta[j]]
                            + [repr(float(v)) for v in record.image_error[j]]
                            + [repr(float(v)) for v in record.pose_error[j]]
                            + [repr(float(v)) for v in record.move[j]]
                            + [repr(float(record.camera_step[j]))] + [int(v) for v in valid[j]]
                            + [margins.get(j, "")])


def save_figure(fig, path):
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_run(record, out_dir):
    """Write summary.json, trajectory.csv and the run's figures into out_dir; return the summary."""
    os.makedirs(out_dir, exist_ok=True)
    summary = summarise(record)
    with open(os.path.join(out_dir, "summary.json"), "w", encoding="utf-8") as stream:
        json.dump(summary, stream, indent=2)
    write_trajectory(record, os.path.join(out_dir, "trajectory.csv"))
    for stem, fig in run_figures(record).items():
        save_figure(fig, os.path.join(out_dir, f"{stem}.png"))
    _logger.info("wrote %s", out_dir)
    return summary


def write_sweep(param, values, records, out_dir, row_records=None):
    """Write sweep.csv, fig4.png (travel and steps against the parameter) and, given
    ``row_records``, fig5.png (one row per run)."""
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "sweep.csv"), "w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(["value", "steps", "travel", "converged"])
        for value, record in zip(values, records):
            writer.writerow([repr(value), record.steps, repr(record.travel), int(record.converged)])
    max_steps = records[0].scenario.max_steps if records else 0
    save_figure(plot_sweep(param, values, [r.steps for r in records], [r.travel for r in records],
                           [r.converged for r in records], max_steps),
                os.path.join(out_dir, "fig4.png"))
    if row_records:
        save_figure(plot_rows(row_records, lambda r: f"{param} = {getattr(r.scenario, param):g}"),
                    os.path.join(out_dir, "fig5.png"))
