"""One run of a campaign, as a Dask task: :func:`run_trial` and the outcome columns of its row.

Column ``floor``: the trial's information floor, the fewest looks any estimator could need with
the trial's own scenario (its start, camera angle, noise, calibration prior and step;
:func:`partial_servo.analysis.floor.information_floor`), blank for the tasks the floor does not
cover (all but the kinematic point and rod tasks) and where no number of looks up to
``stop.max_steps`` reaches it.

The trial's warnings (the robot cell's unsettled images, IBVS features lost) go into its row,
column ``warnings``, rather than to the trial process's stderr, where they would name no trial;
the client logs them with the trial and variant (:mod:`partial_servo.campaign.runner`).
"""

import functools
import logging
import math
import threading
import time
from dataclasses import dataclass

from partial_servo.scenario import ScenarioError

# Columns after the drawn paths, in this order. New columns go at the end, before ``warnings``,
# the free text, which stays last (results.csv is read by name and by position); a folder of an
# earlier version, without the columns of LATER_COLUMNS, resumes with them blank.
OUTCOME_COLUMNS = [
    "status",
    "converged",
    "looks",
    "final_position_error",
    "final_angle_error_deg",
    "inserted",
    "jammed",
    "max_contact_force_n",
    "max_axis_offset_mm",
    "wall_s",
    "error",
    "floor",
    "max_wrist_force_n",
    "force_limit_exceeded",
    "joint_limit_failures",
    "min_joint_limit_margin_rad",
    "max_net_contact_force_n",
    "max_single_contact_force_n",
    "warnings",
]
# The columns added since the first version, in the order they came: ``warnings``, ``floor``,
# then the robot cell's wrist force and force limit (issue 21), its joint-limit failures and
# nearest approach to a joint limit (issue 22), its net and largest single contact force (issue 35).
LATER_COLUMNS = (
    "warnings",
    "floor",
    "max_wrist_force_n",
    "force_limit_exceeded",
    "joint_limit_failures",
    "min_joint_limit_margin_rad",
    "max_net_contact_force_n",
    "max_single_contact_force_n",
)
# status: ok (it ran; converged or not), refused (the scenario refused the draw: ScenarioError),
# crash (anything else raised, or the worker was lost too often), nan (a result was not finite).
STATUSES = ("ok", "refused", "crash", "nan")
# warnings: the run's own warnings (the package's loggers), one line each, joined by " | ".
WARNINGS_SEPARATOR = " | "


@dataclass(frozen=True)
class ScenarioSource:
    """A campaign's base scenario as its trials load it: the file's ``text`` and the ``folder``
    its relative paths start from (the robot cell's model folders, ``task.station.package_map``)."""

    text: str
    folder: str = ""


@functools.lru_cache(maxsize=8)
def _base_scenario(source):
    """The base scenario on this worker, loaded once from its text (a :class:`ScenarioSource`, or
    the text alone: its paths from the working folder). The workers of a remote cluster need not
    see the client's scenario file (its models they do); no file is written: a trial process
    killed while it loads leaves nothing behind."""
    from partial_servo.scenario.loading import load_scenario_text

    logging.getLogger("partial_servo").setLevel(logging.WARNING)  # no per-look INFO lines from workers
    if isinstance(source, str):
        source = ScenarioSource(source)
    return load_scenario_text(source.text, "the campaign's base scenario", folder=source.folder or None)


_REUSE = threading.local()


def _diagram_reuse():
    """This thread's :class:`partial_servo.pipeline.DiagramReuse`: a trial process runs one
    trial at a time, but a daemon worker runs its trials in its own threads, and a kept diagram
    must serve one run at a time."""
    reuse = getattr(_REUSE, "reuse", None)
    if reuse is None:
        from partial_servo.pipeline import DiagramReuse

        reuse = _REUSE.reuse = DiagramReuse()
    return reuse


def reuse_key(source, plugins, overrides, scenario):
    """The key under which a trial may reuse the diagram of an earlier one: its base scenario's
    source, the plugins and the overrides other than the task kind's ``resettable`` keys (a
    variant's own); None for a kind that cannot reuse one."""
    from partial_servo.scenario import kind_of

    resettable = kind_of(scenario.task).resettable
    if not resettable:
        return None
    rest = tuple(sorted((path, repr(value)) for path, value in overrides.items() if path not in resettable))
    return (source, tuple(plugins), rest)


def _finite_or_blank(value):
    if value is None:
        return ""
    return value


