"""Pictures of the diagrams: Drake's Graphviz description, rendered by Graphviz's ``dot``.

    partial-servo draw diagrams/rod_3d.yaml --out diagrams/rod_3d.svg

Writes the DOT text next to the picture; ``dot`` (Debian's graphviz) renders SVG or PNG by the
file's ending. Without ``dot`` only the .dot file is written, and the command says so.
"""

import logging
import os
import shutil
import subprocess

from partial_servo.pipeline import build
from partial_servo.scenario import ScenarioError

_logger = logging.getLogger(__name__)


def build_for_drawing(scenario):
    """The diagram a scenario simulates (:func:`partial_servo.pipeline.build`; the cell's
    without Meshcat)."""
    return build(scenario).diagram


def draw(scenario, out_path, max_depth=1):
    """Write ``out_path`` (.svg or .png) and its .dot source; return the paths written."""
    extension = os.path.splitext(out_path)[1].lower().lstrip(".")
    if extension not in ("svg", "png", "dot"):
        raise ScenarioError(f"--out {out_path!r}: the picture must end in .svg, .png or .dot")
    dot_text = build_for_drawing(scenario).GetGraphvizString(max_depth=max_depth)
    folder = os.path.dirname(os.path.abspath(out_path))
    os.makedirs(folder, exist_ok=True)
    dot_path = os.path.splitext(out_path)[0] + ".dot"
    with open(dot_path, "w", encoding="utf-8") as stream:
        stream.write(dot_text)
    written = [dot_path]
    if extension != "dot":
        dot = shutil.which("dot")
        if dot is None:
            _logger.warning("Graphviz's dot is not installed (Debian: graphviz); wrote only %s", dot_path)
            return written
        subprocess.run([dot, f"-T{extension}", dot_path, "-o", out_path], check=True, capture_output=True)
        written.append(out_path)
    return written
