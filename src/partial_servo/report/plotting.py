"""Figures of runs and sweeps. Each function takes records and returns a matplotlib Figure.

Run figures (seed Figs. 5, 10, 11 analogues): image error against step, camera angle against
step, the path (2-D plane; 3-D endpoint path plus the slope errors), the subtasks' errors.
Sweep figures: seed Fig. 4 (travel and steps against a parameter) and Fig. 5 (rows of runs).
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from partial_servo.tasks import get_task  # noqa: E402


def _error_labels(scenario):
    units = {"ix": "ix [px]", "iy": "iy [px]", "i_alpha": "i_alpha - i_alpha_d"}
    if scenario.task == "stereo_rod_3d":
        return [f"{units[label]}\ncamera {i + 1}" for i in range(len(scenario.camera_angles))
                for label in get_task("rod_3d").error_labels]
    return [units[label] for label in get_task(scenario.task).error_labels]


def _policy_name(scenario):
    return getattr(scenario, "policy", "fixed stereo pair")


def plot_image_error(record, ax=None):
    """Image error components against step; returns the Figure."""
    labels = _error_labels(record.scenario)
    if ax is None:
        fig, axes = plt.subplots(len(labels), 1, figsize=(6.4, 1.9 + 1.6 * len(labels)), sharex=True,
                                 squeeze=False)
        axes = axes[:, 0]
    else:
        fig, axes = ax.figure, [ax]
    for index, axis in enumerate(axes):
        axis.plot(record.step, record.image_error[:, index], ".-", markersize=3)
        axis.axhline(0.0, color="0.6", linewidth=0.8)
        axis.set_ylabel(labels[index])
        axis.grid(True, alpha=0.3)
    axes[-1].set_xlabel("step j")
    if ax is None:
        axes[0].set_title(f"image error (lam = {record.scenario.lam:g}, {_policy_name(record.scenario)})")
        fig.tight_layout()
    return fig


def plot_camera_angle(record, ax=None):
    """Camera angle theta [rad] against step."""
    fig, ax = (plt.subplots(figsize=(6.4, 3.2)) if ax is None else (ax.figure, ax))
    ax.plot(record.step, record.theta, ".-", markersize=3)
    ax.set_xlabel("step j")
    ax.set_ylabel("theta [rad]")
    ax.grid(True, alpha=0.3)
    if record.scenario.task == "rod_3d" and _policy_name(record.scenario) == "time_sharing":
        period = record.scenario.switch_period
        for start in range(period, int(record.step[-1]) + 1, period):
            ax.axvline(start, color="0.8", linewidth=0.6, zorder=0)
        ax.set_title(f"camera angle (time sharing, target switches every {period} steps)")
    else:
        ax.set_title("camera angle")
    fig.tight_layout()
    return fig


def plot_path_2d(record, ax=None):
    """Path of the point P in the (X, Z) plane, with the camera's optical axis at start and end."""
    fig, ax = (plt.subplots(figsize=(5.0, 5.0)) if ax is None else (ax.figure, ax))
    P = record.pose_error
    ax.plot(P[:, 0], P[:, 1], ".-", markersize=3, label="P_j")
    ax.plot([0.0], [0.0], "k*", markersize=10, label="goal P_d")
    ax.plot(P[0, 0], P[0, 1], "go", label="start")
    extent = 1.1 * float(np.max(np.abs(P))) + 1e-9
    for theta, style, name in ((record.theta[0], "g--", "optical axis, first"),
                               (record.theta[-1], "r--", "optical axis, last")):
        # The optical axis through the goal: direction (-sin th, cos th) in (X, Z).
        ax.plot([extent * np.sin(theta), -extent * np.sin(theta)],
                [-extent * np.cos(theta), extent * np.cos(theta)], style, linewidth=0.8, label=name)
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Z [m]")
    ax.grid(True, alpha=0.3)
    if ax.figure is fig and len(fig.axes) == 1:
        ax.legend(fontsize=7, loc="best")
        ax.set_title("path of P")
        fig.tight_layout()
    return fig


