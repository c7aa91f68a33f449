"""The notebooks run top to bottom (short mode) and are committed without outputs."""

import glob
import os
import re

import nbformat
import pytest
from nbclient import NotebookClient

from conftest import ROOT

NOTEBOOKS = sorted(glob.glob(os.path.join(ROOT, "notebooks", "*.ipynb")))


def test_there_are_notebooks():
    assert NOTEBOOKS


@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_notebook_is_committed_without_outputs(path):
    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        if cell.cell_type == "code":
            assert not cell.outputs and cell.execution_count is None


@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_notebook_executes_in_short_mode(path, monkeypatch):
    monkeypatch.setenv("PARTIAL_SERVO_SHORT", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    if os.environ.get("PYTHONPATH"):  # the kernel starts in notebooks/: a relative entry (src) would miss
        monkeypatch.setenv(
            "PYTHONPATH", os.pathsep.join(map(os.path.abspath, os.environ["PYTHONPATH"].split(os.pathsep)))
        )
    notebook = nbformat.read(path, as_version=4)
    NotebookClient(
        notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": os.path.dirname(path)}}
    ).execute()
    text = "\n".join(
        output.get("text", "") for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs
    )
    assert "Traceback" not in text
    # The figures are Figure objects (no pyplot state): each figure cell shows its figure.
    images = [
        output
        for cell in notebook.cells
        if cell.cell_type == "code"
        for output in cell.outputs
        if "image/png" in output.get("data", {})
    ]
    assert (
        len(images)
        >= {
            "01_point_2d.ipynb": 5,
            "02_stability.ipynb": 3,
            "03_rod_insertion.ipynb": 3,
            "04_your_own_controller.ipynb": 3,
        }[os.path.basename(path)]
    )
    if os.path.basename(path) == "01_point_2d.ipynb":
        assert "converged: True" in text
        assert "converged: False" in text  # the static camera
    if os.path.basename(path) == "03_rod_insertion.ipynb":
        assert "Meshcat: http://localhost:" in text and "image error fell: True" in text
    if os.path.basename(path) == "02_stability.ipynb":
        assert "IsDifferenceEquationSystem: True" in text
        assert "static converged: False" in text and "time_sharing converged: True" in text
    if os.path.basename(path) == "04_your_own_controller.ipynb":
        assert "adaptive_gain  largest_hidden  converged: True" in text
        # Drake linearised the user's controller: 1 - lam_goal on the observed directions.
        assert "adaptive_gain  |eig A| at the goal: [0.4 0.4 0.4 1.  1. ]" in text
        # The campaign's workers imported the notebook's module; every run of every variant converged.
        assert "the workers import: ['my_servo']" in text and "16 runs on 2 workers" in text
        assert re.findall(r"converged (\d+) / (\d+)", text) == [("4", "4")] * 4
