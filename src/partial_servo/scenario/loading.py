"""Loading scenario files and overrides, with one-line errors; validated variants.

Loading is Drake's ``yaml_load_typed`` twice, as in ``examples/hardware_sim``: the file, then the
command-line overrides with ``defaults=`` the loaded scenario. An override ``KEY=VALUE`` uses a
dotted path (``controller.lam=0.5``; VALUE is YAML). Overrides into the task are written with
the loaded task's own tag (``task: !RodTask {p0: [...]}``): without it ``yaml_load_typed``
silently picks the union's first alternative and drops the file's other task fields.

Before the typed load, the keys of the file and of the overrides are walked against the schema,
so that an unknown key is named with its full path and a suggestion (today's path for a flat
name of the earlier schema, or the closest valid path). A key given twice in one mapping (which
YAML loaders silently resolve to the last value) is refused with its line, and a key set to
null is named as unset.
"""

import copy
import dataclasses
import difflib
import os
import textwrap
from typing import Any

import yaml
from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load, yaml_load_typed

from partial_servo.scenario.checks import ScenarioError
from partial_servo.scenario.ranges import validated
from partial_servo.scenario.registry import kind_of, task_kinds
from partial_servo.scenario.schema import Scenario


def tags() -> dict[str, type]:
    """{YAML tag: task block} of every registered kind of task."""
    return {kind.tag: kind.block for kind in task_kinds().values()}


def _resolve_field_types(schema):
    """A block whose fields are Drake types imported on first use binds them now (the cell's)."""
    resolve = getattr(schema, "resolve_field_types", None)
    if dataclasses.is_dataclass(schema) and resolve is not None:
        resolve()


# The flat keys of the earlier schema, and where they live now.
RENAMED = {
    "lam": "controller.lam",
    "rank_tolerance": "controller.rank_tolerance",
    "p0": "task.p0",
    "camera_step": "camera.step",
    "theta0": "camera.theta0",
    "r": "camera.r",
    "f": "camera.f",
    "measurement": "camera.measurement",
    "pixel_noise": "camera.pixel_noise",
    "seed": "camera.seed",
    "axis_offset": "camera.axis_offset",
    "period": "camera.period",
    "policy": "policy.name",
    "first_direction": "policy.first_direction",
    "switch_period": "policy.switch_period",
    "first_subtask": "policy.first_subtask",
    "eps": "stop.eps",
    "position_tolerance": "stop.eps",
    "angle_tolerance_deg": "stop.angle_tolerance_deg",
    "max_steps": "stop.max_steps",
    "plant_time_step": "task.plant.time_step",
    "aligned_px": "task.alignment.px",
    "aligned_slope": "task.alignment.slope",
    "aligned_steps": "task.alignment.steps",
    "aligned_span": "task.alignment.span",
}


def one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def _check_duplicate_keys(text, where):
    """A key given twice in one mapping of the YAML ``text``: ScenarioError naming it and its line.

    Composes the node tree with PyYAML (no construction: the task's tags need no constructor);
    text PyYAML cannot compose is left to the loader's own error."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return
    stack, seen_nodes = [root], set()
    while stack:
        node = stack.pop()
        if node is None or id(node) in seen_nodes:
            continue
        seen_nodes.add(id(node))
        if isinstance(node, yaml.MappingNode):
            keys = {}
            for key, value in node.value:
                if isinstance(key, yaml.ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
                    if key.value in keys:
                        raise ScenarioError(
                            f"{where}: duplicate key {key.value!r} at line {key.start_mark.line + 1} "
                            f"(first given at line {keys[key.value] + 1})"
                        )
                    keys[key.value] = key.start_mark.line
                stack.extend((key, value))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)


def _is_empty(text):
    """Nothing but blank lines, comments and document markers."""
    return all(
        not line.strip() or line.lstrip().startswith("#") or line.strip() in ("---", "...")
        for line in text.splitlines()
    )


def _plain(value):
    """Python values for YAML: numpy scalars and arrays, also inside lists, become floats/lists."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def read_text(path: str | os.PathLike, kind: str) -> str:
    """The text of a YAML ``kind`` file ("scenario", "campaign"); ScenarioError if unreadable."""
    try:
        with open(path, encoding="utf-8") as stream:
            return stream.read()
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a text (UTF-8) file; a {kind} is a YAML file") from None
    except OSError as error:
        raise ScenarioError(f"cannot read {kind} file {path}: {error.strerror}{_nearest_file(path)}") from None


def _nearest_file(path):
    """``; did you mean 'FOLDER/NAME.yaml'?`` for a missing file whose folder holds a YAML file
    of a near name (``rod3d.yaml``: ``rod_3d.yaml``), else ``""``."""
    folder, name = os.path.split(path)
    try:
        names = [other for other in os.listdir(folder or ".") if other.endswith((".yaml", ".yml"))]
    except OSError:
        return ""
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    return f"; did you mean {os.path.join(folder, close[0])!r}?" if close and close[0] != name else ""


