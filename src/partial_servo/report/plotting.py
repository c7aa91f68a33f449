"""Figures of runs and sweeps. Each function takes records (:class:`partial_servo.pipeline.RunRecord`)
and returns a matplotlib Figure.

Run figures (paper Figs. 5, 10, 11 analogues): image error against step (the insertion's start
marked when the run has one), camera angle against step (time sharing's target switches
marked), the path (2-D plane; 3-D endpoint path plus the slope errors), the subtasks' errors,
the fixed cameras' availability. Sweep figures: paper Fig. 4 (travel and steps against a
parameter) and Fig. 5 (rows of runs).

What to draw is read from the task's fields (its sizes, subtasks, whether its camera moves),
never from its name. The figures are ``Figure`` objects on their own Agg canvas
(:mod:`partial_servo.report.canvas`): no pyplot state, no backend chosen.
"""

import functools

import numpy as np

from partial_servo.report.canvas import new_figure, plain_log_labels, subplots
from partial_servo.report.figure_view import figure_view

UNITS = {"ix": "ix [px]", "iy": "iy [px]", "i_alpha": "i_alpha - i_alpha_d"}


def _error_labels(scenario):
    labels = scenario.task.maths.error_labels
    if scenario.moving_camera:
        return [UNITS.get(label, label) for label in labels]
    return [
        f"{UNITS.get(label, label)}\ncamera {i + 1}" for i in range(len(scenario.camera_angles)) for label in labels
    ]


def _policy_name(scenario):
    return scenario.policy.name if scenario.moving_camera else "fixed cameras"


def _insertion_step(record):
    return record.summary.get("insertion_step")


