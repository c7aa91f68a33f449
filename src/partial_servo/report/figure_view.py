"""What a kinematic run's figures read of its record, as plain data.

:func:`figure_view` copies out of a :class:`partial_servo.pipeline.RunRecord` the arrays and the
few scenario fields that :mod:`partial_servo.report.plotting`'s run figures read, into
:class:`FigureView`: numpy arrays, numbers, strings and ``SimpleNamespace`` objects with the
record's own attribute names (``view.scenario.task.maths.pose_labels``), so the plotting code
reads a view as it reads a record. A view pickles without pydrake or the package's maths and
scenario modules, so a process that has imported only matplotlib can draw it
(:class:`partial_servo.report.figure_writer.FigureProcess`, which starts before the simulation).

This module imports neither matplotlib nor pydrake.
"""

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np


@dataclass
class FigureView:
    """The record's per-step arrays (one row per step j, as :class:`partial_servo.pipeline.RunRecord`),
    ``steps``, ``converged``, ``extra`` ({name: (n,) array}), ``summary`` (the task's own
    entries) and ``scenario``: a namespace of ``camera_angles``, ``moving_camera``,
    ``controller.lam``, ``policy.name``, ``policy.switch_period``, ``stop.eps``,
    ``stop.max_steps`` and ``task.maths`` (its
    ``pose_labels``, ``error_labels``, ``pose_size``, ``position_size`` and ``subtasks``: their
    names)."""

    scenario: SimpleNamespace
    step: np.ndarray
    pose_error: np.ndarray
    theta: np.ndarray
    image_error: np.ndarray
    valid: np.ndarray
    converged: bool
    steps: int
    extra: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)


def _scenario_view(scenario):
    maths = scenario.task.maths
    return SimpleNamespace(
        camera_angles=[float(angle) for angle in scenario.camera_angles],
        moving_camera=bool(scenario.moving_camera),
        controller=SimpleNamespace(lam=float(scenario.controller.lam)),
        policy=SimpleNamespace(name=str(scenario.policy.name), switch_period=int(scenario.policy.switch_period)),
        stop=SimpleNamespace(eps=float(scenario.stop.eps), max_steps=int(scenario.stop.max_steps)),
        task=SimpleNamespace(
            maths=SimpleNamespace(
                pose_labels=tuple(maths.pose_labels),
                error_labels=tuple(maths.error_labels),
                pose_size=int(maths.pose_size),
                position_size=int(maths.position_size),
                subtasks=tuple(subtask.name for subtask in maths.subtasks),
            )
        ),
    )


def figure_view(record):
    """The :class:`FigureView` of ``record`` (a RunRecord; a FigureView is returned as it is)."""
    if isinstance(record, FigureView):
        return record
    return FigureView(
        scenario=_scenario_view(record.scenario),
        step=np.asarray(record.step),
        pose_error=np.asarray(record.pose_error),
        theta=np.asarray(record.theta),
        image_error=np.asarray(record.image_error),
        valid=np.asarray(record.valid),
        converged=bool(record.converged),
        steps=int(record.steps),
        extra={name: np.asarray(values) for name, values in record.extra.items()},
        summary=dict(record.summary),
    )
