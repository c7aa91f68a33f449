"""Pictures of the diagrams: Drake's Graphviz description, rendered by Graphviz's ``dot``.

    partial-servo draw diagrams/rod_3d.yaml --out diagrams/rod_3d.svg

Writes the DOT text next to the picture; ``dot`` (Debian's graphviz) renders SVG or PNG by the
file's ending. The DOT text is the same in every run (:func:`stable_dot`), so that a redrawn
picture changes only where the diagram did. Without ``dot`` only the .dot file is written, and
the command fails with a one-line error saying so (exit status 2). Each file is written whole (a
temporary file in its folder, then ``os.replace``).
"""

import logging
import os
import re
import shutil
import subprocess

from partial_servo.files.output_folders import OutputPathError, check_output_file, staged_file
from partial_servo.pipeline import build
from partial_servo.scenario import ScenarioError

_logger = logging.getLogger(__name__)

EXTENSIONS = ("svg", "png", "dot")
# The first line of every .dot file this command writes: a .dot file written beside a picture
# (which the user did not name) replaces only one that begins with it, or with ``force``.
DOT_MARKER = "// written by partial-servo draw"


# Drake's Graphviz names: the diagram ("digraph _14", "subgraph cluster14diagram") and its
# systems ("s15 [...", "s15:y0:e -> s16:u0:w") by their process-wide system ids, a nested
# diagram's exported ports by its id ("subgraph clusters23in", "s23in:0:e -> s16:u0:w");
# SceneGraph's input ports by its source ids ("Source_23_pose"); an edge per connection.
_SYSTEM_ID = re.compile(
    r"^(digraph _|subgraph cluster|subgraph clusters)(\d+)(?=diagram|subsystems|in\b|out\b| )"
    r"|^(s)(\d+)(?=[ :]|in\b|out\b|in:|out:)|(-> s)(\d+)(?=:|in:|out:)",
    re.MULTILINE,
)
_SOURCE_ID = re.compile(r"\bSource_(\d+)_")
_EDGE = re.compile(r"^s(\d+)(in|out)?:[uy]?(\d+):[a-z]+ -> s(\d+)(in|out)?:[uy]?(\d+):[a-z]+( \[[^\]]*\])?;?$")


def _edge_key(edge):
    """An edge line's sort key: (source id, its ports' side, port, destination id, side, port)."""
    a, a_side, a_port, b, b_side, b_port, _ = _EDGE.match(edge).groups()
    return (int(a), a_side or "", int(a_port), int(b), b_side or "", int(b_port))


def stable_dot(text):
    """Drake's ``GetGraphvizString`` text made the same for the same diagram in any process: the
    system ids renumbered 0, 1, ... in order of first appearance (the diagram, then its systems
    in their order), SceneGraph's source ids likewise, and each run of edge lines sorted by
    (source system, output port, destination system, input port) (Drake lists them in the order
    of the systems' addresses in memory)."""
    ids, sources = {}, {}

    def system(match):
        prefix = match.group(1) or match.group(3) or match.group(5)
        number = match.group(2) or match.group(4) or match.group(6)
        return prefix + str(ids.setdefault(number, len(ids)))

    text = _SYSTEM_ID.sub(system, text)
    text = _SOURCE_ID.sub(lambda match: f"Source_{sources.setdefault(match.group(1), len(sources))}_", text)
    lines, edges = [], []
    for line in text.split("\n") + [None]:
        if line is not None and _EDGE.match(line):
            edges.append(line)
            continue
        lines.extend(sorted(edges, key=_edge_key))
        edges = []
        if line is not None:
            lines.append(line)
    return "\n".join(lines)


def build_for_drawing(scenario):
    """The diagram a scenario simulates (:func:`partial_servo.pipeline.build`; the cell's
    without Meshcat)."""
    return build(scenario).diagram


def picture_paths(out_path):
    """(picture's extension, .dot path) of ``out_path``; ScenarioError for another ending."""
    extension = os.path.splitext(out_path)[1].lower().lstrip(".")
    if extension not in EXTENSIONS:
        raise ScenarioError(f"--out {out_path!r}: the picture must end in .svg, .png or .dot")
    return extension, os.path.splitext(out_path)[0] + ".dot"


def _written_by_draw(path):
    try:
        with open(path, encoding="utf-8", errors="replace") as stream:
            return stream.readline().rstrip("\n") == DOT_MARKER
    except OSError:
        return False


def check_draw_paths(out_path, force=False):
    """Refuse, before the diagram is built, a bad picture path or ending, or a .dot file beside
    the picture that this command did not write (without ``force``): OutputPathError."""
    _, dot_path = picture_paths(out_path)
    check_output_file(out_path)
    if dot_path != out_path:
        check_output_file(dot_path, "--out (its .dot file)")
        if os.path.lexists(dot_path) and not force and not _written_by_draw(dot_path):
            raise OutputPathError(
                f"--out {out_path}: its .dot file {dot_path} exists and was not written by "
                "partial-servo draw; move it, or add --force to replace it"
            )


def draw(scenario, out_path, max_depth=2, force=False):
    """Write ``out_path`` (.svg or .png) and its .dot source; return the paths written. The
    .dot file begins with :data:`DOT_MARKER`, then :func:`stable_dot` of Drake's description.

    Raises:
        ScenarioError: a bad path or ending, or a .dot file in the way (before the diagram is
            built; :func:`check_draw_paths`); Graphviz's ``dot`` missing (after the .dot file is
            written) or failing.
    """
    extension, dot_path = picture_paths(out_path)
    check_draw_paths(out_path, force=force)
    dot = shutil.which("dot") if extension != "dot" else None
    dot_text = f"{DOT_MARKER}\n" + stable_dot(build_for_drawing(scenario).GetGraphvizString(max_depth=max_depth))
    written = [dot_path]
    with staged_file(dot_path) as dot_temp:
        with open(dot_temp, "w", encoding="utf-8") as stream:
            stream.write(dot_text)
        if extension != "dot" and dot is not None:
            with staged_file(out_path) as picture_temp:
                result = subprocess.run(
                    [dot, f"-T{extension}", dot_temp, "-o", picture_temp], capture_output=True, text=True
                )
                if result.returncode != 0:
                    detail = " ".join((result.stderr or "").split()) or f"exit status {result.returncode}"
                    raise ScenarioError(f"Graphviz's dot could not render {out_path}: {detail}")
            written.append(out_path)
    if extension != "dot" and dot is None:
        raise ScenarioError(
            f"Graphviz's dot is not installed (Debian: apt install graphviz); wrote only "
            f"{dot_path} (--out a .dot file draws only the description)"
        )
    return written
