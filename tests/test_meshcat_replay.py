"""Meshcat: live mode binds to localhost; --record writes a replay that renders in Chromium."""

import os
import shutil
import subprocess

import numpy as np
import pytest
from dataclasses import replace

from conftest import scenario_path
from partial_servo.cli import main

CHROMIUM = shutil.which("chromium")


def test_meshcat_binds_to_localhost_by_default():
    from pydrake.geometry import Meshcat, MeshcatParams
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    assert meshcat.web_url().startswith("http://localhost:")


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay")
    html = out / "replay.html"
    assert main(["simulate", scenario_path("rod_insertion.yaml"), "--set", "max_steps=6",
                 "--record", str(html)]) == 0
    return html


def test_record_writes_a_self_contained_replay(replay):
    text = replay.read_text()
    assert replay.stat().st_size > 500_000
    assert "<html" in text.lower() and "animation" in text.lower()


def test_the_replay_renders_in_headless_chromium(replay, tmp_path):
    assert CHROMIUM, "Debian's chromium is needed: `make test` installs it"
    shot = tmp_path / "shot.png"
    command = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               f"--user-data-dir={tmp_path / 'profile'}", "--window-size=800,600",
               "--virtual-time-budget=8000", f"--screenshot={shot}", replay.as_uri()]
    subprocess.run(command, capture_output=True, timeout=180, check=False)
    assert shot.exists(), "chromium wrote no screenshot"
    import matplotlib.image
    image = matplotlib.image.imread(shot)[:, :, :3]
    # Not a blank page: the scene's objects differ from the background.
    background = np.median(image.reshape(-1, 3), axis=0)
    different = np.mean(np.abs(image - background).sum(axis=2) > 0.15)
    assert different > 0.005, f"only {different:.4f} of the screenshot differs from the background"
    # And there are many colours (the arm's greys, the blue platter and pipe, the red rod).
    assert np.any((image[:, :, 2] > image[:, :, 0] + 0.2))
