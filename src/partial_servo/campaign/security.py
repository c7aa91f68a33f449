"""A cluster only its owner can use: the campaign's connection to a remote Dask scheduler over TLS.

Dask runs the functions it is sent: whoever reaches a scheduler's port on plain ``tcp://`` can
run code on every worker. Over ``tls://`` the scheduler, the workers and the client each hold a
certificate signed by the cluster's certificate authority, and each refuses a peer without one
(mutual TLS, Dask's :class:`distributed.security.Security`). This module makes the client's side:

- ``--scheduler tls://HOST:8786`` with ``--tls-ca``, ``--tls-cert``, ``--tls-key``: those files;
- without them, Dask's own configuration (``distributed.comm.tls.ca-file``,
  ``distributed.comm.tls.client.cert``, ``.key``: a YAML file in ``~/.config/dask/`` or the
  ``DASK_DISTRIBUTED__COMM__TLS__...`` variables), as ``dask worker`` and ``dask scheduler``
  read it;
- ``tcp://`` to another machine is allowed but warned about; ``--tls-*`` with it is an error.

The recipe (docs/CAMPAIGNS.md) makes the authority and the certificates with openssl and starts
``dask scheduler --tls-ca-file ... --tls-cert ... --tls-key ... --require-encryption``.
"""

import logging
import os

from partial_servo.scenario import ScenarioError

_logger = logging.getLogger(__name__)

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")


def _host(address):
    rest = address.split("://", 1)[-1]
    return rest.rsplit(":", 1)[0] if ":" in rest else rest


def client_security(scheduler, tls_ca=None, tls_cert=None, tls_key=None):
    """The :class:`distributed.security.Security` of a client of ``scheduler`` (an address), or
    None for plain ``tcp://``; a :class:`ScenarioError` (one line) for files that are missing, for
    ``--tls-*`` without ``tls://``, or for ``tls://`` with no certificate given or configured."""
    from distributed.security import Security

    given = {"--tls-ca": tls_ca, "--tls-cert": tls_cert, "--tls-key": tls_key}
    named = {option: path for option, path in given.items() if path}
    if not scheduler.startswith("tls://"):
        if named:
            raise ScenarioError(f"{', '.join(named)} need a tls:// scheduler; got --scheduler {scheduler}")
        if _host(scheduler) not in LOOPBACK_HOSTS:
            _logger.warning(
                "--scheduler %s is plain TCP: whoever reaches that port can run code on every worker; "
                "use tls:// with certificates (docs/CAMPAIGNS.md, 'A cluster only its owner can use')",
                scheduler,
            )
        return None
    for option, path in named.items():
        if not os.path.isfile(path):
            raise ScenarioError(f"{option} {path}: no such file")
    if named:
        missing = [option for option in given if option not in named]
        if missing:
            raise ScenarioError(
                f"a tls:// scheduler needs all of --tls-ca, --tls-cert, --tls-key; missing {', '.join(missing)}"
            )
        return Security(tls_ca_file=tls_ca, tls_client_cert=tls_cert, tls_client_key=tls_key, require_encryption=True)
    configured = Security(require_encryption=True)  # distributed.comm.tls.* of Dask's configuration
    if not (configured.tls_ca_file and configured.tls_client_cert):
        raise ScenarioError(
            f"--scheduler {scheduler}: a tls:// scheduler needs the cluster's certificates: --tls-ca, --tls-cert "
            "and --tls-key, or Dask's configuration (distributed.comm.tls.ca-file, distributed.comm.tls.client.cert "
            "and .key)"
        )
    return configured
