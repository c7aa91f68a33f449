"""The one place where the project opens a Meshcat viewer (the command line's ``--meshcat`` and
``--record``, the notebooks), and the live view's two pauses: before the run, until a browser
looks (:func:`wait_for_browser`); after it, serving the recorded replay (:func:`serve`).

The robot cell sets the viewer's camera itself (:func:`partial_servo.cell.diagram.meshcat_view`),
so the live view, a browser that connects later and the ``--record`` file all open on the cell.
"""

import select
import sys
import time

from pydrake.geometry import Meshcat, MeshcatParams

# Meshcat serves the scene over HTTP without authentication: bind to the loopback interface
# unless the user asks for another one.
DEFAULT_HOST = "localhost"
# How often the pauses look for a browser, a pressed Enter or the end of the serving time [s].
POLL_S = 0.1


def make_meshcat(host=DEFAULT_HOST):
    """A Drake ``Meshcat`` listening on ``host`` (default: localhost only)."""
    return Meshcat(MeshcatParams(host=host))


def _enter_pressed(stream, timeout):
    """Whether a line arrived on ``stream`` (a terminal) within ``timeout`` [s]; reads it."""
    ready, _, _ = select.select([stream], [], [], timeout)
    if ready:
        stream.readline()
    return bool(ready)


def wait_for_browser(meshcat, say, enter=None, poll_s=POLL_S):
    """Block until a browser has connected to ``meshcat`` (``GetNumActiveConnections() > 0``) or,
    where ``enter`` is a terminal stream (default: ``sys.stdin`` if it is one), Enter is pressed
    on it. ``say(text)`` gets one line before waiting, and one when the wait ends. Without a
    terminal only a browser ends the wait (or Ctrl-C, KeyboardInterrupt). Returns ``"browser"``
    or ``"enter"``."""
    if enter is None and sys.stdin is not None and sys.stdin.isatty():
        enter = sys.stdin
    url = meshcat.web_url()
    if meshcat.GetNumActiveConnections() == 0:
        how = "or press Enter to start without one; " if enter is not None else ""
        say(f"waiting for a browser at {url} ({how}Ctrl-C to stop)")
    while meshcat.GetNumActiveConnections() == 0:
        if enter is not None:
            if _enter_pressed(enter, poll_s):
                say("Enter pressed: running the simulation")
                return "enter"
        else:
            time.sleep(poll_s)
    say("a browser is connected: running the simulation")
    return "browser"


def serve(meshcat, say, seconds=None, poll_s=POLL_S):
    """Keep ``meshcat`` serving (its recording published: the replay's controls in the browser)
    for ``seconds`` [s], or until Ctrl-C (KeyboardInterrupt) when ``seconds`` is None; one line
    through ``say`` first."""
    url = meshcat.web_url()
    if seconds is None:
        say(f"replay with the controls at {url}; Ctrl-C to stop")
        while True:
            time.sleep(poll_s)
    say(f"replay with the controls at {url} for {seconds:g} s; Ctrl-C to stop earlier")
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        time.sleep(min(poll_s, left))
