"""What ``simulate``, ``sweep`` and ``analyse`` write: summary.json, trajectory.csv, sweep.csv,
analysis.json and the figures. One writer for every task's :class:`partial_servo.pipeline.RunRecord`,
the robot cell's included: what differs between the tasks is read from the record (its task's
sizes and labels, whether its camera moves, its per-task ``extra`` columns and ``summary``
entries), never from the task's name.

Every output folder is written whole or not at all, with its manifest, and replaces only a
folder that is provably the same command's (:mod:`partial_servo.files.output_folders`).
"""

import contextlib
import csv
import gc
import json
import logging
import os

import numpy as np

from partial_servo.analysis.theorem1 import estimator_facts, run_report
from partial_servo.files.output_folders import staged_folder
from partial_servo.scenario import scenario_as_dict
from partial_servo.scenario.registry import resolve

# The figure modules (matplotlib, and the cell's Drake models for its figures) are imported by
# the writers that draw, not with this module: a run that writes no figure does not load them.

_logger = logging.getLogger(__name__)

# The names of the task's errors (RunRecord.errors()) in summary.json.
FINAL_ERROR_KEYS = {
    "distance": "final_distance",
    "position": "final_position_error_m",
    "angle_deg": "final_angle_error_deg",
    "translation": "final_translation_error_m",
    "rotation": "final_rotation_error_rad",
}

# trajectory.csv's columns of the per-row extras (RunRecord.extra) that have one value per row,
# named with their units; other one-value extras keep their own name.
EXTRA_COLUMNS = {
    "table_angle": "table_angle",
    "stage": "stage",
    "depth": "depth_m",
    "axis_offset": "axis_offset_m",
    "angle_deg": "angle_deg",
}


def _theorem1(record):
    """(Theorem 1's report, the margins of its blocks) of the record's moves, computed once per
    record (the summary and the trajectory both need them)."""
    cached = getattr(record, "_theorem1_cache", None)
    if cached is None:
        cached = record._theorem1_cache = run_report(record)
    return cached


def summarise(record, figure_renders=0):
    """The summary of one run as a plain-JSON dictionary (summary.json).

    Every task: the task's kind (its YAML tag's name), converged, steps, travel, the final image
    and pose errors, the unmeasurable steps, the timing, Theorem 1's report and the resolved
    scenario (:func:`partial_servo.analysis.theorem1.run_report`: ``applies: false`` for a run that
    moved on its estimate); the task's final true errors (``final_distance``, or
    ``final_position_error_m`` and ``final_angle_error_deg``); fixed cameras:
    ``camera_available_fraction``; with the multi-view estimator, ``estimator``
    (:func:`partial_servo.analysis.theorem1.estimator_facts`); and the task's own entries
    (``record.summary``: the cell's ``inserted``, ``insertion_step``, its own
    ``final_position_error_m`` from the insertion goal, ...).
    """
    scenario = record.scenario
    valid = record.valid.reshape(record.step.size, -1)
    summary = {
        "task": scenario.kind.name,
        "converged": bool(record.converged),
        "steps": int(record.steps),
        "travel": record.travel,
        "final_image_error": record.image_error[-1].tolist(),
        "final_pose_error": record.pose_error[-1].tolist(),
        "unmeasurable_steps": int(np.sum(~np.any(valid, axis=1))),
        "wall_time_s": float(record.wall_time_s),
        "build_time_s": float(record.timing["build_s"]),
        "simulated_time_s": float(record.timing["simulated_time_s"]),
        "real_time_factor": float(record.timing["real_time_factor"]),
        "steps_simulated": int(record.step.size),
    }
    for name, values in record.errors().items():
        summary[FINAL_ERROR_KEYS.get(name, f"final_{name}")] = float(values[-1])
    if not scenario.moving_camera and scenario.camera_on_circle:
        summary["camera_available_fraction"] = valid.mean(axis=0).tolist()
    summary["theorem1"] = _theorem1(record)[0]
    facts = estimator_facts(record)
    if facts is not None:
        summary["estimator"] = facts
    summary.update(record.summary)
    if scenario.kind.figure_renders:
        summary["figure_renders"] = int(figure_renders)
    summary["scenario"] = scenario_as_dict(scenario)
    return summary


def camera_suffixes(scenario):
    """Per-camera suffixes of the columns and labels: none for one turntable camera (or the
    free-flying IBVS camera), 1..n for fixed cameras."""
    if scenario.moving_camera or not scenario.camera_on_circle:
        return [""]
    return [f"_{i + 1}" for i in range(len(scenario.camera_angles))]


def error_labels(scenario):
    """Names of the image-error components (per camera for fixed cameras)."""
    return [f"{label}{suffix}" for suffix in camera_suffixes(scenario) for label in scenario.task.maths.error_labels]


def _extra_columns(extra):
    """[(column name, key)] of the one-value-per-row extras, in EXTRA_COLUMNS' order first."""
    keys = [key for key in EXTRA_COLUMNS if key in extra]
    keys += [key for key in extra if key not in EXTRA_COLUMNS and np.ndim(extra[key]) == 1]
    return [(EXTRA_COLUMNS.get(key, key), key) for key in keys if np.ndim(extra[key]) == 1]


