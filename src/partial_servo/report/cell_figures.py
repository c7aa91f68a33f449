"""The robot cell's figures (paper Figs. 9-11): the first and last camera images with the
measurements drawn; the rod tip's path in the arm's base frame beside the camera angle; ix,
iy, i_alpha against step with the insertion's start marked. The camera-angle and image-error
panels are :mod:`partial_servo.report.plotting`'s, shared with the kinematic runs.

The figures are ``Figure`` objects on their own Agg canvas (:mod:`partial_servo.report.canvas`):
no pyplot state, no backend chosen.
"""

import numpy as np

from partial_servo.report.canvas import new_figure, subplots
from partial_servo.report.plotting import plot_camera_angle, plot_image_error

# The extra renders of :func:`cell_figures` (Fig. 9's two images), outside the loop.
FIGURE_RENDERS = 2


def render_views(record, steps):
    """Colour and label images and measurements at the recorded states of ``steps`` (extra
    renders for figures, outside the loop), with the diagram that ran (``record.built``).

    Returns:
        [(step j, colour image (H, W, 3): the one the loop measured, noise included, where it
        measured the colour image, :class:`partial_servo.cell.crossing_points.CrossingMeasurement`,
        stage)].
    """
    built = record.built
    diagram, cell = built.diagram, built.cell
    plant = cell.plant
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    arm_index, table_index = cell.arm_position_indices(), cell.table_position_index()
    sensor_context = cell.sensor.GetMyContextFromRoot(context)
    measurement = built.systems["measurement"]
    q_arm, table_angle, stage = (record.extra[key] for key in ("q_arm", "table_angle", "stage"))
    views = []
    for j in steps:
        q = plant.GetPositions(plant_context)
        q[arm_index] = q_arm[j]
        q[table_index] = table_angle[j]
        plant.SetPositions(plant_context, q)
        color = np.array(cell.sensor.color_image_output_port().Eval(sensor_context).data[:, :, :3])
        labels = np.array(cell.sensor.label_image_output_port().Eval(sensor_context).data[:, :, 0])
        image = np.asarray(measurement.measured_image(color, labels, j))  # what the loop measured at row j
        views.append(
            (j, image if image.ndim == 3 else color, measurement.measure_image(image, int(stage[j])), int(stage[j]))
        )
    return views


def insertion_goal(task):
    """What iy is in the insertion stage (:func:`partial_servo.cell.crossing_points.measure`):
    the rod's lowest crossing line against the pipe's uppermost, one line spacing apart while
    the rod goes down inside the pipe: its intended value (the constant push), not an error."""
    return (
        f"insertion: iy stays one line spacing ({task.line_spacing:g} px) by design\n"
        "(it pushes the rod down); ix, i_alpha go to 0"
    )