def plot_path_3d(record):
    """The rod's lower endpoint in 3-D (task frame, y up) and the slope errors against step."""
    fig = plt.figure(figsize=(11.0, 4.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    P = record.pose_error * 1000.0
    # Plot with the vertical (Y) axis up.
    ax.plot(P[:, 0], P[:, 2], P[:, 1], ".-", markersize=3)
    ax.scatter([P[0, 0]], [P[0, 2]], [P[0, 1]], color="g", label="start")
    ax.scatter([0.0], [0.0], [0.0], color="k", marker="*", s=80, label="goal (pipe top)")
    ax.set_xlabel("X [mm]")
    ax.set_ylabel("Z [mm]")
    ax.set_zlabel("Y (up) [mm]")
    ax.set_title("lower endpoint of the rod")
    ax.legend(fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(record.step, record.pose_error[:, 3], ".-", markersize=3, label="alpha - alpha_d")
    ax2.plot(record.step, record.pose_error[:, 4], ".-", markersize=3, label="beta - beta_d")
    ax2.axhline(0.0, color="0.6", linewidth=0.8)
    ax2.set_xlabel("step j")
    ax2.set_ylabel("slope error")
    ax2.set_title("rod direction error (true pose)")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_subtask_errors(record):
    """Each subprocess's true error against step on a log scale (seed sec. 4.2.2)."""
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    P = record.pose_error
    tiny = 1e-12
    ax.semilogy(record.step, np.linalg.norm(P[:, [0, 2]], axis=1) + tiny, label="|(X, Z)| [m] (endpoint)")
    ax.semilogy(record.step, np.abs(P[:, 1]) + tiny, label="|Y| [m] (fully observed)")
    ax.semilogy(record.step, np.linalg.norm(P[:, 3:5], axis=1) + tiny, label="|(alpha, beta) error| (slope)")
    scenario = record.scenario
    ax.axhline(scenario.position_tolerance, color="0.5", linestyle=":", label="position tolerance")
    ax.set_xlabel("step j")
    ax.set_ylabel("true error")
    ax.set_title("subtask errors")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_availability(record):
    """Which cameras of the stereo pair measured at each step."""
    valid = record.valid.reshape(record.step.size, -1)
    fig, ax = plt.subplots(figsize=(6.4, 1.6 + 0.5 * valid.shape[1]))
    ax.imshow(valid.T, aspect="auto", interpolation="nearest", cmap="Greens", vmin=0, vmax=1,
              extent=(-0.5, record.step.size - 0.5, valid.shape[1] + 0.5, 0.5))
    ax.set_yticks(range(1, valid.shape[1] + 1))
    ax.set_yticklabels([f"camera {i + 1} (th = {a:g})" for i, a in enumerate(record.scenario.camera_angles)])
    ax.set_xlabel("step j")
    ax.set_title("camera available (green) or occluded")
    fig.tight_layout()
    return fig


def run_figures(record):
    """All figures of one run: {file stem: Figure}."""
    if record.scenario.task == "stereo_rod_3d":
        return {"image_error": plot_image_error(record), "availability": plot_availability(record),
                "path": plot_path_3d(record), "subtask_errors": plot_subtask_errors(record)}
    figures = {
        "image_error": plot_image_error(record),
        "camera_angle": plot_camera_angle(record),
    }
    if record.scenario.task == "point_2d":
        figures["path"] = plot_path_2d(record)
    else:
        figures["path"] = plot_path_3d(record)
        figures["subtask_errors"] = plot_subtask_errors(record)
    return figures


def plot_sweep(param, values, steps, travel, converged, max_steps):
    """Seed Fig. 4: (a) travel and (b) number of steps against the swept parameter."""
    values, steps, travel = np.asarray(values), np.asarray(steps, dtype=float), np.asarray(travel)
    converged = np.asarray(converged, dtype=bool)
    fig, (ax_travel, ax_steps) = plt.subplots(1, 2, figsize=(10.0, 3.8))
    ax_travel.plot(values, travel, "o-")
    ax_travel.set_xlabel(param)
    ax_travel.set_ylabel("travel distance [m]")
    ax_travel.set_title("(a) travel until convergence")
    ax_steps.plot(values[converged], steps[converged], "o-", label="converged")
    if np.any(~converged):
        ax_steps.plot(values[~converged], np.full(np.sum(~converged), max_steps), "rx",
                      label=f"not converged in {max_steps}")
    ax_steps.set_xlabel(param)
    ax_steps.set_ylabel("number of steps")
    ax_steps.set_title("(b) steps until convergence")
    ax_steps.legend(fontsize=8)
    for ax in (ax_travel, ax_steps):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_rows(records, row_label):
    """Seed Fig. 5: one row per run: image error, camera angle, path (2-D task)."""
    fig, axes = plt.subplots(len(records), 3, figsize=(11.0, 2.7 * len(records)), squeeze=False)
    for row, record in zip(axes, records):
        plot_image_error(record, ax=row[0])
        row[0].set_ylabel(f"{row_label(record)}\nix [px]")
        plot_camera_angle(record, ax=row[1])
        row[1].set_title("")
        if record.scenario.task == "point_2d":
            plot_path_2d(record, ax=row[2])
        else:
            row[2].plot(record.pose_error[:, 0], record.pose_error[:, 2], ".-", markersize=3)
            row[2].set_xlabel("X [m]")
            row[2].set_ylabel("Z [m]")
    axes[0, 0].set_title("image error")
    axes[0, 1].set_title("camera angle")
    axes[0, 2].set_title("path of P")
    fig.tight_layout()
    return fig
