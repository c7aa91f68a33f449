"""The documentation site's own Sphinx extension.

Before the pages are read (``builder-inited``) it writes, into ``docs/_generated/`` (git-ignored):

- ``scenario_reference.md``: :func:`partial_servo.scenario.reference.markdown`, every ``--set``
  path the loader accepts, generated from the code at each build so that it cannot drift;
- ``outputs_reference.md``: :func:`partial_servo.report.outputs_reference.markdown`, every key
  of ``summary.json`` and column of ``trajectory.csv`` and ``results.csv``;
- ``notebooks/*.ipynb``: copies of ``notebooks/*.ipynb`` (Sphinx reads only its source folder),
  every notebook there, so that a new one joins the site by itself.

A file is rewritten only when its content changed. While autodoc reads the docstrings it

- appends a scenario block's keys (a dataclass whose fields carry
  :func:`partial_servo.scenario.keys.key` metadata) to its class's docstring, from that metadata;
- escapes the ``|`` of norms (``|E|``), which reStructuredText would read as substitutions;
- shows a Drake system of this package (``@TemplateSystem.define``) under its public name
  (``TurntableCamera``, not ``TurntableCamera_[float]``'s generated name), with the arguments of
  its ``_construct`` and without the scalar conversions Drake adds to every system, and renders
  Drake's ``.. pydrake_system::`` port lists as text.
"""

import dataclasses
import importlib
import inspect
import pathlib
import pkgutil
import re

import yaml
from docutils import nodes
from docutils.parsers.rst import Directive

DOCS = pathlib.Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
GENERATED = DOCS / "_generated"


def _write(path, data):
    """Write ``data`` (bytes) to ``path`` unless it already holds them (Sphinx rereads a file
    whose modification time changed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_bytes() != data:
        path.write_bytes(data)


def generate(app=None):
    """Write the scenario and outputs references and copy the notebooks into docs/_generated/."""
    from partial_servo.report import outputs_reference
    from partial_servo.scenario import reference

    _write(GENERATED / "scenario_reference.md", reference.markdown().encode("utf-8"))
    _write(GENERATED / "outputs_reference.md", outputs_reference.markdown().encode("utf-8"))
    notebooks = GENERATED / "notebooks"
    sources = sorted((ROOT / "notebooks").glob("*.ipynb"))
    for source in sources:
        _write(notebooks / source.name, source.read_bytes())
    for stale in set(notebooks.glob("*.ipynb")) - {notebooks / source.name for source in sources}:
        stale.unlink()


def _rst(text):
    """A key's Markdown description as reStructuredText: `code` as ``code``, * escaped (and |
    by :func:`escape_bars`)."""
    parts = re.split(r"`([^`]+)`", text)
    return "".join(
        f"``{part}``" if index % 2 else part.replace("\\", "\\\\").replace("*", "\\*")
        for index, part in enumerate(parts)
    )


def block_keys(app, what, name, obj, options, lines):
    """autodoc-process-docstring: a scenario block's keys, appended to its class docstring."""
    if what != "class" or not dataclasses.is_dataclass(obj):
        return
    fields = [f for f in dataclasses.fields(obj) if "doc" in f.metadata]
    if not fields:
        return
    from partial_servo.scenario.reference import allowed_text, field_info, value_text

    lines += ["", "Keys (every ``--set`` path: :doc:`/_generated/scenario_reference`):", ""]
    for f in fields:
        info = field_info(obj, f.name)
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        facts = [f"default ``{value_text(default)}``"]
        choices = info["choices"]
        by_task = (callable(choices) and inspect.signature(choices).parameters) or callable(info["range"])
        # (values or a range per kind of task: the scenario reference has them, not here)
        allowed = "" if by_task else allowed_text(info, None)
        facts += [f"allowed {_rst(allowed)}"] if allowed else []
        facts += [f"unit {info['unit']}"] if info["unit"] else []
        lines.append(f"- ``{f.name}`` ({', '.join(facts)}): {_rst(info['doc'])}")
    lines.append("")


