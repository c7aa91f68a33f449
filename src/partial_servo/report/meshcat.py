"""The one place where the project opens a Meshcat viewer (the command line's ``--meshcat`` and
``--record``, the notebooks)."""

from pydrake.geometry import Meshcat, MeshcatParams

# Meshcat serves the scene over HTTP without authentication: bind to the loopback interface
# unless the user asks for another one.
DEFAULT_HOST = "localhost"


def make_meshcat(host=DEFAULT_HOST):
    """A Drake ``Meshcat`` listening on ``host`` (default: localhost only)."""
    return Meshcat(MeshcatParams(host=host))
