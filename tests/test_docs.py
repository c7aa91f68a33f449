"""The documentation built from the code: the scenario reference lists exactly the ``--set``
paths that the loader accepts, each described, with ranges and allowed values that the loader
enforces; the README's key table names real keys; and the site builds without a warning (where
Sphinx is installed: the [docs] extra, ``make docs``)."""

import dataclasses
import glob
import importlib.util
import inspect
import json
import math
import os
import re
import subprocess
import sys

import pytest

from conftest import DIAGRAMS, ROOT
from partial_servo.scenario import ScenarioError, load_scenario, scenario_as_dict, task_kinds
from partial_servo.scenario.keys import parse_bounds, parse_range
from partial_servo.scenario.loading import accepted_paths
from partial_servo.scenario.reference import _choices, field_info, keys_of, markdown, reference
from partial_servo.scenario.schema import Scenario

KINDS = sorted(task_kinds())


def scenario_file(kind, tmp_path):
    """The first of diagrams/*.yaml of the task kind, else (a plugin's kind) one of its defaults."""
    for path in sorted(glob.glob(os.path.join(DIAGRAMS, "*.yaml"))):
        with open(path, encoding="utf-8") as stream:
            if re.search(rf"^task:\s*{re.escape(kind.tag)}\b", stream.read(), re.MULTILINE):
                return path
    path = tmp_path / f"{kind.name}.yaml"
    path.write_text(f"task: {kind.tag} {{}}\n", encoding="utf-8")
    return str(path)


def leaves(data, prefix=""):
    for key, value in data.items():
        if isinstance(value, dict) and value:
            yield from leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def loader_accepts(path, key, value):
    """Whether the real loader takes ``--set key=value`` on the file at ``path``."""
    try:
        load_scenario(path, [f"{key}={json.dumps(value)}"])
    except ScenarioError as error:
        return str(error)
    return None


@pytest.mark.parametrize("name", KINDS)
def test_the_reference_lists_every_path_the_loader_accepts_and_no_other(name, tmp_path):
    """Every leaf of the fully resolved scenario (Drake's yaml_dump_typed of it), set to its own
    value through the real loader: the ones it takes are the reference's paths for this kind;
    the others are refused as not applying to the task. An optional key left unset (null, which
    the dump leaves out: the cell's ``task.station.camera``) is set to null."""
    kind = task_kinds()[name]
    path = scenario_file(kind, tmp_path)
    data = scenario_as_dict(load_scenario(path))
    assert data["task"].pop("kind") == name
    accepted = set()
    unset = [(key.path, None) for key in reference() if name in key.tasks and key.default == "null"]
    for key, value in [*leaves(data), *unset]:
        error = loader_accepts(path, key, value)
        if error is None:
            accepted.add(key)
        else:
            assert "does not apply" in error, (key, error)
    listed = {key.path for key in reference() if name in key.tasks}
    assert listed == accepted
    assert listed == set(accepted_paths(kind.block))
    assert len(accepted) >= 15


def test_every_key_is_described_and_typed():
    keys = reference()
    assert keys
    for key in keys:
        assert key.doc.strip() and key.type and key.default, key
        assert key.tasks, key
        if key.allowed and key.allowed[0] in "([":
            assert parse_range(key.allowed) is not None or "task." in key.allowed, key


NUMERIC_TYPES = ("float", "int", "list of float", "list of int", "list of lists of float", "float or null")


def test_every_number_has_a_finite_physical_range():
    """Issue 35: a value such as 1e308 must be refused by its range, not run into an overflow or a
    silent failure; so every number a scenario holds has a finite interval, or one that names
    another key (``(task.rod_radius, task.outer_radius)``), or a set of allowed values."""
    open_ended = []
    for key in reference():
        if key.type not in NUMERIC_TYPES or key.path == "task.occlusion.pattern":  # rows of 0/1, checked
            continue
        interval = re.search(r"[\[(][^\[\]()]*,[^\[\]()]*[\])]", key.allowed or "")
        bounds = parse_bounds(interval.group(0)) if interval else None
        if bounds is None:
            if not (key.allowed and ("camera." in key.allowed or "`" in key.allowed)):
                open_ended.append((key.path, key.allowed))
        elif all(bound is None for bound in bounds[:2]):  # both bounds name other keys: theirs are finite
            continue
        elif any(bound is not None and math.isinf(bound) for bound in bounds[:2]):
            open_ended.append((key.path, key.allowed))
    assert not open_ended, open_ended


