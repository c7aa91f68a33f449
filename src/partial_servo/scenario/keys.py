"""A scenario key's documentation, kept on its field: what it means, its unit, its range or its
allowed values.

Each field of a scenario block is made with :func:`key`, which stores that documentation in the
field's metadata. The scenario reference (:mod:`partial_servo.scenario.reference`, a page of the
documentation site) reads it; the loader enforces every interval written here
(:mod:`partial_servo.scenario.ranges`, before the blocks' own ``validate`` checks), and
``tests/test_docs.py`` checks that a value just outside every range written here is refused by
the loader with a message naming the key, so the two cannot drift apart.

A range is an interval in the usual notation, ``(0, 2)``, ``[0, pi)``, ``[-2pi, 2pi]``, whose
bounds are numbers, ``pi``, ``2pi``, ``inf`` or ``2^32`` (:func:`parse_range`); for a list of
numbers it is the range of each entry. Every number a scenario holds has a finite, physical
range (``tests/test_docs.py``): a value far outside what the task can mean (``1e308``) is refused
by the loader in one line rather than run into an overflow or a silent failure. Any other text
(a range that depends on another key) is shown as written and not checked by the test; an
interval with one bound that names a key has its numeric bound checked (:func:`parse_bounds`).
"""

import functools
import math
import re
from dataclasses import MISSING, field

_INTERVAL = re.compile(r"^([\[(])\s*([^,]+?)\s*,\s*([^,]+?)\s*([\])])$")


def key(default=MISSING, doc="", *, factory=MISSING, unit="", range="", choices=None):
    """A dataclass field with its documentation.

    Args:
        default: the default value (or give ``factory``, a callable making it, for a list).
        doc: what the key means, one or two sentences (Markdown: `code` in single backticks).
        factory: the default's factory (``dataclasses.field``'s ``default_factory``).
        unit: the SI unit or ``px`` (empty where the value is dimensionless or a name).
        range: the allowed interval, e.g. ``(0, 2)`` (see :func:`parse_range`), or a callable of
            the task block that returns it (a range that depends on the kind of task).
        choices: the allowed values: a tuple, or a callable returning them (a registry's names),
            or a callable of the task block (values that depend on the task).

    Returns:
        A ``dataclasses.field`` whose metadata holds ``doc``, ``unit``, ``range`` and ``choices``.
    """
    metadata = {"doc": doc, "unit": unit, "range": range, "choices": choices}
    return field(default=default, default_factory=factory, metadata=metadata)


def _bound(text):
    text = text.strip().replace(" ", "")
    sign = -1.0 if text.startswith("-") else 1.0
    text = text.lstrip("+-")
    if text == "inf":
        return sign * math.inf
    if text.endswith("pi"):  # pi, 2pi
        factor = text[:-2] or "1"
        try:
            return sign * float(factor) * math.pi
        except ValueError:
            return None
    if text == "2^32":
        return sign * 2.0**32
    try:
        return sign * float(text)
    except ValueError:
        return None


@functools.lru_cache(maxsize=512)
def parse_bounds(text):
    """``(low, high, low_closed, high_closed)`` of an interval whose bounds may name other keys
    (``(task.bore_radius, 1]``): such a bound is None; None for text that is no interval."""
    match = _INTERVAL.match(text or "")
    if not match:
        return None
    return _bound(match.group(2)), _bound(match.group(3)), match.group(1) == "[", match.group(4) == "]"


def parse_range(text):
    """``(low, high, low_closed, high_closed)`` of an interval such as ``[0, pi)``; None for text
    that is not an interval of numbers (a range that names another key)."""
    bounds = parse_bounds(text)
    return None if bounds is None or None in bounds[:2] else bounds


def inside(value, bounds):
    """Whether the number ``value`` lies in ``bounds`` (:func:`parse_bounds`' tuple; a bound that
    is None, naming another key, is the checks' own)."""
    low, high, low_closed, high_closed = bounds
    above = low is None or (value >= low if low_closed else value > low)
    below = high is None or (value <= high if high_closed else value < high)
    return above and below and not math.isnan(value)


def numbers_of(value):
    """The numbers of a key's value: itself, or the entries of a list (of lists) of numbers."""
    if isinstance(value, bool):
        return []
    if isinstance(value, (int, float)):
        return [value]
    if isinstance(value, (list, tuple)):
        return [number for entry in value for number in numbers_of(entry)]
    return []
