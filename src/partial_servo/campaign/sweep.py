"""Run one scenario over several values of one key (paper Figs. 4 and 5).

The scenario checks' warnings (a static camera, a rank-deficient task) would come once per value
loaded: a sweep says each once, with the number of values it applies to
(:class:`SweepWarnings`); ``-q`` keeps warnings, as everywhere.
"""

import contextlib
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


class SweepWarnings(logging.Filter):
    """Holds back the scenario checks' warnings (logger ``partial_servo.scenario``) while a
    sweep loads its scenarios, and says each distinct one once (:meth:`say`), with the number
    of values it came with. One object may serve several sweeps (a sweep and
    :func:`run_fig5_rows`, in the library): a warning said once is not said again."""

    def __init__(self):
        super().__init__()
        self.values = {}  # message -> the indices of the values whose scenario gave it
        self.said = set()
        self.index = None  # the value being loaded (None: the base scenario)

    def filter(self, record):
        if record.levelno < logging.WARNING:
            return True
        self.values.setdefault(record.getMessage(), set()).add(self.index)
        return False

    @contextlib.contextmanager
    def holding(self):
        """Hold back the scenario logger's warnings inside the block."""
        logger = logging.getLogger("partial_servo.scenario")
        logger.addFilter(self)
        try:
            yield self
        finally:
            logger.removeFilter(self)

    def say(self, param, count, checked=None):
        """Log each warning held back and not said yet, once: ``(at k of the count values of
        param)``; ``checked``: fewer values were loaded so far (a long sweep's up-front checks)."""
        loaded = count if checked is None else min(checked, count)
        tail = f" of {param}" + ("" if loaded == count else f" checked before the runs, of {count}")
        for message, indices in self.values.items():
            if message in self.said:
                continue
            self.said.add(message)
            values = len(indices - {None})
            where = f"at all {loaded} values" if values == loaded else f"at {values} of the {loaded} values"
            where = f"{where}{tail}" if values else "the scenario"
            logging.getLogger("partial_servo.scenario").warning("%s (%s)", message, where)


def _refuse_slow(scenario):
    kind = kind_of(scenario.task)
    if not kind.sweep:
        able = ", ".join(name for name, other in task_kinds().items() if other.sweep)
        raise ScenarioError(
            f"sweep runs the quick scenarios ({able}); "
            f"simulate the {scenario.task.label} ({kind.name}) one scenario at a time"
        )


def _refuse_vector(scenario, param):
    """A sweep sets one number per run: a list-valued key (task.p0) is refused with what to do."""
    node = scenario
    for part in param.split("."):
        node = getattr(node, part, None)
        if node is None:
            return  # not a key of this scenario: the loader names it
    if isinstance(node, (list, tuple)):
        raise ScenarioError(
            f"--param {param} is a vector ({len(node)} numbers, now {list(node)}); a sweep sets one number per "
            f"run, so it sweeps neither the vector nor one of its entries: sweep a number (e.g. controller.lam), "
            f"run each vector with simulate --set '{param}=[...]', or give the vectors to a campaign "
            f"({param}: !Choice {{values: [[...], [...]]}}, diagrams/campaigns/*.yaml)"
        )


def run_sweep(path, param, values, overrides=None, progress=True, warnings=None):
    """Run the scenario at ``path`` for each value of ``param``; return the run records.

    Args:
        path: scenario file; overrides: its ``KEY=VALUE`` overrides (dotted paths).
        param: the dotted path of the swept key (e.g. ``controller.lam``,
            ``calibration.r_error``), a number; values: its values.
        warnings: a :class:`SweepWarnings`, to share with another sweep (default a new one):
            each scenario warning is said once, after the up-front checks.

    Raises:
        ScenarioError: no values, a bad key or value, a key that is a vector, or the robot cell.
    """
    if not values:
        raise ScenarioError("--values: no values given")
    if len(values) > MAX_SWEEP_VALUES:
        raise ScenarioError(f"--values: {len(values)} values; a sweep runs at most {MAX_SWEEP_VALUES}")
    warnings = SweepWarnings() if warnings is None else warnings

    def scenario_at(index):
        warnings.index = index
        return load_scenario(path, list(overrides or []) + [f"{param}={values[index]!r}"])

    with warnings.holding():
        warnings.index = None
        base = load_scenario(path, overrides)
        _refuse_slow(base)
        _refuse_vector(base, param)
        # Check up front what can be checked cheaply; load the rest inside the progress bar.
        if len(values) <= CHECK_ALL_UP_TO:
            checked = {index: scenario_at(index) for index in range(len(values))}
        else:
            ends = {0, len(values) - 1, int(np.argmin(values)), int(np.argmax(values))}
            checked = {index: scenario_at(index) for index in sorted(ends)}
    warnings.say(param, len(values), len(checked))
    records = []
    with warnings.holding():
        for index in tqdm(range(len(values)), desc=f"sweep {param}", disable=not progress):
            scenario = checked.pop(index, None) or scenario_at(index)
            records.append(run(scenario))
    warnings.say(param, len(values))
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


def run_fig5_rows(path, overrides=None, lambdas=FIG5_LAMBDAS, warnings=None):
    """New runs at the paper's Fig. 5 gains: one per lambda (``controller.lam``); ``warnings``: see
    :func:`run_sweep`. ``sweep`` draws fig5.png from its own runs instead (:func:`fig5_rows`)."""
    warnings = SweepWarnings() if warnings is None else warnings
    with warnings.holding():
        warnings.index = None
        _refuse_slow(load_scenario(path, overrides))
        scenarios = []
        for index, lam in enumerate(lambdas):
            warnings.index = index
            scenarios.append(load_scenario(path, list(overrides or []) + [f"{FIG5_PARAM}={lam!r}"]))
    warnings.say(f"{FIG5_PARAM} (Fig. 5's rows)", len(lambdas))
    return [run(scenario) for scenario in scenarios]
