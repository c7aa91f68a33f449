"""Figures of an IBVS run (:mod:`partial_servo.diagrams.ibvs`): the features' image
trajectories, |E|, the camera's velocity and path, and the rows of a sweep of IBVS runs, in the
layout of ViSP's tutorial. Figures on their own Agg canvas (:mod:`partial_servo.report.canvas`)."""

import numpy as np
from matplotlib.patches import Rectangle

from partial_servo.maths.ibvs import camera_pose_vector
from partial_servo.report.canvas import new_figure, plain_log_labels, subplots
from partial_servo.report.plotting import hit_max_steps, max_steps_label


def _point_count(record):
    return record.scenario.task.maths.error_size // 2


def plot_feature_trajectories(record):
    """The points' trajectories in the image [px] (u right, v down), from the start (circles)
    to the end (dots), the desired features (crosses) and the image's border."""
    task, camera = record.scenario.task, record.scenario.camera
    width, height = task.image_size
    s_star, _ = task.desired_features()
    desired = task.principal_point + camera.f * np.asarray(s_star).reshape(-1, 2)
    fig, ax = subplots(figsize=(6.6, 5.4))
    ax.add_patch(Rectangle((0.0, 0.0), width, height, fill=False, color="0.4", linewidth=1.0))
    for i in range(_point_count(record)):
        u, v = record.extra[f"u{i + 1}_px"], record.extra[f"v{i + 1}_px"]
        (line,) = ax.plot(u, v, "-", linewidth=1.4, label=f"point {i + 1}")
        ax.plot(u[0], v[0], "o", color=line.get_color(), markerfacecolor="none", markersize=8)
        ax.plot(u[-1], v[-1], ".", color=line.get_color(), markersize=8)
        ax.plot(desired[i, 0], desired[i, 1], "x", color=line.get_color(), markersize=11, markeredgewidth=2)
    ax.plot([], [], "ko", markerfacecolor="none", label="start")
    ax.plot([], [], "kx", markeredgewidth=2, label="desired s*")
    ax.set_xlim(-20.0, width + 20.0)
    ax.set_ylim(height + 20.0, -20.0)  # image v grows downwards
    ax.set_aspect("equal")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"feature trajectories in the {width}x{height} image (interaction {task.interaction})")
    fig.tight_layout()
    return fig


def plot_feature_error(record):
    """The feature errors E = s - s* (normalised units) and |E| on a log scale, with stop.eps."""
    task, stop = record.scenario.task, record.scenario.stop
    fig, (ax_error, ax_norm) = subplots(2, 1, figsize=(6.6, 6.0), sharex=True)
    for index, label in enumerate(task.maths.error_labels):
        ax_error.plot(record.step, record.image_error[:, index], linewidth=1.0, label=label)
    ax_error.axhline(0.0, color="0.6", linewidth=0.8)
    ax_error.set_ylabel("E = s - s* (normalised)")
    ax_error.legend(fontsize=7, ncol=4)
    ax_error.set_title(f"feature error (lam = {record.scenario.controller.lam:g}, interaction {task.interaction})")
    ax_norm.semilogy(record.step, np.maximum(record.extra["err_norm"], 1e-300), linewidth=1.4, label="|E|")
    ax_norm.axhline(stop.eps, color="0.4", linestyle=":", label=f"stop.eps = {stop.eps:g}")
    if record.converged:
        ax_norm.axvline(
            record.steps, color="g", linestyle="--", linewidth=0.8, label=f"|E| < eps at step {record.steps}"
        )
    ax_norm.set_ylabel("|E| (normalised)")
    ax_norm.set_xlabel(f"step j (t = j x {record.scenario.camera.period:g} s)")
    for ax in (ax_error, ax_norm):
        ax.grid(True, which="both", alpha=0.3)
    ax_norm.legend(fontsize=8)
    plain_log_labels(ax_norm)
    fig.tight_layout()
    return fig


def plot_camera_velocity(record):
    """The commanded camera velocity V = (v, w) in the camera frame: linear [m/s] above,
    angular [rad/s] below."""
    fig, (ax_linear, ax_angular) = subplots(2, 1, figsize=(6.6, 5.6), sharex=True)
    for label in ("vx", "vy", "vz"):
        ax_linear.plot(record.step, record.extra[label], linewidth=1.2, label=label)
    for label in ("wx", "wy", "wz"):
        ax_angular.plot(record.step, record.extra[label], linewidth=1.2, label=label)
    ax_linear.set_ylabel("linear velocity [m/s]")
    ax_angular.set_ylabel("angular velocity [rad/s]")
    ax_angular.set_xlabel("step j")
    ax_linear.set_title("camera velocity V = -lam pinv(L) E (camera frame)")
    for ax in (ax_linear, ax_angular):
        ax.axhline(0.0, color="0.6", linewidth=0.8)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    return fig


def _camera_axes(ax, X_WC, length, alpha=1.0):
    """Draw a camera frame's x (red), y (green), z (blue, the optical axis) at its centre."""
    R, p = X_WC.reshape(3, 4)[:, :3], X_WC.reshape(3, 4)[:, 3]
    for column, color in zip(range(3), ("r", "g", "b")):
        tip = p + length * R[:, column]
        ax.plot([p[0], tip[0]], [p[1], tip[1]], [p[2], tip[2]], color=color, alpha=alpha, linewidth=2.2)


