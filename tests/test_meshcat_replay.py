"""Meshcat: live mode binds to localhost, waits for a browser, serves the replay until Ctrl-C;
--record writes a replay that renders in Chromium; both open with the camera on the cell."""

import base64
import json
import os
import queue
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import threading
import urllib.request

import numpy as np
import pytest

from conftest import ROOT, scenario_path
from partial_servo.cli import _parser, main
from partial_servo.report.meshcat import make_meshcat, wait_for_browser

CHROMIUM = shutil.which("chromium")
LOOPBACK = ("localhost", "127.0.0.1", "::1")
CELL = scenario_path("rod_insertion.yaml")
# A guard against a hung subprocess or socket, not a timing requirement [s].
HANG_GUARD_S = 300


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


def _screenshot(page, shot, profile):
    """A headless Chromium screenshot (800x600) of ``page`` into ``shot``."""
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
        f"--user-data-dir={profile}",
        "--window-size=800,600",
        # A real-time limit, not --virtual-time-budget: with virtual time, Chromium 156 headless
        # hung on this page about 1 run in 8 with both cores busy (software WebGL's animation
        # loop); with --timeout it drew the scene 10 runs in 10 under the same load.
        "--timeout=8000",
        f"--screenshot={shot}",
        page.as_uri(),
    ]
    # Its own process group, so that a hung Chromium's helper processes go with it.
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        process.wait(timeout=90)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        raise


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="no chromium on PATH to open the replay headless (Debian: "
    "chromium; CI installs it, `make chromium` as root)",
)
def test_the_replay_renders_in_headless_chromium(replay, tmp_path):
    shot = tmp_path / "shot.png"
    # Should headless Chromium still hang (it did with virtual time; see _screenshot), it draws
    # fine when started again: up to three tries, each with a fresh profile and its own guard.
    for attempt in range(3):
        try:
            _screenshot(replay, shot, tmp_path / f"profile{attempt}")
            break
        except subprocess.TimeoutExpired:
            continue
    assert shot.exists(), "chromium wrote no screenshot (it hung three times)"
    import matplotlib.image

    image = matplotlib.image.imread(shot)[:, :, :3]
    # Not a blank page: the scene's objects differ from the background.
    background = np.median(image.reshape(-1, 3), axis=0)
    different = np.mean(np.abs(image - background).sum(axis=2) > 0.15)
    assert different > 0.005, f"only {different:.4f} of the screenshot differs from the background"
    # The camera is on the cell: the blue platter and pipe fill a good part of the view (about
    # 13 %; Drake's default camera showed the cell small in the middle of the floor: 0.6 %), and
    # the red rod is there.
    blue = np.mean(image[:, :, 2] > image[:, :, 0] + 0.2)
    assert blue > 0.04, f"the turntable covers only {blue:.4f} of the view"
    assert np.any(image[:, :, 0] > image[:, :, 2] + 0.3)


# The viewer's camera: in the replay file, and sent to a browser that connects to the live view.


def _three_js(p_W):
    """Drake's z-up world point in three.js's y-up frame (Meshcat's messages)."""
    return [p_W[0], p_W[2], -p_W[1]]


def _expected_view(scenario_file, overrides=()):
    from partial_servo.cell.diagram import meshcat_view
    from partial_servo.cell.model import CellGeometry
    from partial_servo.scenario import load_scenario

    camera, target = meshcat_view(CellGeometry.of(load_scenario(scenario_file, list(overrides))))
    return _three_js(camera), _three_js(target)


def _camera_messages(messages):
    """(the default camera's position, the view target) in Meshcat's messages (the last of each)."""
    position = target = None
    for message in messages:
        if message.get("type") == "set_property" and message.get("path") == "/Cameras/default/rotated/<object>":
            if message.get("property") == "position":
                position = message["value"]
        elif message.get("type") == "set_target":
            target = message["value"]
    return position, target


