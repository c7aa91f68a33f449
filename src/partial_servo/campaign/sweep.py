"""Run one scenario over several values of one key (paper Figs. 4 and 5)."""

import logging

import numpy as np
from tqdm import tqdm

from partial_servo.pipeline import run
from partial_servo.scenario import ScenarioError, kind_of, load_scenario, task_kinds

_logger = logging.getLogger(__name__)

# The rows of paper Fig. 5 (fig5.png), drawn when the swept key is FIG5_PARAM: at most
# FIG5_MOST_ROWS of the swept values (the paper's FIG5_LAMBDAS when they were all swept).
FIG5_PARAM = "controller.lam"
FIG5_LAMBDAS = (0.95, 0.5, 0.2, 0.05)
FIG5_MOST_ROWS = 4


# The most values one sweep runs (each a simulation); more is refused before any is made.
MAX_SWEEP_VALUES = 10_000

# Sweeps of at most this many values check every value's scenario before the first run; longer
# ones check the first, the last, the smallest and the largest (the schema's ranges are
# intervals), and load the others as they run.
CHECK_ALL_UP_TO = 100


def parse_values(text):
    """ "a,b,c" or "start:stop:step" (stop included when on the grid) -> list of floats.

    Raises:
        ScenarioError: not numbers, not finite, an empty or backward range, or more than
            MAX_SWEEP_VALUES values (counted from the range before any list is built).
    """
    text = text.strip()
    try:
        if ":" in text:
            parts = [float(part) for part in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not all(np.isfinite(parts)):
                raise ScenarioError(f"--values {text!r}: start, stop and step must be finite numbers")
            if step <= 0.0 or stop < start:
                raise ScenarioError(f"--values {text!r}: need start <= stop and step > 0")
            count = np.floor((stop - start) / step + 1e-9) + 1
            if not np.isfinite(count) or count > MAX_SWEEP_VALUES:
                raise ScenarioError(
                    f"--values {text!r}: {count:.3g} values; a sweep runs at most "
                    f"{MAX_SWEEP_VALUES} (a larger step or a shorter range)"
                )
            return [round(start + i * step, 12) for i in range(int(count))]
        parts = [part for part in text.split(",") if part.strip()]
        if len(parts) > MAX_SWEEP_VALUES:
            raise ScenarioError(f"--values: {len(parts)} values; a sweep runs at most {MAX_SWEEP_VALUES}")
        values = [float(part) for part in parts]
        if not all(np.isfinite(values)):
            raise ScenarioError(f"--values {text!r}: the values must be finite numbers")
        return values
    except ScenarioError:
        raise
    except ValueError:
        raise ScenarioError(f"--values {text!r}: expected a comma list or start:stop:step of numbers") from None


def _refuse_slow(scenario):
    kind = kind_of(scenario.task)
    if not kind.sweep:
        able = ", ".join(name for name, other in task_kinds().items() if other.sweep)
        raise ScenarioError(
            f"sweep runs the quick scenarios ({able}); "
            f"simulate the {scenario.task.label} ({kind.name}) one scenario at a time"
        )


def run_sweep(path, param, values, overrides=None, progress=True):
    """Run the scenario at ``path`` for each value of ``param``; return the run records.

    Args:
        path: scenario file; overrides: its ``KEY=VALUE`` overrides (dotted paths).
        param: the dotted path of the swept key (e.g. ``controller.lam``,
            ``calibration.r_error``); values: its values.

    Raises:
        ScenarioError: no values, a bad key or value, or the robot cell.
    """
    if not values:
        raise ScenarioError("--values: no values given")
    if len(values) > MAX_SWEEP_VALUES:
        raise ScenarioError(f"--values: {len(values)} values; a sweep runs at most {MAX_SWEEP_VALUES}")
    _refuse_slow(load_scenario(path, overrides))

    def scenario_at(value):
        return load_scenario(path, list(overrides or []) + [f"{param}={value!r}"])

    # Check up front what can be checked cheaply; load the rest inside the progress bar.
    if len(values) <= CHECK_ALL_UP_TO:
        checked = {index: scenario_at(value) for index, value in enumerate(values)}
    else:
        ends = {0, len(values) - 1, int(np.argmin(values)), int(np.argmax(values))}
        checked = {index: scenario_at(values[index]) for index in sorted(ends)}
    records = []
    for index, value in enumerate(tqdm(values, desc=f"sweep {param}", disable=not progress)):
        scenario = checked.pop(index, None) or scenario_at(value)
        records.append(run(scenario))
    return records


def fig5_rows(values, most=FIG5_MOST_ROWS, preferred=FIG5_LAMBDAS):
    """The indices of the swept ``values`` that fig5.png draws, one row each, in the sweep's order.

    All of them when there are at most ``most`` distinct values; else the ``preferred`` ones (the
    paper's lambdas) when every one of them was swept, else ``most`` values spread evenly over the
    sorted distinct values (the smallest and the largest among them). A value swept twice is drawn
    once (its first run). Every index points into ``values``: a row is always a run of sweep.csv.
    """
    values = [float(value) for value in values]
    first = {}
    for index, value in enumerate(values):
        first.setdefault(value, index)
    distinct = sorted(first)
    if len(distinct) <= most:
        chosen = distinct
    else:
        chosen = [next((v for v in distinct if np.isclose(v, p, rtol=0.0, atol=1e-9)), None) for p in preferred]
        if None in chosen or len(preferred) > most:
            picks = np.unique(np.round(np.linspace(0, len(distinct) - 1, most)).astype(int))
            chosen = [distinct[i] for i in picks]
    return sorted(first[value] for value in chosen)


def run_fig5_rows(path, overrides=None, lambdas=FIG5_LAMBDAS):
    """New runs at the paper's Fig. 5 gains: one per lambda (``controller.lam``). ``sweep``
    draws fig5.png from its own runs instead (:func:`fig5_rows`)."""
    _refuse_slow(load_scenario(path, overrides))
    return [run(load_scenario(path, list(overrides or []) + [f"{FIG5_PARAM}={lam!r}"])) for lam in lambdas]