def read_yaml(path, kind, needs):
    """(text, data) of a YAML ``kind`` file ("scenario", "campaign"), its tags kept as ``_tag``;
    ScenarioError, one line, for a file that cannot be read, is empty (``needs`` says what it
    needs), gives a key twice, or is not YAML."""
    text = read_text(path, kind)
    return text, parse_yaml(text, path, needs)


def parse_yaml(text, where, needs):
    """The data of a YAML text (its tags kept as ``_tag``); ScenarioError, one line naming
    ``where`` (a file's path), for an empty text (``needs`` says what it needs), a key given
    twice, or text that is not YAML."""
    if _is_empty(text):
        raise ScenarioError(f"{where}: the file is empty; {needs}")
    _check_duplicate_keys(text, where)
    try:
        return yaml_load(data=text)
    except Exception as error:  # the yaml parser's errors are RuntimeError
        raise ScenarioError(f"{where}: not valid YAML: {one_line(error)}") from None


def _nested(dotted_key, value):
    data = value
    for part in reversed(dotted_key.split(".")):
        data = {part: data}
    return data


def _merge(into, data):
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def parse_overrides(overrides: list[str] | None) -> dict[str, Any]:
    """["a.b=1", "task.p0=[7,7]"] -> nested dict; VALUE parsed as YAML."""
    data: dict[str, Any] = {}
    for item in overrides or []:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise ScenarioError(f"override {item!r} is not KEY=VALUE (KEY a dotted path such as controller.lam)")
        _check_duplicate_keys(f"value: {text}", f"override {item!r}")
        try:
            value = yaml_load(data=f"value: {text}")["value"]
        except Exception as error:  # the yaml parser's errors are RuntimeError
            raise ScenarioError(f"override {item!r}: cannot parse the value: {one_line(error)}") from None
        _merge(data, _nested(key, value))
    return data


def _fields_of(schema):
    """{name: type} of a dataclass or of one of Drake's config structs; None for a leaf type."""
    _resolve_field_types(schema)
    if dataclasses.is_dataclass(schema):
        return {f.name: f.type for f in dataclasses.fields(schema)}
    if hasattr(schema, "__fields__"):
        return {f.name: f.type for f in schema.__fields__}
    return None


def _valid_paths(schema, prefix=""):
    """Every dotted path of a schema (for suggestions)."""
    paths = []
    for name, kind in (_fields_of(schema) or {}).items():
        path = f"{prefix}{name}"
        paths.append(path)
        if _fields_of(kind) is not None:
            paths.extend(_valid_paths(kind, path + "."))
    return paths


def accepted_paths(task_type: type) -> dict[str, tuple]:
    """Every key that a scenario of the task ``task_type`` (its block class) accepts, in a file
    or as ``--set PATH=VALUE``: {dotted path: (schema, field name, type)} of each leaf (a key
    whose value is not a block of keys), in the schema's order.

    The loader's own walk (:func:`_fields_of`, as :func:`_check_keys` does) less the task
    kind's ``not_applicable`` paths and blocks (refused by :func:`_check_applicable`); a block's
    path (``controller``) also takes a mapping of its keys. The scenario reference
    (:mod:`partial_servo.scenario.reference`) lists these paths.
    """
    refused = tuple(kind_of(task_type).not_applicable)
    paths = {}

    def walk(schema, prefix):
        for name, kind in _fields_of(schema).items():
            path = f"{prefix}{name}"
            kind = task_type if path == "task" else kind
            if any(path == other or path.startswith(other + ".") for other in refused):
                continue
            if _fields_of(kind) is None:
                paths[path] = (schema, name, kind)
            else:
                walk(kind, path + ".")

    walk(Scenario, "")
    return paths


def _suggest(path, valid):
    leaf = path.split(".")[-1]
    renamed = RENAMED.get(path) or RENAMED.get(leaf)
    if renamed:
        return f"; it is now {renamed!r}"
    close = difflib.get_close_matches(path, valid, n=1, cutoff=0.6)
    close = close or [p for p in valid if p.split(".")[-1] == leaf][:1]
    if not close:  # a leaf's near name anywhere (``lambda``: ``controller.lam``)
        leaves = {}
        for other in valid:
            leaves.setdefault(other.split(".")[-1], other)
        near = difflib.get_close_matches(leaf, list(leaves), n=1, cutoff=0.6)
        close = [leaves[near[0]]] if near else []
    return f"; did you mean {close[0]!r}?" if close else ""


