"""The scenario reference: every ``--set`` path that the loader accepts, with its type, default,
allowed values, unit, the kinds of task that use it and what it means.

Built from the code, so that it cannot drift from it: the paths are the loader's own
(:func:`partial_servo.scenario.loading.accepted_paths` of each registered kind of task), the
types and defaults are the dataclasses', and the meaning, unit and range of each key are its
field's metadata (:func:`partial_servo.scenario.keys.key`) or, for Drake's configs, the table
:data:`partial_servo.scenario.drake_configs.DRAKE_KEYS` and Drake's own docstrings. The
documentation site writes :func:`markdown` as its page "Scenario reference" (``make docs``);
``tests/test_docs.py`` compares the paths with what the loader accepts.
"""

import dataclasses
import inspect
import math
import re
import typing
from dataclasses import dataclass

import numpy as np

from partial_servo.scenario.drake_configs import DRAKE_KEYS
from partial_servo.scenario.loading import accepted_paths
from partial_servo.scenario.registry import controllers, task_kinds
from partial_servo.scenario.schema import Scenario


@dataclass(frozen=True)
class Key:
    """One ``--set`` path of the reference.

    Attributes:
        path: the dotted path (``camera.theta0``).
        type: its YAML type in words (``float``, ``list of float``).
        default: the default value as YAML text.
        allowed: the range (``(0, 2)``) or the allowed values, or empty.
        unit: the unit, or empty.
        doc: what the key means (Markdown).
        tasks: the names of the kinds of task whose scenarios accept it.
    """

    path: str
    type: str
    default: str
    allowed: str
    unit: str
    doc: str
    tasks: tuple


def type_name(kind):
    """An annotation in words: ``float``, ``list of float``, ``float or null``."""
    if kind is np.ndarray:
        return "list of float"
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (list, typing.List):
        inner = type_name(args[0]) if args else "any"
        return f"list of {inner.replace('list of ', 'lists of ')}"
    if origin is typing.Union or (origin is not None and type(None) in args):
        names = [type_name(arg) for arg in args if arg is not type(None)]
        return " or ".join(names) + (" or null" if type(None) in args else "")
    return getattr(kind, "__name__", str(kind))


def value_text(value):
    """A default value as YAML text (floats to 6 significant digits)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    if isinstance(value, (list, tuple)):
        if value and (hasattr(value[0], "__fields__") or dataclasses.is_dataclass(value[0])):
            return f"{len(value)} entries (the shipped cell's: models/arm6_station.yaml)"  # a list of blocks
        return "[" + ", ".join(value_text(item) for item in value) + "]"
    if isinstance(value, str):
        return value if value else '""'
    if value is None:
        return "null"
    return str(value)


def _drake_doc(schema, name):
    """The first paragraph of Drake's docstring of a config's field ('' when it has none)."""
    text = getattr(getattr(schema, name, None), "__doc__", None) or ""
    if text.lstrip().startswith("(self)"):  # a bare signature, no description
        return ""
    paragraph = " ".join(text.strip().split("\n\n")[0].replace("\u2237", "::").split())
    return paragraph.split(". ")[0].rstrip(".") + "."  # its first sentence


def field_info(schema, name):
    """{doc, unit, range, choices} of one field of a block (a dataclass) or of Drake's config."""
    if dataclasses.is_dataclass(schema):
        metadata = {f.name: f.metadata for f in dataclasses.fields(schema)}[name]
        return {key: metadata.get(key) or "" for key in ("doc", "unit", "range")} | {"choices": metadata.get("choices")}
    own = DRAKE_KEYS.get(schema.__name__, {}).get(name, {})
    doc = own.get("doc") or _drake_doc(schema, name) or f"Drake's `{schema.__name__}.{name}`."
    return {"doc": doc, "unit": own.get("unit", ""), "range": own.get("range", ""), "choices": own.get("choices")}


def _choices(choices, task):
    """The allowed values of a key as a tuple (a callable gets the task block if it takes one)."""
    if callable(choices):
        choices = choices(task) if inspect.signature(choices).parameters else choices()
    return tuple(choices or ())


def allowed_text(info, task):
    """The range (a callable gets the task block: a range that depends on the task), else the
    allowed values as Markdown text."""
    if info["range"]:
        return info["range"](task) if callable(info["range"]) else info["range"]
    return ", ".join(f"`{value_text(value)}`" for value in _choices(info["choices"], task))


def value_at(scenario, path):
    """The value at a dotted path (``camera.theta0``) of ``scenario``."""
    value = scenario
    for part in path.split("."):
        value = getattr(value, part)
    return value


