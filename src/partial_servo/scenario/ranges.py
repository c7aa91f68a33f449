"""Every number of a scenario inside its key's declared range, checked before the blocks' own
checks (:mod:`partial_servo.scenario.keys`: a range per key, for a list each entry's).

A value far out of what the task can mean (``1e308``) is then named by its range in one line,
rather than run into an overflow, an unmeasurable start, a silent ``max_steps`` or a failure
inside Drake."""

import dataclasses
import math

import numpy as np

from partial_servo.scenario.checks import ScenarioError
from partial_servo.scenario.drake_configs import DRAKE_KEYS
from partial_servo.scenario.keys import inside, numbers_of, parse_bounds


def _declared_range(schema, name, task):
    """The range text of a field of a block (its ``key``'s, a callable given the task) or of
    Drake's config (:data:`partial_servo.scenario.drake_configs.DRAKE_KEYS`); "" where none."""
    if dataclasses.is_dataclass(schema):
        declared = schema.__dataclass_fields__[name].metadata.get("range") or ""
    else:
        declared = DRAKE_KEYS.get(schema.__name__, {}).get(name, {}).get("range", "")
    return declared(task) if callable(declared) else declared


def check_ranges(scenario, paths, check_gain=True):
    """Every number of ``scenario`` inside its key's declared interval (for a list, each entry;
    :mod:`partial_servo.scenario.keys`): a :class:`ScenarioError` naming the key otherwise.
    ``paths``: {dotted path: (block, field name, type)} of the scenario's kind of task (the
    loader's ``accepted_paths``).
    ``check_gain=False`` leaves ``controller.lam`` to the caller (a study of gains past 2)."""
    for path, (schema, name, _) in paths.items():
        if path == "controller.lam" and not check_gain:
            continue
        text = _declared_range(schema, name, scenario.task)
        bounds = parse_bounds(text)
        if bounds is None:
            continue
        node = scenario
        for part in path.split("."):
            node = getattr(node, part, None)
        for value in numbers_of(node):
            if not inside(value, bounds):
                each = " (each entry)" if isinstance(node, (list, tuple)) else ""
                finite = "" if math.isfinite(value) else " be a finite number and"
                raise ScenarioError(f"{path} must{finite} lie in {text}{each}; got {value!r}")
    return scenario


def validated(scenario, paths, **options):
    """Every value inside its declared range (:func:`check_ranges`), then the blocks' own checks
    (``scenario.validate(**options)``), which may so assume each value physical: a value far out
    of its range (``1e308``) is named by its range, not by an overflow, an unmeasurable start or a
    traceback in a check."""
    check_ranges(scenario, paths, options.get("check_gain", True))
    try:
        return scenario.validate(**options)
    except ScenarioError:
        raise
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as error:
        raise ScenarioError(f"the scenario could not be checked: {type(error).__name__}: {error}") from None