SWEPT_FILES = ("rod_3d.yaml", "point_2d_fewest_looks.yaml", "rod_insertion.yaml", "ibvs_4points.yaml")


@pytest.mark.parametrize("name", SWEPT_FILES)
def test_absurd_numbers_for_every_path_are_refused_in_one_line(name):
    """The issue's sweep: 1e308 and -1e308 (and a list of them, where the key is a list) for
    every numeric ``--set`` path of four scenario files are each refused by the loader, in one
    line naming the key, before anything runs."""
    path = os.path.join(DIAGRAMS, name)
    scenario = load_scenario(path)
    kind = scenario.kind
    checked = 0
    for key in keys_of(kind):
        if key.type not in NUMERIC_TYPES:
            continue
        node = scenario
        for part in key.path.split("."):
            node = getattr(node, part)
        for huge in (1e308, -1e308):
            if isinstance(node, list):
                value = [[huge] * len(row) if isinstance(row, list) else huge for row in node] or [huge]
            else:
                value = huge
            error = loader_accepts(path, key.path, value)
            if error is None and key.allowed.startswith("`"):  # a set of allowed values
                continue
            assert error is not None, (name, key.path, value)
            assert "\n" not in error and (key.path in error or key.path.rpartition(".")[2] in error), (key.path, error)
            checked += 1
    assert checked >= 40


def _blocks(schema, seen):
    for f in dataclasses.fields(schema):
        yield schema, f
        kind = f.type
        if dataclasses.is_dataclass(kind) and kind not in seen:
            seen.add(kind)
            yield from _blocks(kind, seen)


def test_every_field_of_every_block_carries_its_documentation():
    """Each field of the shared blocks and of every registered task block is made with
    scenario.keys.key (the reference's meaning of it)."""
    seen = set()
    schemas = [f.type for f in dataclasses.fields(Scenario) if dataclasses.is_dataclass(f.type)]
    schemas += [kind.block for kind in task_kinds().values()]
    fields = [pair for schema in schemas for pair in _blocks(schema, seen)]
    assert len(fields) > 50
    missing = [f"{schema.__name__}.{f.name}" for schema, f in fields if not f.metadata.get("doc")]
    assert not missing, f"fields without key(doc=...): {missing}"


def test_the_page_shows_every_path():
    page = markdown()
    for key in reference():
        assert f"`{key.path}`" in page
    assert page.startswith("# Scenario reference")


def _checked_keys(tmp_path):
    """(kind's scenario file, path, schema, field name, type) of every key once (a shared key on
    the first kind that takes it), and per kind where the allowed values depend on the task."""
    kinds, done = task_kinds(), set()
    for name in kinds:
        kind = kinds[name]
        path = scenario_file(kind, tmp_path)
        for key, (schema, field_name, _) in accepted_paths(kind.block).items():
            info = field_info(schema, field_name)
            choices = info["choices"]
            per_task = (callable(choices) and bool(inspect.signature(choices).parameters)) or callable(info["range"])
            if key in done and not per_task:
                continue
            done.add(key)
            yield path, key, kind, info, next(k for k in keys_of(kind) if k.path == key)


def _refused_naming(path, key, value):
    error = loader_accepts(path, key, value)
    assert error is not None, f"--set {key}={value!r} was accepted"
    parent, _, leaf = key.rpartition(".")
    assert key in error or (parent in error and leaf in error), (key, value, error)


def test_a_value_just_outside_each_documented_range_is_refused(tmp_path):
    checked = 0
    for path, key, _, info, entry in _checked_keys(tmp_path):
        bounds = parse_range(entry.allowed) if info["range"] else None  # entry: the kind's own range
        if bounds is None:
            continue
        low, high, low_closed, high_closed = bounds
        integer = entry.type == "int"
        for bound, closed, side in ((low, low_closed, -1), (high, high_closed, 1)):
            if math.isinf(bound):
                continue
            step = 1 if integer else max(1e-9, 1e-9 * abs(bound))
            value = bound + side * step if closed else bound
            _refused_naming(path, key, int(value) if integer else value)
            checked += 1
    assert checked >= 40


def test_each_allowed_value_is_accepted_and_another_is_refused(tmp_path):
    checked = 0
    for path, key, kind, info, _ in _checked_keys(tmp_path):
        values = _choices(info["choices"], kind.block())
        if not values:
            continue
        for value in values:
            assert loader_accepts(path, key, value) is None, (key, value)
        if isinstance(values[0], bool):
            other = not values[0]
        elif isinstance(values[0], str):
            other = "no_such_value"
        else:
            other = max(values) + 1.2345
        _refused_naming(path, key, other)
        checked += 1
    assert checked >= 15