def plot_views(views, scenario):
    """The paper's Fig. 9 (c, d): camera images with crossing points, fitted segments and the goal;
    image axes in pixels (u right, v down). A legend only where something was drawn."""
    task = scenario.task
    # An insertion view's title has two more lines (:func:`insertion_goal`): room for them.
    height = 4.9 + (0.45 if any(stage for _, _, _, stage in views) else 0.0)
    fig, axes = subplots(1, len(views), figsize=(6.2 * len(views), height), squeeze=False)
    for ax, (j, color, m, stage) in zip(axes[0], views):
        ax.imshow(color)
        for segment, colour in ((m.rod, "yellow"), (m.pipe, "cyan")):
            if segment is None:
                continue
            ax.plot(
                segment.points[:, 1],
                segment.points[:, 0],
                "o",
                color=colour,
                markersize=4,
                markeredgecolor="k",
                label="crossing points" if colour == "yellow" else None,
            )
            v = np.array([segment.first_row, segment.last_row + 1.0])
            ax.plot(segment.u_at(v), v, "-", color=colour, linewidth=1.2)
        for row in range(task.line_spacing // 2, task.height, task.line_spacing):
            ax.axhline(row + 0.5, color="w", linewidth=0.3, alpha=0.5)
        if m.valid:
            ax.plot(*m.goal, "r+", markersize=14, markeredgewidth=2, label="goal")
            ax.plot(*m.moving, "mx", markersize=10, markeredgewidth=2, label="moving point")
        name = "insertion" if stage else "alignment"
        title = f"step {j} ({name}): E = {np.round(m.E, 3).tolist()}"
        if stage:
            title += f"\n{insertion_goal(task)}"
        ax.set_title(title, fontsize=9)
        if not m.valid:
            reason = getattr(m, "reason", "")
            ax.text(
                0.5,
                0.5,
                "no measurement in this image" + (f":\n{reason}" if reason else ""),
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="w",
                fontsize=9,
                bbox={"facecolor": "k", "alpha": 0.5},
            )
        ax.set_xlim(0, task.width)
        ax.set_ylim(task.height, 0)
        ax.set_xlabel("u [px]")
        ax.set_ylabel("v [px]")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def plot_trajectory(record):
    """The paper's Fig. 10: (a) the rod tip in the arm's base frame, (c) the camera angle."""
    fig = new_figure(figsize=(11.0, 4.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    tip = record.extra["tip_B"] * 1000.0
    ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], ".-", markersize=3)
    ax.scatter(*tip[0], color="g", label="start")
    ax.scatter(*tip[-1], color="r", label="end")
    ax.set_xlabel("x_B [mm]")
    ax.set_ylabel("y_B [mm]")
    ax.set_zlabel("z_B [mm]")
    ax.set_title("rod tip in the arm's base frame")
    ax.legend(fontsize=7)
    plot_camera_angle(record, ax=fig.add_subplot(1, 2, 2))
    fig.tight_layout()
    return fig


def plot_image_errors(record):
    """The paper's Fig. 11: ix, iy, i_alpha against step, the insertion's start marked with
    the insertion's iy goal (one line spacing: :func:`insertion_goal`) dashed, and every
    step j whose incoming move (the one that led to image j) touched (the rod or the arm in
    contact: ``contact_force_n`` > 0) shaded,
    with the largest contact force and whether the rod jammed in the title."""
    summary = record.summary
    title = "image errors from the rendered images"
    touched = np.flatnonzero(record.extra.get("contact_force_n", np.zeros(record.step.size)) > 0.0)
    if touched.size:
        title += f"\ncontact at {touched.size} steps (max {summary.get('max_contact_force_n', 0.0):.1f} N)" + (
            ", jammed" if summary.get("jammed") else ""
        )
    else:
        title += "\nno contact"
    fig = plot_image_error(record, title=title)
    start = summary.get("insertion_step")
    labels = record.scenario.task.maths.error_labels
    if start is not None and "iy" in labels:
        ax = fig.axes[labels.index("iy")]
        ax.hlines(
            record.scenario.task.line_spacing,
            start,
            record.step[-1],
            colors="g",
            linestyles="--",
            linewidth=1.2,
            label=insertion_goal(record.scenario.task),
        )
        ax.legend(fontsize=7, loc="upper left")
    for axis in fig.axes:
        for index, j in enumerate(touched):
            axis.axvspan(
                record.step[j] - 0.5,
                record.step[j] + 0.5,
                color="orange",
                alpha=0.35,
                linewidth=0,
                label="contact" if index == 0 else None,
            )
    if touched.size:
        fig.axes[0].legend(fontsize=8)
    return fig


def plot_wrist_force(record):
    """The wrist's force-torque sensor over the run (every plant step; ``built.extras
    ["wrist_trace"]``, :func:`partial_servo.cell.outcome.force_trace`): the sensed contact
    force |F|, the simulation's net contact force on the robot and the sum of its contacts'
    magnitudes (not a force: each touching piece counts) [N], the
    force limit and the back-off level; the force rule's phases shaded; below, the moment about
    the rod's end |M| [N m]. The camera's images are the grey ticks."""
    from partial_servo.cell.compliance import PHASES

    task = record.scenario.task
    trace = record.built.extras["wrist_trace"]
    t, sensed = trace["t"], np.linalg.norm(trace["force"], axis=1)
    fig, (top, bottom) = subplots(2, 1, figsize=(7.5, 5.2), sharex=True, gridspec_kw={"height_ratios": (2.2, 1.0)})
    top.plot(
        t, trace["contact"], color="0.75", linewidth=0.9, label="sum of the contact forces' magnitudes (simulation)"
    )
    top.plot(t, trace["net"], color="0.3", linewidth=1.0, label="|net contact force| on the robot (simulation)")
    top.plot(t, sensed, color="C3", linewidth=1.4, linestyle="--", label="|F| sensed at the wrist")
    top.axhline(task.max_force_n, color="k", linestyle="--", linewidth=1.0, label=f"limit {task.max_force_n:g} N")
    if task.insertion_control == "force":
        backoff = task.compliance.backoff_fraction * task.max_force_n
        top.axhline(backoff, color="k", linestyle=":", linewidth=1.0, label=f"back-off {backoff:g} N")
        colours = {1: "tab:blue", 2: "tab:orange", 3: "tab:red", 4: "tab:gray"}
        phase = trace["phase"].astype(int)
        for value, colour in colours.items():
            inside = phase == value
            if inside.any():
                top.fill_between(
                    t,
                    0,
                    1,
                    where=inside,
                    color=colour,
                    alpha=0.12,
                    transform=top.get_xaxis_transform(),
                    label=f"phase: {PHASES[value]}",
                )
    top.set_ylim(0.0, max(1.15 * task.max_force_n, 1.1 * float(np.max(sensed, initial=0.0))))
    top.set_ylabel("force [N]")
    top.legend(fontsize=7, loc="upper left")
    summary = record.summary
    net, single = summary.get("max_net_contact_force_n", 0.0), summary.get("max_single_contact_force_n", 0.0)
    top.set_title(
        f"wrist force-torque sensor ({task.insertion_control} insertion): max |F| "
        f"{summary.get('max_wrist_force_n', 0.0):.1f} N (net contact {net:.1f} N, largest single {single:.1f} N), "
        f"{'inserted' if summary.get('inserted') else 'not inserted'}"
        + (", over the limit" if summary.get("force_limit_exceeded") else ""),
        fontsize=9,
    )
    bottom.plot(t, np.linalg.norm(trace["moment"], axis=1), color="C0", linewidth=1.2)
    bottom.set_ylabel("|M| at the rod's end [N m]")
    bottom.set_xlabel("time [s]")
    period = record.scenario.camera.period
    for axis in (top, bottom):
        for j in record.step:
            axis.axvline(j * period, color="0.85", linewidth=0.5, zorder=0)
    fig.tight_layout()
    return fig


def cell_figures(record):
    """The cell's figures {file stem: Figure}; the stems are public file names. Renders
    :data:`FIGURE_RENDERS` extra images (the first and last step)."""
    views = render_views(record, [0, record.step.size - 1])
    return {
        "fig9_images": plot_views(views, record.scenario),
        "fig10_trajectory": plot_trajectory(record),
        "fig11_image_errors": plot_image_errors(record),
        "wrist_force": plot_wrist_force(record),
    }