def _check_keys(data, schema, where, task_type, prefix=""):
    """Unknown keys and non-mappings where a block is expected, named by their dotted path."""
    fields = _fields_of(schema)
    for key, value in data.items():
        if key == "_tag":
            continue
        path = f"{prefix}{key}"
        if key not in fields:
            valid = _valid_paths(Scenario) + [f"task.{p}" for p in _valid_paths(task_type)]
            raise ScenarioError(f"{where}: unknown key {path!r}{_suggest(path, valid)}")
        kind = task_type if path == "task" else fields[key]
        if _fields_of(kind) is not None:
            if not isinstance(value, dict):
                raise ScenarioError(
                    f"{where}: {path!r} must be a mapping of its keys ({', '.join(_fields_of(kind))}); got {value!r}"
                )
            _check_keys(value, kind, where, task_type, path + ".")


def _check_applicable(data, task_type, where):
    """A key that the task does not use is an error, not silently ignored."""
    for path, reason in kind_of(task_type).not_applicable.items():
        node = data
        for part in path.split("."):
            if not isinstance(node, dict) or part not in node:
                break
            node = node[part]
        else:
            article = "an" if task_type.__name__[0] in "AEIOU" else "a"
            raise ScenarioError(f"{where}: {path} does not apply to {article} {task_type.__name__} scenario: {reason}")


def _leaves(data, prefix=""):
    for key, value in data.items():
        if key == "_tag":
            continue
        if isinstance(value, dict) and value:
            yield from _leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def _yaml_text(data, task_tag):
    """YAML of a nested dict whose ``task`` entry is written with ``task_tag``."""
    data = dict(data)
    task = data.pop("task", None)
    text = yaml_dump(data) if data else ""
    if task is not None:
        task = {k: v for k, v in task.items() if k != "_tag"}
        body = textwrap.indent(yaml_dump(task), "  ") if task else " {}"
        text += f"task: {task_tag}\n{body}" if task else f"task: {task_tag}{body}\n"
    return text


def _typed_load(data, task_tag, defaults, where):
    """yaml_load_typed of ``data`` onto ``defaults``; a failure names the offending key."""
    try:
        return yaml_load_typed(schema=Scenario, data=_yaml_text(data, task_tag), defaults=defaults)
    except Exception as error:
        message = one_line(error)
        for path, value in _leaves(data):
            try:
                yaml_load_typed(schema=Scenario, data=_yaml_text(_nested(path, value), task_tag), defaults=defaults)
            except Exception as key_error:
                message = f"key {path!r}: {one_line(key_error)}"
                if value is None:  # yaml_load_typed's own error is a TypeError about NoneType
                    message = f"{path} must be set (got null)"
                elif isinstance(value, str) and "," in value and "convert string to float" in message:
                    message = f"{path} is a list: write it in brackets, {path}=[{value}] (got the text {value!r})"
                elif not isinstance(value, (list, dict)) and "is not iterable" in message:
                    message = f"{path} is a list: write it in brackets, {path}=[...] (got the single value {value!r})"
                break
        raise ScenarioError(f"{where}: {message}") from None


CAMPAIGN_KEYS = ("scenario", "distributions")


def _task_tag(raw, path):
    task = raw.get("task")
    known = tags()
    tags_text = ", ".join(known)
    if task is None and all(key in raw for key in CAMPAIGN_KEYS):
        raise ScenarioError(
            f"{path}: this is a campaign file (scenario, trials, distributions), not a scenario: "
            f"run it with 'partial-servo campaign {path}'"
        )
    if not isinstance(task, dict) or task.get("_tag") not in known:
        why = ""
        tag = task.get("_tag") if isinstance(task, dict) else None
        if tag:
            close = difflib.get_close_matches(tag.lower(), [name.lower() for name in known], n=1, cutoff=0.6)
            match = [name for name in known if close and name.lower() == close[0]]
            why = f"; {tag!r} is not one" + (f" (did you mean {match[0]!r}?)" if match else "")
        raise ScenarioError(
            f"{path}: 'task' must be a tagged mapping, one of {tags_text}{why} "
            f"(e.g. 'task: !RodTask {{p0: [0.05, 0.1, -0.06, 0.3, -0.2]}}')"
        )
    return task["_tag"]


def _check_task_kind(task, tag, path):
    """Task keys that the tagged kind lacks but another kind has all of: the tag is the wrong
    one (``!PointTask`` on a rod's file), said so rather than as an unknown key."""
    names = {kind: {f.name for f in dataclasses.fields(block)} for kind, block in tags().items()}
    keys = [key for key in task if key != "_tag"]
    foreign = [key for key in keys if key not in names[tag]]
    fits = sorted((len(names[other]), other) for other in names if other != tag and set(keys) <= names[other])
    if not foreign or not fits:
        return
    best, *others = [other for _, other in fits]
    also = f"; also {', '.join(others)}" if others else ""
    shown = ", ".join(map(repr, foreign[:4])) + (f" and {len(foreign) - 4} more" if len(foreign) > 4 else "")
    raise ScenarioError(
        f"{path}: the task's keys {shown} belong to task kind {best[1:]} (tag {best}{also}), not to "
        f"{tag[1:]} (the file's tag {tag}): give the task the tag of its kind"
    )


