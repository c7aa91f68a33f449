"""The outputs of ``partial-servo replay`` (and ``controller``): ``replay.csv``, ``replay.png``
and ``replay.json`` of a :class:`partial_servo.cell.replay.ReplayResult`."""

import csv
import json
import os

import numpy as np

from partial_servo.report.canvas import plain_log_labels, save_png, subplots


def write_replay(result, folder, scenario):
    """Write ``replay.csv`` and ``replay.png`` of ``result`` into ``folder``; returns the summary
    dict (also ``replay.json``)."""

    n = len(result.joint_names)
    header = ["t"]
    for side in ("replayed", "recorded"):
        for name in ("arm_position", "arm_velocity", "arm_torque"):
            header += [f"{side}_{name}_{j}" for j in result.joint_names]
        header.append(f"{side}_table_position")
    header.append("max_abs_difference")
    signal_columns = []
    for name, values in result.signals.items():
        width = values.shape[1] if values.ndim > 1 else 1
        signal_columns += [(name, i) for i in range(width)]
    header += [f"{name}_{i}" if _width(result.signals[name]) > 1 else name for name, i in signal_columns]
    with open(os.path.join(folder, "replay.csv"), "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for i, t in enumerate(result.t):
            row = [repr(float(t))]
            for rows in (result.replayed, result.recorded):
                for name in ("arm_position", "arm_velocity", "arm_torque", "table_position"):
                    row += [repr(float(v)) for v in rows[name][i]]
            values = np.concatenate([np.abs(result.replayed[k][i] - result.recorded[k][i]) for k in result.replayed])
            difference = float(np.nanmax(values)) if not np.all(np.isnan(values)) else float("nan")
            row.append(repr(difference))
            for name, j in signal_columns:
                values = np.atleast_2d(result.signals[name].reshape(len(result.signals[name]), -1))
                row.append(repr(float(values[i, j])) if i < len(values) else "")
            writer.writerow(row)
    summary = {
        "commands": int(len(result.t)),
        "commands_compared": result.compared(),
        "images": result.images,
        "max_abs_difference": result.max_difference() if result.compared() else None,
        "joints": n,
        "replay_s": result.timing.get("replay_s"),
        "build_s": result.timing.get("build_s"),
    }
    with open(os.path.join(folder, "replay.json"), "w") as handle:
        json.dump(summary, handle, indent=2)
    save_png(plot_replay(result), os.path.join(folder, "replay.png"))
    return summary


def _width(values):
    return values.shape[1] if values.ndim > 1 else 1


def plot_replay(result):
    """The replayed commands beside the recorded (a Figure): the arm's joints and the table's
    angle over time (replayed solid, recorded dashed), and their difference (log scale)."""
    from matplotlib import rcParams

    figure, axes = subplots(3, 1, figsize=(9, 8), sharex=True)
    figure.set_layout_engine("constrained")
    t = result.t
    colours = rcParams["axes.prop_cycle"].by_key()["color"]
    for j, name in enumerate(result.joint_names):
        colour = colours[j % len(colours)]
        axes[0].plot(t, result.replayed["arm_position"][:, j], color=colour, lw=1.4, label=f"{name}")
        axes[0].plot(t, result.recorded["arm_position"][:, j], color=colour, lw=2.5, ls="--", alpha=0.45)
    axes[0].set_ylabel("arm command [rad]")
    axes[0].legend(ncol=min(7, len(result.joint_names)), fontsize=7, loc="upper right")
    axes[0].set_title("replayed (solid) and recorded (dashed) commands")
    axes[1].plot(t, result.replayed["table_position"][:, 0], color="k", lw=1.4, label="replayed")
    axes[1].plot(
        t, result.recorded["table_position"][:, 0], color="tab:orange", lw=2.5, ls="--", alpha=0.6, label="recorded"
    )
    axes[1].set_ylabel("table command [rad]")
    axes[1].legend(fontsize=8)
    difference = np.full(t.size, np.nan)
    for i in range(t.size):
        values = [np.abs(result.replayed[k][i] - result.recorded[k][i]) for k in result.replayed]
        values = np.concatenate(values)
        if not np.all(np.isnan(values)):
            difference[i] = np.nanmax(values)
    floor = 1e-17
    axes[2].semilogy(t, np.maximum(difference, floor), color="tab:red", lw=1.2)
    axes[2].set_ylim(floor / 10, max(1.0, np.nanmax(difference, initial=0.0) * 10))
    plain_log_labels(axes[2])
    axes[2].axhline(1e-9, color="0.5", ls=":", lw=1)
    axes[2].text(t[0] if t.size else 0.0, 2e-9, "1e-9", color="0.4", fontsize=8)
    axes[2].set_ylabel("|replayed - recorded|")
    axes[2].set_xlabel("t [s]")
    if np.all(np.nan_to_num(difference, nan=0.0) == 0.0):
        axes[2].text(0.5, 0.3, "identical (plotted at 1e-17)", transform=axes[2].transAxes, ha="center", color="0.3")
    return figure