def keys_of(kind):
    """Every key a scenario of the task kind ``kind`` (a TaskKind) accepts, as :class:`Key`."""
    task = kind.block()
    scenario = Scenario(task=task)
    keys = []
    for path, (schema, name, field_type) in accepted_paths(kind.block).items():
        info = field_info(schema, name)
        keys.append(
            Key(
                path=path,
                type=type_name(field_type),
                default=value_text(value_at(scenario, path)),
                allowed=allowed_text(info, task),
                unit=info["unit"],
                doc=info["doc"],
                tasks=(kind.name,),
            )
        )
    return keys


def _position(path, order):
    """Where a shared key comes in the schema: (its block's index, its field's index)."""
    block, _, name = path.partition(".")
    schema = {f.name: f.type for f in dataclasses.fields(Scenario)}[block]
    fields = dataclasses.fields(schema) if dataclasses.is_dataclass(schema) else schema.__fields__
    names = [f.name for f in fields]
    return order.index(block), names.index(name) if name in names else len(names)


def reference():
    """Every accepted path: the shared blocks' keys once, with every kind of task that accepts
    them (values that differ by task, such as ``policy.first_subtask``'s, are named per task),
    then each kind's ``task.*`` keys."""
    shared, own = {}, []
    for kind in task_kinds().values():
        for key in keys_of(kind):
            if key.path.startswith("task."):
                own.append(key)
            elif key.path not in shared:
                shared[key.path] = (key, {key.allowed: [kind.name]})
            else:
                first, allowed = shared[key.path]
                allowed.setdefault(key.allowed, []).append(kind.name)
                shared[key.path] = (dataclasses.replace(first, tasks=first.tasks + (kind.name,)), allowed)
    merged = []
    order = [f.name for f in dataclasses.fields(Scenario)]
    for key, allowed in sorted(shared.values(), key=lambda item: _position(item[0].path, order)):
        if len(allowed) > 1:
            text = "; ".join(f"{', '.join(names)}: {values or 'any'}" for values, names in allowed.items())
            key = dataclasses.replace(key, allowed=text)
        merged.append(key)
    return merged + own


def _myst(text):
    """reStructuredText roles of a docstring (:class:`x`) as MyST's ({class}`x`)."""
    return re.sub(r":(\w+(?::\w+)?):`", r"{\1}`", text)


def _cell(text):
    return str(text).replace("|", "\\|") or " "


def _table(keys, with_tasks, every_task):
    head = ["key", "type", "default", "allowed", "unit"] + (["tasks"] if with_tasks else []) + ["meaning"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key in keys:
        tasks = "all" if set(key.tasks) == set(every_task) else ", ".join(key.tasks)
        row = [f"`{key.path}`", key.type, f"`{key.default}`", key.allowed, key.unit]
        row += ([tasks] if with_tasks else []) + [key.doc]
        lines.append("| " + " | ".join(_cell(item) for item in row) + " |")
    return lines


def markdown():
    """The reference as one Markdown page (MyST), a table per block and per kind of task."""
    kinds = task_kinds()
    keys = reference()
    lines = [
        "# Scenario reference",
        "",
        "Every key below is accepted in a scenario file and as `--set PATH=VALUE` (VALUE is YAML) in "
        "the scenarios of the kinds of task it names; a key that a task does not use is refused with "
        "the reason. This page is generated from the code when the documentation is built "
        "(`partial_servo.scenario.reference`): the paths are the loader's own, the types and defaults "
        "the dataclasses', the meaning, unit and range each field's (SI units: metres, radians, "
        "seconds; focal lengths and image errors in pixels). A block's path (`controller`) also takes "
        "a mapping of its keys.",
        "",
        "## The kinds of task",
        "",
        "| tag | task | pose error P (`task.p0`) | blocks and keys it does not use |",
        "|---|---|---|---|",
    ]
    for kind in kinds.values():
        task = kind.block()
        skipped = ", ".join(f"`{path}`" for path in kind.not_applicable) or "none"
        lines.append(f"| `{kind.tag}` | {task.label} | ({', '.join(task.maths.pose_labels)}) | {skipped} |")
    lines += ["", "The values of `controller.name`:", ""]
    lines += [f"- `{name}`: {c.description or 'a registered controller'}" for name, c in controllers().items()]
    blocks = [f.name for f in dataclasses.fields(Scenario) if f.name != "task"]
    for block in blocks:
        lines += ["", f"## {block}", ""]
        lines += _table([k for k in keys if k.path.split(".")[0] == block], True, kinds)
    for kind in kinds.values():
        lines += ["", f"## task: {kind.tag}", "", _myst((inspect.getdoc(kind.block) or "").split("\n\n")[0]), ""]
        lines += _table([k for k in keys if k.path.startswith("task.") and k.tasks == (kind.name,)], False, kinds)
    return "\n".join(lines) + "\n"
