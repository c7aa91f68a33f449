"""What ``simulate`` writes for the robot cell: summary.json, trajectory.csv and the figures
of seed Figs. 9-11 (first and last camera images with the measurements drawn; the rod tip's
path in the arm's base frame and the camera angle; ix, iy, i_alpha against step)."""

import csv
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from partial_servo.robot_cell import ARM_JOINTS  # noqa: E402
from partial_servo.scenario import scenario_as_dict  # noqa: E402

COLUMNS = (["step", "theta", "table_angle", "E_ix", "E_iy", "E_i_alpha", "valid", "stage"]
           + [f"P_{n}" for n in ("X", "Y", "Z", "dalpha", "dbeta")]
           + [f"dP_{n}" for n in ("X", "Y", "Z", "dalpha", "dbeta")]
           + ["camera_step", "depth_m", "axis_offset_m", "angle_deg"])


def render_views(record, built, steps):
    """Colour and label images and measurements at the recorded states of ``steps`` (extra
    renders for figures, outside the loop)."""
    diagram, cell = built.diagram, built.cell
    plant = cell.plant
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    arm_index = np.array([plant.GetJointByName(n, cell.arm).position_start() for n in ARM_JOINTS])
    table_index = plant.GetJointByName("table_joint", cell.table).position_start()
    measurement = built.systems["measurement"]
    views = []
    for j in steps:
        q = plant.GetPositions(plant_context)
        q[arm_index] = record.q_arm[j]
        q[table_index] = record.table_angle[j]
        plant.SetPositions(plant_context, q)
        sensor_context = cell.sensor.GetMyContextFromRoot(context)
        color = np.array(cell.sensor.color_image_output_port().Eval(sensor_context).data[:, :, :3])
        labels = np.array(cell.sensor.label_image_output_port().Eval(sensor_context).data[:, :, 0])
        views.append((j, color, measurement.measure_image(labels, int(record.stage[j])), int(record.stage[j])))
    return views


def plot_views(views, scenario):
    """Seed Fig. 9 (c, d): camera images with crossing points, fitted segments and the goal."""
    fig, axes = plt.subplots(1, len(views), figsize=(6.2 * len(views), 4.9), squeeze=False)
    for ax, (j, color, m, stage) in zip(axes[0], views):
        ax.imshow(color)
        for segment, colour in ((m.rod, "yellow"), (m.pipe, "cyan")):
            if segment is None:
                continue
            ax.plot(segment.points[:, 1], segment.points[:, 0], "o", color=colour, markersize=4,
                    markeredgecolor="k", label="crossing points" if colour == "yellow" else None)
            v = np.array([segment.first_row, segment.last_row + 1.0])
            ax.plot(segment.u_at(v), v, "-", color=colour, linewidth=1.2)
        for row in range(scenario.line_spacing // 2, scenario.height, scenario.line_spacing):
            ax.axhline(row + 0.5, color="w", linewidth=0.3, alpha=0.5)
        if m.valid:
            ax.plot(*m.goal, "r+", markersize=14, markeredgewidth=2, label="goal")
            ax.plot(*m.moving, "mx", markersize=10, markeredgewidth=2, label="moving point")
        name = "insertion" if stage else "alignment"
        ax.set_title(f"step {j} ({name}): E = {np.round(m.E, 3).tolist()}", fontsize=9)
        ax.set_xlim(0, scenario.width)
        ax.set_ylim(scenario.height, 0)
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def plot_trajectory(record):
    """Seed Fig. 10: (a) the rod tip in the arm's base frame, (c) the camera angle."""
    fig = plt.figure(figsize=(11.0, 4.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    tip = record.tip_B * 1000.0
    ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], ".-", markersize=3)
    ax.scatter(*tip[0], color="g", label="start")
    ax.scatter(*tip[-1], color="r", label="end (inside the pipe)")
    ax.set_xlabel("x_B [mm]")
    ax.set_ylabel("y_B [mm]")
    ax.set_zlabel("z_B [mm]")
    ax.set_title("rod tip in the arm's base frame")
    ax.legend(fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(record.step, record.theta, ".-", markersize=3, label="commanded")
    ax2.plot(record.step, record.table_angle, "-", linewidth=0.8, label="table joint")
    for start in range(record.scenario.switch_period, int(record.step[-1]) + 1, record.scenario.switch_period):
        ax2.axvline(start, color="0.85", linewidth=0.6, zorder=0)
    ax2.set_xlabel("step j")
    ax2.set_ylabel("camera angle theta [rad]")
    ax2.set_title("camera angle (time sharing)")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_image_errors(record):
    """Seed Fig. 11: ix, iy, i_alpha against step, the insertion's start marked."""
    fig, axes = plt.subplots(3, 1, figsize=(6.6, 7.0), sharex=True)
    labels = ("ix [px]", "iy [px]", "i_alpha - i_alpha_d")
    start = record.summary.get("insertion_step")
    for index, ax in enumerate(axes):
        ax.plot(record.step, record.image_error[:, index], ".-", markersize=3)
        ax.axhline(0.0, color="0.6", linewidth=0.8)
        if start is not None:
            ax.axvline(start, color="r", linestyle="--", linewidth=0.8, label="insertion starts")
        ax.set_ylabel(labels[index])
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("image errors from the rendered images")
    axes[-1].set_xlabel("step j")
    fig.tight_layout()
    return fig


def write_insertion(record, built, out_dir):
    """Write summary.json, trajectory.csv and the figures; return the summary."""
    os.makedirs(out_dir, exist_ok=True)
    summary = dict(record.summary)
    summary["figure_renders"] = 2
    summary["scenario"] = scenario_as_dict(record.scenario)
    with open(os.path.join(out_dir, "summary.json"), "w", encoding="utf-8") as stream:
        json.dump(summary, stream, indent=2)
    with open(os.path.join(out_dir, "trajectory.csv"), "w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(COLUMNS)
        for j in range(record.step.size):
            writer.writerow([j, record.theta[j], record.table_angle[j], *record.image_error[j],
                             int(record.valid[j]), int(record.stage[j]), *record.pose_error[j],
                             *record.move[j], record.camera_step[j], record.depth[j],
                             record.axis_offset[j], record.angle_deg[j]])
    from partial_servo.outputs import save_figure
    views = render_views(record, built, [0, record.step.size - 1])
    save_figure(plot_views(views, record.scenario), os.path.join(out_dir, "fig9_images.png"))
    save_figure(plot_trajectory(record), os.path.join(out_dir, "fig10_trajectory.png"))
    save_figure(plot_image_errors(record), os.path.join(out_dir, "fig11_image_errors.png"))
    return summary