class TrialWarnings(logging.Handler):
    """The package's warnings logged by this thread while the trial runs (each distinct one
    once, on one line). Attached to the ``partial_servo`` logger; in a trial process it is
    that process's only handler, so a warning is not printed there without its trial."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.thread = threading.get_ident()
        self.messages = []

    def emit(self, record):
        message = " ".join(record.getMessage().split())
        if record.thread == self.thread and message not in self.messages:
            self.messages.append(message)

    def __enter__(self):
        logging.getLogger("partial_servo").addHandler(self)
        return self

    def __exit__(self, *exc):
        logging.getLogger("partial_servo").removeHandler(self)


def trial_floor(scenario):
    """The ``floor`` cell: the information floor's looks, blank where it does not apply or is not
    reached within stop.max_steps; a failure to compute it is logged (the row's ``warnings``), and
    the cell left blank, since the run's own outcome stands."""
    from partial_servo.analysis import floor

    if not floor.applies(scenario):
        return ""
    try:
        looks = floor.information_floor(scenario).looks
    except Exception as error:  # the floor annotates the run: it must not lose the run's outcome
        logging.getLogger(__name__).warning("information floor not computed: %s: %s", type(error).__name__, error)
        return ""
    return "" if looks is None else int(looks)


def run_trial(scenario_text, trial, variant_name, overrides, plugins=()):
    """One run of the campaign (a Dask task): the base scenario (its text, or a
    :class:`ScenarioSource`) with ``overrides``, simulated
    by :func:`partial_servo.pipeline.run` (in the diagram of this process's previous trial where
    only the kind's resettable keys differ: :func:`reuse_key`), after importing the client's ``plugins``
    (:func:`partial_servo.scenario.registry.loaded_plugins`). Never raises: a refused draw or
    an error is returned in the row (``status``, ``error``); the run's warnings are in
    ``warnings`` (blank when none).

    Returns:
        {column: value} for :data:`OUTCOME_COLUMNS` plus trial and variant. ``looks``: the
        look-and-move steps until done (the record's ``steps``), blank when not converged.
        ``final_position_error``: the summary's ``final_position_error_m`` where the task
        reports one (the robot cell: from the insertion goal), else the task's position or
        distance error [m]. ``floor``: :func:`trial_floor` (blank where the run did not run).
        Also ``started_at`` and ``finished_at`` (UNIX time [s], not columns): the session's
        throughput (:func:`partial_servo.campaign.throughput.session_throughput`).
    """
    import numpy as np

    from partial_servo.pipeline import run
    from partial_servo.scenario import variant
    from partial_servo.scenario.registry import load_plugins

    start = time.perf_counter()
    row = {"trial": trial, "variant": variant_name, "status": "ok", "error": "", "started_at": time.time()}
    # The plugins' and the base scenario's own warnings are not this trial's: the client logged
    # them when it loaded the campaign, and a worker (which loads them once) would otherwise give
    # them to its first trial only, so that the column would depend on the scheduling.
    base, failure = None, None
    with TrialWarnings():
        try:
            load_plugins(plugins)
            base = _base_scenario(scenario_text)
        except Exception as error:  # recorded in the row below, as the run's own errors are
            failure = error
    with TrialWarnings() as warned:
        try:
            if failure is not None:
                raise failure
            scenario = variant(base, overrides, warn=False)
            key = reuse_key(scenario_text, plugins, overrides, scenario)
            record = run(scenario, progress=False, reuse=_diagram_reuse().keyed(key))
        except ScenarioError as error:
            row.update(status="refused", error=" ".join(str(error).split()))
        except Exception as error:  # a trial that raises is recorded, not retried
            row.update(crash_row(trial, variant_name, error))
        else:
            errors = {
                name: float(np.asarray(values)[min(record.steps, len(values) - 1)])
                for name, values in record.errors().items()
            }
            summary = record.summary
            position = summary.get("final_position_error_m", errors.get("position", errors.get("distance")))
            row.update(
                converged=bool(record.converged),
                looks=int(record.steps) if record.converged else "",
                final_position_error=position,
                final_angle_error_deg=_finite_or_blank(errors.get("angle_deg")),
                inserted=_finite_or_blank(summary.get("inserted")),
                jammed=_finite_or_blank(summary.get("jammed")),
                max_contact_force_n=_finite_or_blank(summary.get("max_contact_force_n")),
                max_axis_offset_mm=_finite_or_blank(summary.get("max_axis_offset_mm")),
                max_wrist_force_n=_finite_or_blank(summary.get("max_wrist_force_n")),
                force_limit_exceeded=_finite_or_blank(summary.get("force_limit_exceeded")),
                joint_limit_failures=_finite_or_blank(summary.get("joint_limit_failures")),
                min_joint_limit_margin_rad=_finite_or_blank(summary.get("min_joint_limit_margin_rad")),
                max_net_contact_force_n=_finite_or_blank(summary.get("max_net_contact_force_n")),
                max_single_contact_force_n=_finite_or_blank(summary.get("max_single_contact_force_n")),
            )
            row["floor"] = trial_floor(scenario)
            numbers = [v for k, v in row.items() if isinstance(v, float)]
            if not all(math.isfinite(v) for v in numbers):
                row.update(status="nan", error="a result is not finite")
    row["warnings"] = WARNINGS_SEPARATOR.join(warned.messages)
    row["wall_s"] = time.perf_counter() - start
    row["finished_at"] = time.time()
    return row


def run_trials(trial_function, scenario_text, runs, plugins=()):
    """Several runs of a campaign in one Dask task (the runner's chunks): the rows of
    ``trial_function(scenario_text, trial, variant, overrides, plugins)`` for each (trial,
    variant, overrides) of ``runs``, in order. A run that raises gives its crash row (as a task
    that raises did when a task was one run) and the next runs still run."""
    rows = []
    for trial, variant_name, overrides in runs:
        try:
            rows.append(trial_function(scenario_text, trial, variant_name, overrides, plugins))
        except Exception as error:
            rows.append(crash_row(trial, variant_name, error))
    return rows


def crash_row(trial, variant_name, error):
    """The row of a run that raised ``error`` (or whose task erred): status crash, the error
    in one line."""
    return {
        "trial": trial,
        "variant": variant_name,
        "status": "crash",
        "error": f"{type(error).__name__}: {' '.join(str(error).split())}",
    }