def trajectory_columns(scenario, extra=None):
    """trajectory.csv's header for ``scenario`` (and the record's ``extra`` per-row arrays)."""
    suffixes = camera_suffixes(scenario)
    pose_labels = scenario.task.maths.pose_labels
    angles = scenario.camera_on_circle
    return (
        ["step"]
        + ([f"theta{s}" for s in suffixes] if angles else [])
        + [f"E_{label}" for label in error_labels(scenario)]
        + [f"P_{label}" for label in pose_labels]
        + [f"dP_{label}" for label in pose_labels]
        + (["camera_step"] if angles else [])
        + [f"valid{s}" for s in suffixes]
        + ["block_margin"]
        + [name for name, _ in _extra_columns(extra or {})]
    )


def _cell(value):
    if isinstance(value, (bool, np.bool_)) or np.issubdtype(np.asarray(value).dtype, np.integer):
        return int(value)
    return repr(float(value))


def write_trajectory(record, path):
    """trajectory.csv: one row per step j (step, theta, E, true pose error P, dP, camera step,
    valid, Theorem 1's margin of the block of the N-partition that step j belongs to, N the
    smallest block length that spans, blank where no complete block covers j; then the task's
    per-row extras, e.g. the cell's table angle, stage, depth, axis offset and angle; the IBVS
    task has no camera angle (no theta, camera_step) and adds err_norm, the velocity vx ... wz,
    the camera's centre and the points' pixels)."""
    report, block_values = _theorem1(record)
    margins = {}
    if report.get("block_length"):
        N = report["block_length"]
        for block, margin in enumerate(block_values):
            for j in range(block * N, (block + 1) * N):
                margins[j] = repr(float(margin))
    extras = _extra_columns(record.extra)
    with open(path, "w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(trajectory_columns(record.scenario, record.extra))
        theta = record.theta.reshape(record.step.size, -1)
        valid = record.valid.reshape(record.step.size, -1)
        angles = record.scenario.camera_on_circle
        for j in range(record.step.size):
            writer.writerow(
                [int(record.step[j])]
                + ([repr(float(v)) for v in theta[j]] if angles else [])
                + [repr(float(v)) for v in record.image_error[j]]
                + [repr(float(v)) for v in record.pose_error[j]]
                + [repr(float(v)) for v in record.move[j]]
                + ([repr(float(record.camera_step[j]))] if angles else [])
                + [int(v) for v in valid[j]]
                + [margins.get(j, "")]
                + [_cell(record.extra[key][j]) for _, key in extras]
            )


@contextlib.contextmanager
def drawing():
    """Python's cyclic garbage collector paused while figures are made and written (as it was
    before, after): matplotlib makes ~10^5 small objects (ticks, texts, paths, transforms) that
    live until their figure is written, and the collector's passes over them and over all that
    was loaded before were ~0.09 s of a kinematic run's ~0.7 s of figures. What the figures leave
    is bounded (a few figures) and collected once the collector runs again."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def save_figure(fig, path):
    """Write a Figure as a PNG (:func:`partial_servo.report.canvas.save_png`: one draw, 110 dpi)."""
    from partial_servo.report.canvas import save_png

    save_png(fig, path)


def figure_makers(record):
    """The run's figures {file stem: zero-argument callable that makes the Figure}, from its
    task kind's ``figures`` (the cell's Figs. 9-11, which render more images; the IBVS run's;
    the kinematic runs', which are made only when called), and whether they were all made only
    when called (then they may be drawn in two processes)."""
    made = resolve(record.scenario.kind.figures)(record)
    lazy = all(callable(value) for value in made.values())
    return {stem: value if callable(value) else (lambda figure=value: figure) for stem, value in made.items()}, lazy


def figures(record):
    """The run's figures {file stem: Figure} (:func:`figure_makers`, each made)."""
    return {stem: make() for stem, make in figure_makers(record)[0].items()}


def write_run(record, out_dir, stage=True, draw_figures=True, force=False, figure_process=None):
    """Write summary.json, trajectory.csv and the run's figures into out_dir; return the summary.

    The folder is written whole, with its manifest, and replaces only an earlier ``simulate``
    folder (another command's with ``force``; :func:`partial_servo.files.output_folders.staged_folder`);
    ``stage=False``: write straight into ``out_dir`` (the caller stages it, e.g. to add the
    Meshcat replay); ``draw_figures=False``: no figure (the command line's ``--no-figures``; the
    cell's summary then says 0 ``figure_renders``). ``figure_process``: a started
    :class:`partial_servo.report.figure_writer.FigureProcess` that draws the figures where it
    can (else, and where it fails, they are drawn here)."""
    if stage:
        with staged_folder(out_dir, "simulate", force=force) as folder:
            summary = write_run(record, folder, stage=False, draw_figures=draw_figures, figure_process=figure_process)
        _logger.info("wrote %s", out_dir)
        return summary
    os.makedirs(out_dir, exist_ok=True)
    renders = 0
    if draw_figures:
        from partial_servo.report.figure_writer import write_figures

        hook = record.scenario.kind.figures
        drawn = None
        if figure_process is not None and figure_process.draws(hook):
            drawn = figure_process.draw(hook, record, out_dir)
        if drawn is None:
            makers, lazy = figure_makers(record)
            with drawing():  # two processes only for figures not yet made (the kinematic runs')
                write_figures(makers, out_dir, processes=2 if lazy else 1)
        renders = record.scenario.kind.renders()
    summary = summarise(record, figure_renders=renders)
    with open(os.path.join(out_dir, "summary.json"), "w", encoding="utf-8") as stream:
        json.dump(summary, stream, indent=2)
    write_trajectory(record, os.path.join(out_dir, "trajectory.csv"))
    return summary


def scenario_value(scenario, path):
    """The value at a dotted path of a scenario (``controller.lam``)."""
    node = scenario
    for part in path.split("."):
        node = getattr(node, part)
    return node


def write_sweep(param, values, records, out_dir, row_records=None, force=False):
    """Write sweep.csv, fig4.png (travel and steps against the parameter, a dotted path) and,
    given ``row_records`` (runs of ``records``: :func:`partial_servo.campaign.sweep.fig5_rows`),
    fig5.png (one row per run, the caption naming them); the folder is written whole and replaces
    only an earlier ``sweep`` folder (another command's with ``force``: :func:`staged_folder`)."""
    with staged_folder(out_dir, "sweep", force=force) as folder, drawing():
        _write_sweep(param, values, records, folder, row_records)
    _logger.info("wrote %s", out_dir)


def _write_sweep(param, values, records, out_dir, row_records):
    from partial_servo.report.plotting import plot_sweep

    with open(os.path.join(out_dir, "sweep.csv"), "w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(["value", "steps", "travel", "converged"])
        for value, record in zip(values, records):
            writer.writerow([repr(value), record.steps, repr(record.travel), int(record.converged)])
    max_steps = records[0].scenario.stop.max_steps if records else 0
    save_figure(
        plot_sweep(
            param,
            values,
            [r.steps for r in records],
            [r.travel for r in records],
            [r.converged for r in records],
            max_steps,
        ),
        os.path.join(out_dir, "fig4.png"),
    )
    if row_records:
        save_figure(plot_sweep_rows(param, values, row_records), os.path.join(out_dir, "fig5.png"))


def plot_sweep_rows(param, values, row_records):
    """fig5.png: the task's rows of runs (its kind's ``sweep_rows``), each row named
    ``"lam = 0.3"`` and the caption naming which of the swept ``values`` they are."""
    label = param.split(".")[-1]
    rows = resolve(row_records[0].scenario.kind.sweep_rows)
    return rows(
        row_records,
        lambda r: f"{label} = {scenario_value(r.scenario, param):g}",
        caption=rows_caption(param, values, row_records),
    )


def rows_caption(param, values, row_records):
    """What fig5.png's rows are: ``"rows: lam = 0.1, 0.3, 0.5 (every value of sweep.csv)"`` or
    ``"rows: lam = 0.05, 0.2, 0.5, 0.95 (4 of the 19 values of sweep.csv)"``."""
    label = param.split(".")[-1]
    shown = ", ".join(f"{scenario_value(r.scenario, param):g}" for r in row_records)
    swept = len({float(value) for value in values})
    which = "every value" if len(row_records) >= swept else f"{len(row_records)} of the {swept} values"
    return f"rows: {label} = {shown} ({which} of sweep.csv)"


def write_analysis(result, region, out_dir, force=False):
    """Write analysis.json and the analysis figures (cycle_lambda.png, cycle_camera_step.png,
    calibration.png, and region.png given the ``region`` study with its arrays); the folder is
    written whole and replaces only an earlier ``analyse`` folder (another command's with
    ``force``: :func:`staged_folder`)."""
    with staged_folder(out_dir, "analyse", force=force) as folder, drawing():
        _write_analysis(result, region, folder)
    _logger.info("wrote %s", out_dir)


def _write_analysis(result, region, out_dir):
    from partial_servo.report.analysis_figures import (
        plot_calibration,
        plot_cycle_camera_step,
        plot_cycle_lambda,
        plot_region,
    )

    with open(os.path.join(out_dir, "analysis.json"), "w", encoding="utf-8") as stream:
        json.dump(result, stream, indent=2)
    cycles = {result["task_title"]: result["cycle"]}
    if "compare_cycle" in result:
        cycles = {result["compare_cycle"]["task_title"]: result["compare_cycle"], **cycles}
    save_figure(plot_cycle_lambda(cycles), os.path.join(out_dir, "cycle_lambda.png"))
    step_figure = plot_cycle_camera_step(result["cycle"], result["task_title"])
    save_figure(step_figure, os.path.join(out_dir, "cycle_camera_step.png"))
    save_figure(plot_calibration(result["calibration"]), os.path.join(out_dir, "calibration.png"))
    if region is not None:
        save_figure(plot_region(region, result["r"]), os.path.join(out_dir, "region.png"))