def load_scenario(path: str | os.PathLike, overrides: list[str] | None = None) -> Scenario:
    """Load a scenario file, apply ``KEY=VALUE`` overrides, validate.

    Args:
        path: YAML file: ``task: !Tag {...}`` and the shared blocks.
        overrides: list of "dotted.key=VALUE" strings.

    Returns:
        A validated :class:`partial_servo.scenario.Scenario`.

    Raises:
        ScenarioError: with a one-line message naming the file or override and the problem.
    """
    _, raw = read_yaml(path, "scenario", SCENARIO_NEEDS)
    return _scenario_of(raw, path, overrides, os.path.dirname(os.path.abspath(path)))


def load_scenario_text(
    text: str, where: str, overrides: list[str] | None = None, folder: str | None = None
) -> Scenario:
    """:func:`load_scenario` of a scenario's YAML text (a campaign's worker gets the base
    scenario's text, not its file); ``where`` names it in the messages; ``folder`` is where its
    relative paths start (the scenario file's folder; default: the working folder)."""
    return _scenario_of(parse_yaml(text, where, SCENARIO_NEEDS), where, overrides, folder or os.getcwd())


SCENARIO_NEEDS = "a scenario needs at least 'task: !Tag {...}' (see diagrams/*.yaml)"


def _scenario_of(raw, path, overrides, folder):
    """The validated Scenario of a scenario file's data ``raw`` (named ``path``) with ``overrides``;
    a task's relative paths (the cell's model folders) start at ``folder``."""
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: expected a mapping of scenario keys")
    tag = _task_tag(raw, path)
    task_type = tags()[tag]
    _check_task_kind(raw["task"], tag, path)
    _check_keys(raw, Scenario, path, task_type)
    _check_applicable(raw, task_type, path)
    # A task may take other defaults for the keys the file gives (the cell: a station block given
    # replaces the shipped station's whole, so that no key of another arm is inherited).
    defaults_for = getattr(task_type, "defaults_for", None)
    task = defaults_for(raw["task"]) if defaults_for is not None else task_type()
    scenario = _typed_load(raw, tag, Scenario(task=task), path)
    override_data = parse_overrides(overrides)
    if override_data:
        task_override = override_data.get("task")
        if isinstance(task_override, dict) and "_tag" in task_override and task_override["_tag"] != tag:
            raise ScenarioError("override: the task's kind cannot be changed; use another scenario file")
        _check_keys(override_data, Scenario, "override", task_type)
        _check_applicable(override_data, task_type, "override")
        scenario = _typed_load(override_data, tag, scenario, "override")
    resolve = getattr(scenario.task, "resolve_paths", None)
    if resolve is not None:
        resolve(folder)
    return validated(scenario, accepted_paths(type(scenario.task)))


def variant(scenario: Scenario, changes: dict[str, Any], check_gain: bool = True, warn: bool = True) -> Scenario:
    """A validated copy of ``scenario`` with ``changes`` {dotted path: value} applied.

    The analysis makes its variants with this (another lam, camera angle, start, calibration):
    each goes through the same path as a ``--set`` override (the keys, whether they apply to the
    task, the types, then the ranges), so a variant is as valid as a file; ``check_gain=False``
    lets lam leave (0, 2) (the cycle study crosses lam = 2 on purpose); ``warn=False`` keeps
    the warnings about runs that cannot converge quiet (a study that makes such variants on
    purpose, the static camera of the cycle study). The original is not changed.
    """
    if not changes:
        return validated(copy.deepcopy(scenario), accepted_paths(type(scenario.task)), check_gain=check_gain, warn=warn)
    data: dict[str, Any] = {}
    for path, value in changes.items():
        _merge(data, _nested(path, _plain(value)))
    tag = kind_of(scenario.task).tag
    _check_keys(data, Scenario, "variant", type(scenario.task))
    _check_applicable(data, type(scenario.task), "variant")
    changed = _typed_load(data, tag, copy.deepcopy(scenario), "variant")
    return validated(changed, accepted_paths(type(changed.task)), check_gain=check_gain, warn=warn)


def scenario_as_dict(scenario: Scenario) -> dict[str, Any]:
    """Plain-JSON dictionary of the fully resolved scenario (the task's kind under ``task.kind``)."""
    _resolve_field_types(type(scenario.task))
    data = yaml_load(data=yaml_dump_typed(scenario))
    data["task"].pop("_tag", None)
    data["task"] = {"kind": kind_of(scenario.task).name, **data["task"]}
    return data