def test_the_replay_opens_with_the_camera_on_the_cell(replay):
    msgpack = pytest.importorskip("msgpack")  # installed with dask's distributed
    payloads = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', replay.read_text())
    messages = [msgpack.unpackb(base64.b64decode(payload), strict_map_key=False) for payload in payloads]
    position, target = _camera_messages(messages)
    camera, aim = _expected_view(CELL, ["stop.max_steps=6"])
    assert position is not None and target is not None, "the replay sets no camera"
    np.testing.assert_allclose(position, camera, atol=1e-9)
    np.testing.assert_allclose(target, aim, atol=1e-9)
    # In front of the cell (Drake's -y), above the arm's shoulder, about a metre from the target.
    distance = np.linalg.norm(np.subtract(position, target))
    assert position[2] > 0.5 and position[1] > 0.45 and 0.7 < distance < 1.5


class _Lines:
    """A subprocess's text stream read line by line in a thread (a read never hangs the test)."""

    def __init__(self, stream):
        self.seen = []
        self._queue = queue.Queue()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream):
        for line in stream:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def next(self, timeout=HANG_GUARD_S):
        """The next line, None at the end; queue.Empty after ``timeout`` s without one."""
        line = self._queue.get(timeout=timeout)
        if line is not None:
            self.seen.append(line)
        return line

    def until(self, text):
        """Read up to the first line containing ``text``; return it."""
        while True:
            line = self.next()
            assert line is not None, f"the command ended before printing {text!r}: {self.seen}"
            if text in line:
                return line

    def rest(self):
        """The lines up to the end of the stream."""
        lines = []
        while (line := self.next()) is not None:
            lines.append(line)
        return lines