def escape_bars(app, what, name, obj, options, lines):
    """autodoc-process-docstring: ``|x|`` (a norm) as text, outside ``literals`` and literal
    blocks (lines after one ending in ``::``, indented)."""
    literal_indent = None
    for index, line in enumerate(lines):
        indent = len(line) - len(line.lstrip())
        if literal_indent is not None and (not line.strip() or indent > literal_indent):
            continue
        literal_indent = indent if line.rstrip().endswith("::") else None
        parts = re.split(r"(``[^`]*``)", line)
        lines[index] = "".join(part if part.startswith("``") else part.replace("|", "\\|") for part in parts)


TEMPLATE_MARK = "\U0001d4e3"  # the first character of Drake's instantiation names (TurntableCamera_𝓣float𝓤)


def name_drake_systems(app=None):
    """Give each float instantiation of this package's Drake systems its public name (the docs
    build's process only: nothing simulates here)."""
    import partial_servo

    for info in pkgutil.walk_packages(partial_servo.__path__, "partial_servo."):
        if not info.name.startswith(("partial_servo.systems", "partial_servo.cell")):
            continue
        module = importlib.import_module(info.name)
        for attribute, value in vars(module).items():
            if isinstance(value, type) and TEMPLATE_MARK in value.__name__ and TEMPLATE_MARK not in attribute:
                if not attribute.endswith("_") and value.__module__ == module.__name__:
                    value.__name__ = value.__qualname__ = attribute


def skip_drake_members(app, what, name, obj, skip, options):
    """autodoc-skip-member: instantiation names, and the members Drake adds to a system."""
    if TEMPLATE_MARK in name:
        return True
    if what == "class" and callable(obj) and not (getattr(obj, "__module__", "") or "").startswith("partial_servo"):
        return True
    return None


def construct_signature(app, what, name, obj, options, signature, return_annotation):
    """autodoc-process-signature: a Drake system's arguments are its ``_construct``'s."""
    construct = getattr(obj, "_construct", None) if what == "class" else None
    if construct is None:
        return None
    parameters = [p for key, p in inspect.signature(construct).parameters.items() if key not in ("self", "converter")]
    return str(inspect.Signature(parameters)), return_annotation


def system_block_html(spec):
    """Drake's picture of a system as HTML: a box with its name, the input ports on its left
    with arrows into it, the output ports on its right with arrows out (``spec``: the YAML of
    Drake's ``.. pydrake_system::``: name, input_ports, output_ports)."""
    import html

    def ports(names, arrow_after):
        cells = "".join(
            f'<tr><td class="ps-port ps-{"in" if arrow_after else "out"}">'
            + (f"{html.escape(str(n))}&nbsp;&#8594;" if arrow_after else f"&#8594;&nbsp;{html.escape(str(n))}")
            + "</td></tr>"
            for n in names
        )
        return f'<table class="ps-ports">{cells}</table>'

    name = html.escape(str(spec.get("name", "")))
    return (
        '<table class="pydrake-system"><tr>'
        f'<td class="ps-side">{ports(spec.get("input_ports") or [], True)}</td>'
        f'<td class="ps-name">{name}</td>'
        f'<td class="ps-side">{ports(spec.get("output_ports") or [], False)}</td>'
        "</tr></table>"
    )




class PydrakeSystem(Directive):
    """Drake's ``.. pydrake_system::`` (a YAML of the system's name and ports), drawn as Drake's
    documentation draws a system (:func:`system_block_html`); as a line of text in other builders."""

    has_content = True

    def run(self):
        spec = yaml.safe_load("\n".join(self.content)) or {}
        text = [
            f"{title}: {', '.join(map(str, spec[key]))}."
            for key, title in (("input_ports", "Inputs"), ("output_ports", "Outputs"))
            if spec.get(key)
        ]
        from sphinx import addnodes

        other = addnodes.only(expr="not html")
        other += nodes.paragraph(text=" ".join(text) or spec.get("name", ""))
        return [nodes.raw("", system_block_html(spec), format="html"), other]


def setup(app):
    app.connect("builder-inited", generate)
    app.add_css_file("pydrake_system.css")  # docs/_static/: the systems' pictures
    app.connect("builder-inited", name_drake_systems)
    app.connect("autodoc-process-docstring", block_keys)
    app.connect("autodoc-process-docstring", escape_bars)
    app.connect("autodoc-skip-member", skip_drake_members)
    app.connect("autodoc-process-signature", construct_signature)
    app.add_directive("pydrake_system", PydrakeSystem)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