def test_the_contract_table_names_only_real_paths():
    with open(os.path.join(ROOT, "docs", "USING.md"), encoding="utf-8") as stream:
        text = stream.read()
    section = text[text.index("## The scenario contract") :]
    section = section[: section.index("\n## ", 1)]
    rows = [line for line in section.splitlines() if line.startswith("| `")]
    named = {path for row in rows for path in re.findall(r"`([a-z_]+(?:\.[a-z_0-9*]+)+)`", row.split("|")[1])}
    assert len(named) >= 20
    paths = {key.path for key in reference()}
    for path in named:
        if path.endswith(".*"):
            assert any(p.startswith(path[:-1]) for p in paths), path
        else:
            assert path in paths, path


@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None, reason="Sphinx is not installed (the [docs] extra)")
def test_the_site_builds_without_a_warning(tmp_path):
    out = tmp_path / "html"
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
    command += ["-d", str(tmp_path / "doctrees"), os.path.join(ROOT, "docs"), str(out)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-4000:]
    page = (out / "_generated" / "scenario_reference.html").read_text(encoding="utf-8")
    for key in reference():
        assert key.path in page
    notebooks = sorted(os.path.basename(p)[:-6] for p in glob.glob(os.path.join(ROOT, "notebooks", "*.ipynb")))
    assert notebooks and all((out / "_generated" / "notebooks" / f"{n}.html").exists() for n in notebooks)
    assert (out / "api" / "scenario.html").exists() and (out / "readme.html").exists()


def _console_blocks(text):
    """[(command, [expected output lines])] of the ``console`` blocks of a Markdown text."""
    runs = []
    for block in re.findall(r"```console\n(.*?)```", text, re.DOTALL):
        for line in block.splitlines():
            if line.startswith("$ "):
                runs.append((line[2:], []))
            elif runs:
                runs[-1][1].append(line)
    return runs


# What differs from machine to machine in a run's log: its wall times.
_TIMES = [
    (re.compile(r"\d+\.\d+ s simulation"), "T s simulation"),
    (re.compile(r"real-time factor \d+\.\d+"), "real-time factor R"),
]


def _masked(line):
    for pattern, text in _TIMES:
        line = pattern.sub(text, line)
    return line


def test_the_readme_is_one_page_and_its_quickstart_prints_what_it_shows(tmp_path):
    """Issue 35: a README of at most 200 lines whose quickstart output is what the commands print
    (the wall times masked), run as a newcomer runs them from the checkout."""
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as stream:
        text = stream.read()
    assert len(text.splitlines()) <= 200
    assert text.splitlines()[3:5] == [
        "make demo    # creates .venv; runs every task on its default scenario into out/",
        "make test    # creates .venv; runs the test suite (CI: .ci/run)",
    ]
    runs = _console_blocks(text)
    assert len(runs) >= 2
    for command, expected in runs:
        words = command.split()
        assert words[0] == ".venv/bin/partial-servo"
        out_at = words.index("--out")
        words[out_at + 1] = str(tmp_path / words[out_at + 1])
        done = subprocess.run(
            [sys.executable, "-m", "partial_servo.cli", *words[1:]], cwd=ROOT, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr
        printed = [line.replace(str(tmp_path) + "/", "") for line in done.stderr.splitlines()]
        assert [_masked(line) for line in printed] == [_masked(line) for line in expected], command


def test_the_readme_and_the_guides_link_to_each_other_and_not_by_code_text():
    """Links, not code text, between the README and the guides (the site resolves them)."""
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as stream:
        readme = stream.read()
    assert not re.findall(r"`docs/[A-Z_]+\.md`", readme)
    guides = sorted(glob.glob(os.path.join(ROOT, "docs", "[A-Z]*.md")))
    for guide in guides:
        name = os.path.basename(guide)
        assert f"](docs/{name})" in readme, name  # every guide is linked from the README
        with open(guide, encoding="utf-8") as stream:
            text = stream.read()
        prose = re.sub(r"```.*?```", "", text, flags=re.DOTALL)
        assert not re.findall(r"`docs/[A-Z_]+\.md`", prose), name
    for target in re.findall(r"\]\((docs/[^)#]+)", readme):
        assert os.path.exists(os.path.join(ROOT, target)), target