def _start_cli(*args):
    return subprocess.Popen(
        [sys.executable, "-m", "partial_servo.cli", *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        # a shell's background job ignores SIGINT, and Python then keeps ignoring it
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _url_in(line):
    return re.search(r"http://[^\s;]+", line).group(0)


def _websocket(url):
    """A WebSocket connection to Meshcat at ``url`` (the handshake by hand: RFC 6455), as a
    browser makes one; returns (socket, the bytes read past the handshake)."""
    host, port = re.match(r"http://([^:/]+):(\d+)", url).groups()
    connection = socket.create_connection((host, int(port)), timeout=60)
    key = base64.b64encode(os.urandom(16)).decode()
    connection.sendall(
        f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = connection.recv(65536)
        assert chunk, f"Meshcat closed the connection during the handshake: {head!r}"
        head += chunk
    head, rest = head.split(b"\r\n\r\n", 1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return connection, rest


def _messages_until(connection, data, last_type):
    """Meshcat's messages (msgpack in binary WebSocket frames) up to one of ``last_type``."""
    msgpack = pytest.importorskip("msgpack")  # installed with dask's distributed
    messages = []
    while not messages or messages[-1].get("type") != last_type:
        while len(data) < 2 or len(data) < _frame_end(data):
            chunk = connection.recv(1 << 20)
            assert chunk, f"Meshcat closed the connection before a {last_type} message"
            data += chunk
        end = _frame_end(data)
        payload, data = data[_payload_start(data) : end], data[end:]
        try:
            messages.append(msgpack.unpackb(payload, strict_map_key=False))
        except ValueError:  # not one of Meshcat's scene messages
            pass
    return messages


def _payload_start(data):
    size = data[1] & 0x7F
    return 2 + {126: 2, 127: 8}.get(size, 0)


def _frame_end(data):
    """The end of the first (unmasked, server-to-client) frame in ``data``, once its header is in."""
    size = data[1] & 0x7F
    if size == 126:
        size = struct.unpack(">H", data[2:4])[0] if len(data) >= 4 else 1 << 62
    elif size == 127:
        size = struct.unpack(">Q", data[2:10])[0] if len(data) >= 10 else 1 << 62
    return _payload_start(data) + size


def test_live_meshcat_serves_the_replay_after_the_run_until_ctrl_c(tmp_path):
    out, record = tmp_path / "run", tmp_path / "replay.html"
    process = _start_cli(
        "-q",
        "simulate",
        CELL,
        "--set",
        "stop.max_steps=3",
        "--meshcat",
        "--meshcat-wait",
        "none",
        "--out",
        str(out),
        "--record",
        str(record),
    )
    err = _Lines(process.stderr)
    try:
        url = _url_in(err.until("replay with the controls at"))
        # The run is over and its outputs are complete while the replay is served.
        assert process.poll() is None
        summary = json.loads((out / "summary.json").read_text())
        assert summary["steps"] == 3 and sorted(os.listdir(out)) == sorted(
            json.loads((out / "manifest.json").read_text())["files"] + ["manifest.json"]
        )
        assert record.stat().st_size > 500_000
        page = urllib.request.urlopen(url, timeout=60).read().decode("utf-8", "replace")
        assert "meshcat" in page.lower()
        connection, data = _websocket(url)
        with connection:
            position, target = _camera_messages(_messages_until(connection, data, "set_target"))
        camera, aim = _expected_view(CELL, ["stop.max_steps=3"])
        np.testing.assert_allclose(position, camera, atol=1e-9)
        np.testing.assert_allclose(target, aim, atol=1e-9)
        process.send_signal(signal.SIGINT)
        process.wait(timeout=HANG_GUARD_S)
        after = err.rest()
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err.seen
    assert after == ["partial-servo: interrupted"], err.seen
    # -q: the live view's own lines (no Drake "listening" line, no summary).
    assert f"INFO partial_servo.meshcat: Meshcat: {url}" in err.seen
    assert f"INFO partial_servo.meshcat: replay with the controls at {url}; Ctrl-C to stop" in err.seen
    assert not any("listening" in line or "converged" in line for line in err.seen), err.seen


def test_live_meshcat_runs_once_a_browser_has_connected(tmp_path):
    out = tmp_path / "run"
    process = _start_cli(
        "simulate",
        CELL,
        "--set",
        "stop.max_steps=2",
        "--meshcat",
        "--meshcat-serve",
        "0",
        "--no-figures",
        "--out",
        str(out),
    )
    err = _Lines(process.stderr)
    try:
        waiting = err.until("waiting for a browser at")
        # stdin is not a terminal: no Enter route offered, only a browser (or Ctrl-C).
        assert "Enter" not in waiting and "Ctrl-C" in waiting
        # Nothing runs while no browser looks (the whole run is 0.6 s of simulated time).
        with pytest.raises(queue.Empty):
            err.next(timeout=5)
        assert process.poll() is None and not out.exists()
        connection, _ = _websocket(_url_in(waiting))
        with connection:
            lines = err.rest()
            process.wait(timeout=HANG_GUARD_S)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err.seen
    assert "a browser is connected: running the simulation" in lines[0]
    assert any("converged:" in line for line in lines[1:])
    assert (out / "summary.json").exists()


class _FakeMeshcat:
    def __init__(self, connections):
        self._connections = list(connections)

    def GetNumActiveConnections(self):
        return self._connections.pop(0) if len(self._connections) > 1 else self._connections[0]

    def web_url(self):
        return "http://localhost:7000"


def test_the_wait_ends_when_a_browser_connects_or_enter_is_pressed():
    said = []
    assert wait_for_browser(_FakeMeshcat([0, 0, 0, 1]), said.append, poll_s=0.001) == "browser"
    assert said == [
        "waiting for a browser at http://localhost:7000 (Ctrl-C to stop)",
        "a browser is connected: running the simulation",
    ]
    read, write = os.pipe()
    with os.fdopen(read) as enter, os.fdopen(write, "w") as keyboard:
        keyboard.write("\n")
        keyboard.flush()
        said.clear()
        assert wait_for_browser(_FakeMeshcat([0]), said.append, enter=enter, poll_s=0.001) == "enter"
    assert "press Enter to start" in said[0] and said[1] == "Enter pressed: running the simulation"
    said.clear()
    assert wait_for_browser(_FakeMeshcat([1]), said.append) == "browser"
    assert said == ["a browser is connected: running the simulation"]


def test_record_with_quiet_prints_no_meshcat_line(tmp_path):
    record = tmp_path / "replay.html"
    process = _start_cli("-q", "simulate", CELL, "--set", "stop.max_steps=1", "--record", str(record))
    _, err = process.communicate(timeout=HANG_GUARD_S)
    assert process.returncode == 0, err
    assert "Meshcat" not in err and "listening" not in err, err
    assert record.stat().st_size > 500_000