def _measured_columns(record, columns):
    """(n, columns) bool: whether each column of E was measured at step j (its camera's
    ``record.valid``; the columns are camera-major, ``error_size`` per camera)."""
    valid = np.asarray(record.valid, dtype=bool).reshape(record.step.size, -1)
    per_camera = max(1, columns // valid.shape[1])
    return np.repeat(valid, per_camera, axis=1)[:, :columns]


def plot_image_error(record, ax=None, title=None):
    """Image error components against step (the insertion's start marked); returns the Figure.

    A component is drawn only where its camera measured (``record.valid``): an occluded or
    unmeasurable step leaves a gap, marked by a grey x on the zero line."""
    labels = _error_labels(record.scenario)
    if ax is None:
        fig, axes = subplots(len(labels), 1, figsize=(6.6, 1.9 + 1.7 * len(labels)), sharex=True, squeeze=False)
        axes = axes[:, 0]
    else:
        fig, axes = ax.figure, [ax]
    start = _insertion_step(record)
    measured = _measured_columns(record, len(labels))
    gaps = False
    for index, axis in enumerate(axes):
        error = np.where(measured[:, index], np.asarray(record.image_error[:, index], dtype=float), np.nan)
        missing = ~measured[:, index]
        axis.plot(record.step, error, ".-", markersize=3, label="measured" if np.any(missing) else None)
        axis.axhline(0.0, color="0.6", linewidth=0.8)
        if np.any(missing):
            gaps = True
            axis.plot(
                record.step[missing],
                np.zeros(int(np.sum(missing))),
                "x",
                color="0.45",
                markersize=4,
                label="occluded / not measured",
            )
        if start is not None:
            axis.axvline(start, color="r", linestyle="--", linewidth=0.8, label="insertion starts")
        axis.set_ylabel(labels[index])
        axis.grid(True, alpha=0.3)
    axes[-1].set_xlabel("step j")
    if ax is None:
        if start is not None or gaps:
            axes[0].legend(fontsize=8)
        scenario = record.scenario
        axes[0].set_title(title or f"image error (lam = {scenario.controller.lam:g}, {_policy_name(scenario)})")
        fig.tight_layout()
    return fig


def plot_camera_angle(record, ax=None):
    """Camera angle theta [rad] against step; time sharing's target switches as vertical lines;
    the turntable joint's angle too where the run logged it (``record.extra["table_angle"]``)."""
    own = ax is None
    fig, ax = subplots(figsize=(6.4, 3.2)) if own else (ax.figure, ax)
    scenario = record.scenario
    table_angle = record.extra.get("table_angle")
    ax.plot(record.step, record.theta, ".-", markersize=3, label="commanded" if table_angle is not None else None)
    if table_angle is not None:
        ax.plot(record.step, table_angle, "-", linewidth=0.8, label="table joint")
        ax.legend(fontsize=8)
    ax.set_xlabel("step j")
    ax.set_ylabel("camera angle theta [rad]")
    ax.grid(True, alpha=0.3)
    switches = (
        scenario.moving_camera and scenario.policy.name == "time_sharing" and len(scenario.task.maths.subtasks) > 1
    )
    if switches:
        period = scenario.policy.switch_period
        for start in range(period, int(record.step[-1]) + 1, period):
            ax.axvline(start, color="0.8", linewidth=0.6, zorder=0)
        ax.set_title(f"camera angle (time sharing, target switches every {period} steps)")
    else:
        ax.set_title("camera angle")
    if own:
        fig.tight_layout()
    return fig


def plot_path_2d(record, ax=None):
    """Path of the point P in the (X, Z) plane, with the camera's optical axis at start and end."""
    fig, ax = subplots(figsize=(5.0, 5.0)) if ax is None else (ax.figure, ax)
    P = record.pose_error
    theta = record.theta[:, 0]
    ax.plot(P[:, 0], P[:, 1], ".-", markersize=3, label="path P_j")
    ax.plot([0.0], [0.0], "k*", markersize=10, label="goal P_d")
    ax.plot(P[0, 0], P[0, 1], "go", label="start")
    extent = 1.1 * float(np.max(np.abs(P))) + 1e-9
    for angle, style, name in ((theta[0], "g--", "optical axis, first"), (theta[-1], "r--", "optical axis, last")):
        # The optical axis through the goal: direction (-sin th, cos th) in (X, Z).
        ax.plot(
            [extent * np.sin(angle), -extent * np.sin(angle)],
            [-extent * np.cos(angle), extent * np.cos(angle)],
            style,
            linewidth=0.8,
            label=name,
        )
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
    fig = new_figure(figsize=(11.0, 4.6))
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
    """Each subprocess's true error against step on a log scale (paper sec. 4.2.2): the
    positions [m] above, the dimensionless slope error below (two axes: one log axis cannot
    carry both units)."""
    fig, (ax_position, ax_slope) = subplots(2, 1, figsize=(6.4, 5.4), sharex=True)
    P = record.pose_error
    tiny = 1e-12
    ax_position.semilogy(record.step, np.linalg.norm(P[:, [0, 2]], axis=1) + tiny, label="|(X, Z)| (endpoint subtask)")
    ax_position.semilogy(record.step, np.abs(P[:, 1]) + tiny, label="|Y| (fully observed)")
    ax_position.axhline(
        record.scenario.stop.eps,
        color="0.5",
        linestyle=":",
        label=f"position tolerance stop.eps = {record.scenario.stop.eps:g} m",
    )
    ax_position.set_ylabel("position error [m]")
    ax_position.set_title("subtask errors (true pose)")
    ax_slope.semilogy(
        record.step,
        np.linalg.norm(P[:, 3:5], axis=1) + tiny,
        color="C2",
        label="|(alpha - alpha_d, beta - beta_d)| (slope subtask)",
    )
    ax_slope.set_ylabel("slope error [1] (dimensionless)")
    ax_slope.set_xlabel("step j")
    for ax in (ax_position, ax_slope):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        plain_log_labels(ax)
    fig.tight_layout()
    return fig


def plot_availability(record):
    """Which of the fixed cameras measured at each step."""
    valid = record.valid.reshape(record.step.size, -1)
    fig, ax = subplots(figsize=(6.4, 1.6 + 0.5 * valid.shape[1]))
    ax.imshow(
        valid.T,
        aspect="auto",
        interpolation="nearest",
        cmap="Greens",
        vmin=0,
        vmax=1,
        extent=(-0.5, record.step.size - 0.5, valid.shape[1] + 0.5, 0.5),
    )
    ax.set_yticks(range(1, valid.shape[1] + 1))
    ax.set_yticklabels([f"camera {i + 1} (th = {a:g})" for i, a in enumerate(record.scenario.camera_angles)])
    ax.set_xlabel("step j")
    ax.set_title("camera available (green) or occluded")
    fig.tight_layout()
    return fig


def run_figures(record):
    """The figures of one kinematic run: {file stem: Figure} (the robot cell's are
    :func:`partial_servo.report.cell_figures.cell_figures`)."""
    return {stem: make() for stem, make in run_figure_makers(record).items()}


def run_figure_makers(record):
    """:func:`run_figures`, each figure made when called: {file stem: zero-argument callable
    returning a Figure} (the kinematic task kinds' ``figures`` hook: the command line draws them
    on two cores, :func:`partial_servo.report.figure_writer.write_figures`). Each is drawn from
    the record's :func:`partial_servo.report.figure_view.figure_view` (``record`` may be one),
    so a process that has the view alone draws the same figures."""
    record = figure_view(record)
    scenario = record.scenario
    maths = scenario.task.maths
    makers = {"image_error": plot_image_error}
    if scenario.moving_camera:
        makers["camera_angle"] = plot_camera_angle
    else:
        makers["availability"] = plot_availability
    makers["path"] = plot_path_2d if maths.position_size == 2 else plot_path_3d
    if len(maths.subtasks) > 1:
        makers["subtask_errors"] = plot_subtask_errors
    if "covariance_trace" in record.extra:
        makers["estimate"] = plot_estimate
    return {stem: functools.partial(plot, record) for stem, plot in makers.items()}


def plot_estimate(record):
    """The multi-view estimator along a run: each component of the true pose error P (lines)
    and of its estimate P_hat (circles, after the step's image), the positions [m] and the
    slope errors [1] on axes of their own (the second only for a task with slope entries:
    ``pose_labels`` past ``position_size``); below, the spread of the estimate (the trace of
    P's covariance weighted into squared stop tolerances, dimensionless, log scale), the
    innovation test and which law moved the robot. Steps are integer ticks."""
    from matplotlib.ticker import MaxNLocator

    scenario = record.scenario
    maths = scenario.task.maths
    labels = maths.pose_labels
    groups = [
        (range(maths.position_size), "position error [m]"),
        (range(maths.position_size, maths.pose_size), "slope error [1] (dimensionless)"),
    ]
    groups = [(indices, unit) for indices, unit in groups if len(indices)]
    heights = [2.6] * len(groups) + [2.4]
    fig, axes = subplots(
        len(heights), 1, figsize=(7.0, sum(heights) + 0.6), sharex=True, gridspec_kw={"height_ratios": heights}
    )
    colour = 0
    for ax, (indices, unit) in zip(axes, groups):
        for index in indices:
            label = labels[index]
            ax.plot(
                record.step, record.pose_error[:, index], "-", linewidth=1.2, color=f"C{colour}", label=f"P_{label}"
            )
            ax.plot(
                record.step,
                record.extra[f"Phat_{label}"],
                "o",
                markersize=3.5,
                color=f"C{colour}",
                markerfacecolor="none",
                label=f"P_hat_{label}",
            )
            colour += 1
        ax.axhline(0.0, color="0.6", linewidth=0.8)
        ax.set_ylabel(f"{unit}\nP (lines), P_hat (circles)", fontsize=9)
        ax.legend(fontsize=7, ncol=2)
        ax.grid(True, alpha=0.3)
    axes[0].set_title("multi-view estimate (after each image)")
    spread = axes[-1]
    spread.semilogy(
        record.step,
        record.extra["covariance_trace"],
        ".-",
        markersize=4,
        label="trace of P's covariance, in squared stop tolerances",
    )
    law = record.extra.get("law")
    if law is not None:
        from partial_servo.systems.estimating import SEED_LAW  # (the Drake systems: imported where they drew)

        moved = np.asarray(law) != SEED_LAW  # on the estimate (the cell's insertion pushes too)
        spread.semilogy(
            record.step[moved],
            record.extra["covariance_trace"][moved],
            "s",
            color="g",
            markersize=6,
            markerfacecolor="none",
            label="moved on the estimate",
        )
    inconsistent = ~np.asarray(record.extra["consistent"], dtype=bool)
    if np.any(inconsistent):
        spread.semilogy(
            record.step[inconsistent],
            record.extra["covariance_trace"][inconsistent],
            "rx",
            markersize=9,
            label="image failed the innovation test",
        )
    spread.set_xlabel("step j")
    spread.set_ylabel("estimate spread [tolerance^2]\n(dimensionless)", fontsize=9)
    spread.xaxis.set_major_locator(MaxNLocator(integer=True))
    spread.legend(fontsize=7)
    spread.grid(True, which="both", alpha=0.3)
    plain_log_labels(spread)
    fig.tight_layout()
    return fig


def plot_sweep(param, values, steps, travel, converged, max_steps):
    """The paper's Fig. 4: (a) travel and (b) number of steps against the swept parameter."""
    values, steps, travel = np.asarray(values), np.asarray(steps, dtype=float), np.asarray(travel)
    converged = np.asarray(converged, dtype=bool)
    fig, (ax_travel, ax_steps) = subplots(1, 2, figsize=(10.0, 3.8))
    ax_travel.plot(values[converged], travel[converged], "o-", label="converged")
    ax_steps.plot(values[converged], steps[converged], "o-", label="converged")
    if np.any(~converged):
        ax_travel.plot(
            values[~converged],
            travel[~converged],
            "rx",
            markersize=8,
            label=f"not converged in {max_steps} (travel so far)",
        )
        ax_steps.plot(
            values[~converged],
            np.full(np.sum(~converged), max_steps),
            "rx",
            markersize=8,
            label=f"not converged in {max_steps}",
        )
    ax_travel.set_xlabel(param)
    ax_travel.set_ylabel("travel distance [m]")
    ax_travel.set_title("(a) travel until convergence")
    ax_steps.set_xlabel(param)
    ax_steps.set_ylabel("number of steps")
    ax_steps.set_title("(b) steps until convergence")
    for ax in (ax_travel, ax_steps):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def hit_max_steps(record):
    """Whether the run stopped at ``stop.max_steps`` without converging."""
    return not record.converged and record.steps >= record.scenario.stop.max_steps


def max_steps_label(record):
    """The legend entry of the mark at the end of a run that hit ``stop.max_steps``."""
    return f"run's end at max_steps = {record.scenario.stop.max_steps} (not converged)"


def _mark_end(ax, x, y, record):
    """A red X at (x, y), the last sample of a run that hit ``stop.max_steps``."""
    ax.plot([x], [y], "X", color="r", markersize=9, zorder=5, label=max_steps_label(record))


def plot_rows(records, row_label, caption=None):
    """The paper's Fig. 5: one row per run: image error, camera angle, path.

    ``row_label(record)`` names each row (``"lam = 0.3"``); a run that hit ``stop.max_steps``
    says so in its row's name and ends in a red X in the image error and the path.
    ``caption``: the legend's title (which runs the rows are)."""
    fig, axes = subplots(len(records), 3, figsize=(11.0, 2.7 * len(records)), squeeze=False)
    for row, record in zip(axes, records):
        plot_image_error(record, ax=row[0])
        hit = hit_max_steps(record)
        name = f"{row_label(record)}\n(hit max_steps)" if hit else row_label(record)
        row[0].set_ylabel(f"{name}\n{_error_labels(record.scenario)[0]}")
        plot_camera_angle(record, ax=row[1])
        row[1].set_title("")
        P = record.pose_error
        if record.scenario.task.maths.position_size == 2:
            plot_path_2d(record, ax=row[2])
            end = P[-1, 0], P[-1, 1]
        else:
            row[2].plot(P[:, 0], P[:, 2], ".-", markersize=3, label="path P_j (X, Z)")
            row[2].plot([0.0], [0.0], "k*", markersize=10, label="goal P_d")
            row[2].plot(P[0, 0], P[0, 2], "go", label="start")
            row[2].set_xlabel("X [m]")
            row[2].set_ylabel("Z [m]")
            end = P[-1, 0], P[-1, 2]
        if hit:
            last = float(record.image_error[-1, 0])
            _mark_end(row[0], record.step[-1], last if np.isfinite(last) else 0.0, record)
            _mark_end(row[2], *end, record)
    axes[0, 0].set_title("image error")
    axes[0, 1].set_title("camera angle")
    axes[0, 2].set_title("path of P")
    # One legend for every row: the entries of all panels, each name once.
    entries = {}
    for ax in axes.flat:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    columns = min(len(entries), 4) or 1
    rows_of_legend = (-(-len(entries) // columns) if entries else 0) + (caption is not None)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - (0.1 + 0.2 * rows_of_legend) / fig.get_figheight()))
    if entries:
        fig.legend(
            list(entries.values()),
            list(entries.keys()),
            loc="upper center",
            ncol=columns,
            fontsize=8,
            frameon=False,
            title=caption,
            title_fontsize=9,
        )
    elif caption:
        fig.suptitle(caption, fontsize=9)
    return fig


# ---------------------------------------------------------------------------------------------
# Image-based visual servoing of points (task IbvsPoints): the figures of ViSP's and Corke's
# IBVS examples. They read the record's IBVS extras (pixels, velocity, camera centre).
