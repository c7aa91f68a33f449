"""``partial-servo keys [FILE]``: the ``--set`` paths a scenario accepts, with its value, the
default, the unit and the allowed range or values, as the scenario reference of the
documentation site lists them (:mod:`partial_servo.scenario.reference`)."""

import os
import sys


def key_rows(scenario=None) -> list:
    """[(path, value, default, unit, allowed)] of every key of ``scenario``'s kind of task (its
    own values), or of every registered kind (``scenario`` None: value = default)."""
    from partial_servo.scenario.reference import keys_of, reference, value_at, value_text

    if scenario is None:
        return [(key.path, key.default, key.default, key.unit, key.allowed) for key in reference()]
    return [
        (key.path, value_text(value_at(scenario, key.path)), key.default, key.unit, key.allowed)
        for key in keys_of(scenario.kind)
    ]


def _shorten(text, width):
    return text if len(text) <= width else text[: width - 3] + "..."


def keys(args):
    """Print the keys of ``args.scenario`` (with ``args.overrides``), or of every kind of task."""
    from partial_servo.scenario import load_scenario

    scenario = load_scenario(args.scenario, args.overrides) if args.scenario else None
    rows = key_rows(scenario)
    header = ("path", "value" if scenario is not None else "default", "default", "unit", "allowed")
    table = [header] + [tuple(_shorten(str(cell).replace("`", ""), 40) for cell in row) for row in rows]
    if scenario is None:  # value is the default: one column
        table = [(row[0], row[1], row[3], row[4]) for row in table]
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]))]
    lines = []
    if scenario is not None:
        lines.append(
            f"# {args.scenario}: {scenario.kind.tag}, {len(rows)} keys (their meaning: the scenario reference)"
        )
    lines += ["  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() for row in table]
    try:
        sys.stdout.write("\n".join(lines) + "\n")
        sys.stdout.flush()
    except BrokenPipeError:  # a reader that stopped early (| head): what it took was enough
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return 0
