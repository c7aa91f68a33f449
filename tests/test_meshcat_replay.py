"""Meshcat: live mode binds to localhost; --record writes a replay that renders in Chromium."""

import os
import shutil
import subprocess

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.cli import _parser, main
from partial_servo.report.meshcat import make_meshcat

CHROMIUM = shutil.which("chromium")
LOOPBACK = ("localhost", "127.0.0.1", "::1")


def _listening_addresses(port):
    """The local addresses of the TCP sockets listening on ``port`` (Linux /proc/net/tcp*)."""
    addresses = []
    for table, _width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        if not os.path.exists(table):
            continue
        with open(table, encoding="ascii") as stream:
            for line in stream.readlines()[1:]:
                fields = line.split()
                address, local_port = fields[1].split(":")
                if int(local_port, 16) == port and fields[3] == "0A":  # 0A: LISTEN
                    addresses.append(address)
    return addresses


def _is_loopback(hex_address):
    if len(hex_address) == 8:  # IPv4, little-endian bytes
        return bytes.fromhex(hex_address)[::-1][0] == 127
    return hex_address in (
        "00000000000000000000000001000000",  # ::1
        "0000000000000000FFFF00000100007F",
    )  # ::ffff:127.0.0.1


def test_meshcat_binds_to_localhost_by_default():
    # The command line's default host, through the project's own Meshcat factory.
    host = _parser().parse_args(["simulate", scenario_path("rod_insertion.yaml")]).meshcat_host
    assert host in LOOPBACK, f"the CLI's default --meshcat-host is {host!r}, not a loopback interface"
    meshcat = make_meshcat(host)
    assert meshcat.web_url().startswith("http://localhost:")
    if not os.path.exists("/proc/net/tcp"):
        pytest.skip("no /proc/net/tcp to read the bound interface from")
    addresses = _listening_addresses(meshcat.port())
    assert addresses, f"nothing listens on Meshcat's port {meshcat.port()}"
    assert all(_is_loopback(address) for address in addresses), addresses


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay")
    html = out / "replay.html"
    assert (
        main(["simulate", scenario_path("rod_insertion.yaml"), "--set", "stop.max_steps=6", "--record", str(html)]) == 0
    )
    return html


def test_record_writes_a_self_contained_replay(replay):
    text = replay.read_text()
    assert replay.stat().st_size > 500_000
    assert "<html" in text.lower() and "animation" in text.lower()


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="no chromium on PATH to open the replay headless (Debian: "
    "chromium; CI installs it, `make chromium` as root)",
)
def test_the_replay_renders_in_headless_chromium(replay, tmp_path):
    shot = tmp_path / "shot.png"
    command = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--window-size=800,600",
        "--virtual-time-budget=8000",
        f"--screenshot={shot}",
        replay.as_uri(),
    ]
    subprocess.run(command, capture_output=True, timeout=180, check=False)
    assert shot.exists(), "chromium wrote no screenshot"
    import matplotlib.image

    image = matplotlib.image.imread(shot)[:, :, :3]
    # Not a blank page: the scene's objects differ from the background.
    background = np.median(image.reshape(-1, 3), axis=0)
    different = np.mean(np.abs(image - background).sum(axis=2) > 0.15)
    assert different > 0.005, f"only {different:.4f} of the screenshot differs from the background"
    # And there are many colours (the arm's greys, the blue platter and pipe, the red rod).
    assert np.any(image[:, :, 2] > image[:, :, 0] + 0.2)
