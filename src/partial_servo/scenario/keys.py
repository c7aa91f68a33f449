"""A scenario key's documentation, kept on its field: what it means, its unit, its range or its
allowed values.

Each field of a scenario block is made with :func:`key`, which stores that documentation in the
field's metadata. The scenario reference (:mod:`partial_servo.scenario.reference`, a page of the
documentation site) reads it; the blocks' ``validate`` methods enforce the ranges, and
``tests/test_docs.py`` checks that a value just outside every range written here is refused by
the loader with a message naming the key, so the two cannot drift apart.

A range is an interval in the usual notation, ``(0, 2)``, ``[0, pi)``, ``(0, inf)``, whose
bounds are numbers, ``pi``, ``inf`` or ``2^32`` (:func:`parse_range`); any other text (a range
that depends on another key) is shown as written and not checked by the test.
"""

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
    if text == "pi":
        return sign * math.pi
    if text == "2^32":
        return sign * 2.0**32
    try:
        return sign * float(text)
    except ValueError:
        return None


def parse_range(text):
    """``(low, high, low_closed, high_closed)`` of an interval such as ``[0, pi)``; None for text
    that is not an interval of numbers (a range that names another key)."""
    match = _INTERVAL.match(text or "")
    if not match:
        return None
    low, high = _bound(match.group(2)), _bound(match.group(3))
    if low is None or high is None:
        return None
    return low, high, match.group(1) == "[", match.group(4) == "]"