def plot_camera_path(record):
    """The camera centre's 3-D path in the object's frame O [m], the object's points, and the
    camera's axes (x red, y green, z blue = optical axis) at the start, at the end and at the
    desired pose (faint; with fewer than three points the end is another pose with the same
    image)."""
    task = record.scenario.task
    centre = np.stack([record.extra[f"camera_{axis}_m"] for axis in "xyz"], axis=1)
    points = task.object_points()
    X_WD = camera_pose_vector(task.goal_pose())
    X_WC = [camera_pose_vector(record.pose[0]), camera_pose_vector(record.pose[-1])]
    fig = new_figure(figsize=(6.8, 6.0))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    ax.plot(centre[:, 0], centre[:, 1], centre[:, 2], "-", color="C0", linewidth=1.6, label="camera centre")
    ax.scatter(*centre[0], color="g", s=30, label="start")
    ax.scatter(*centre[-1], color="C3", marker="s", s=24, label="end")
    ax.scatter(*X_WD.reshape(3, 4)[:, 3], color="k", marker="*", s=80, label="desired pose")
    closed = np.vstack([points, points[:1]]) if len(points) > 2 else points
    ax.plot(closed[:, 0], closed[:, 1], closed[:, 2], "k-", linewidth=1.0)
    ax.scatter(points[:, 0], points[:, 1], points[:, 2], color="k", s=20, label="object points")
    span = float(np.max(np.ptp(np.vstack([centre, points, X_WD.reshape(3, 4)[:, 3][None]]), axis=0)))
    length = 0.15 * max(span, 1e-3)
    _camera_axes(ax, X_WD, length, alpha=0.35)
    for pose in X_WC:
        _camera_axes(ax, pose, length)
    every = np.vstack([centre, points])
    middle = 0.5 * (every.min(axis=0) + every.max(axis=0))
    half = 0.5 * float(np.max(every.max(axis=0) - every.min(axis=0))) + length
    for setter, value in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), middle):
        setter(value - half, value + half)
    ax.invert_zaxis()  # the camera looks along +z of O towards the object: draw it above the object
    ax.view_init(elev=22.0, azim=-35.0)
    for color, name in (("r", "x"), ("g", "y"), ("b", "z (optical axis)")):
        ax.plot([], [], color=color, linewidth=2.2, label=f"camera {name}")
    ax.set_xlabel("x_O [m]")
    ax.set_ylabel("y_O [m]")
    ax.set_zlabel("z_O [m]")
    ax.set_title("camera path in the object frame")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return fig


def point_feature_figures(record):
    """The figures of one IBVS run: {file stem: Figure}: ``features`` (the image trajectories
    [px]), ``feature_error`` (E and |E|, log), ``velocity`` (the commanded V), ``camera_path``
    (3-D)."""
    return {
        "features": plot_feature_trajectories(record),
        "feature_error": plot_feature_error(record),
        "velocity": plot_camera_velocity(record),
        "camera_path": plot_camera_path(record),
    }


def plot_point_feature_rows(records, row_label, caption=None):
    """The paper's Fig. 5 for IBVS runs: one row per run: |E| (log), the camera velocity, the
    feature trajectories in the image [px]. A run that hit ``stop.max_steps`` says so in its
    row's name and its |E| ends in a red X; ``caption``: the figure's title (which runs)."""
    fig, axes = subplots(len(records), 3, figsize=(12.0, 2.9 * len(records)), squeeze=False)
    marked = False
    for row, record in zip(axes, records):
        task, stop = record.scenario.task, record.scenario.stop
        norm = np.maximum(record.extra["err_norm"], 1e-300)
        row[0].semilogy(record.step, norm)
        row[0].axhline(stop.eps, color="0.4", linestyle=":")
        name = row_label(record)
        if hit_max_steps(record):
            name += "\n(hit max_steps)"
            row[0].plot([record.step[-1]], [norm[-1]], "X", color="r", markersize=9, label=max_steps_label(record))
            if not marked:  # the mark's legend once, in the first row that has it
                row[0].legend(fontsize=7)
                marked = True
        row[0].set_ylabel(f"{name}\n|E| (normalised)")
        for label in ("vx", "vy", "vz", "wx", "wy", "wz"):
            row[1].plot(record.step, record.extra[label], linewidth=1.0, label=label)
        row[1].set_ylabel("V [m/s, rad/s]")
        width, height = task.image_size
        row[2].add_patch(Rectangle((0.0, 0.0), width, height, fill=False, color="0.4"))
        for i in range(_point_count(record)):
            row[2].plot(record.extra[f"u{i + 1}_px"], record.extra[f"v{i + 1}_px"], "-", linewidth=1.2)
        row[2].set_xlim(-20.0, width + 20.0)
        row[2].set_ylim(height + 20.0, -20.0)
        row[2].set_aspect("equal")
        row[2].set_ylabel("v [px]")
        for ax in row[:2]:
            ax.set_xlabel("step j")
            ax.grid(True, which="both", alpha=0.3)
        plain_log_labels(row[0])
        row[2].set_xlabel("u [px]")
    axes[0, 0].set_title("feature error norm")
    axes[0, 1].set_title("camera velocity")
    axes[0, 1].legend(fontsize=7, ncol=3)
    axes[0, 2].set_title("feature trajectories")
    if caption:
        fig.suptitle(caption, fontsize=10)
    fig.tight_layout()
    return fig
