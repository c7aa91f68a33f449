"""A cluster only its owner can use (issue 35, item 6): a campaign on a remote scheduler over
``tls://`` with Dask's own security, on loopback with a temporary certificate authority
(``distributed.security.Security.temporary()``, which needs ``cryptography``). A client without
the cluster's certificate is refused; a campaign with it runs, from the library and from the
command line (``--tls-ca``, ``--tls-cert``, ``--tls-key``)."""

import csv

import pytest

pytest.importorskip("cryptography", reason="Security.temporary() needs cryptography (the [test] extra)")

from dask.distributed import Client, LocalCluster  # noqa: E402
from distributed.security import Security  # noqa: E402

from conftest import point_campaign_file  # noqa: E402
from partial_servo.campaign import load_campaign  # noqa: E402
from partial_servo.campaign.runner import run_campaign  # noqa: E402
from partial_servo.campaign.security import client_security  # noqa: E402
from partial_servo.cli import main  # noqa: E402
from partial_servo.scenario import ScenarioError  # noqa: E402


@pytest.fixture(scope="module")
def tls_cluster():
    """(address, the cluster's Security) of a one-worker cluster that speaks TLS only."""
    security = Security.temporary()
    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        protocol="tls://",
        host="127.0.0.1",
        security=security,
        dashboard_address=None,
    ) as cluster:
        yield cluster.scheduler_address, security


def test_a_client_without_the_clusters_certificate_is_refused(tls_cluster):
    address, _ = tls_cluster
    assert address.startswith("tls://127.0.0.1:")
    with pytest.raises((OSError, TypeError, ValueError, TimeoutError)):
        Client(address, timeout="3s")  # no certificate: the TLS handshake never completes
    with pytest.raises(ScenarioError, match="a tls:// scheduler needs the cluster's certificates"):
        client_security(address)  # none given, none in Dask's configuration


def test_a_campaign_with_the_certificate_runs(tls_cluster, tmp_path):
    address, security = tls_cluster
    campaign = load_campaign(str(point_campaign_file(tmp_path, 2)))
    counts = run_campaign(campaign, str(tmp_path / "out"), scheduler=address, security=security, progress=False)
    assert counts["ran"] == 4 and counts["total"] == 4  # 2 trials x 2 variants
    with open(tmp_path / "out" / "results.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert [row["status"] for row in rows] == ["ok"] * 4


def test_the_command_line_takes_the_certificate_files(tls_cluster, tmp_path, capsys):
    address, security = tls_cluster
    files = {}
    for option, pem in (
        ("--tls-ca", security.tls_ca_file),
        ("--tls-cert", security.tls_client_cert),
        ("--tls-key", security.tls_client_key),
    ):
        path = tmp_path / f"{option[6:]}.pem"
        path.write_text(pem)
        files[option] = str(path)
    path = point_campaign_file(tmp_path, 2)
    tls = [item for pair in files.items() for item in pair]
    assert main(["-q", "campaign", str(path), "--scheduler", address, *tls, "--out", str(tmp_path / "cli")]) == 0
    assert (tmp_path / "cli" / "results.csv").exists()
    # Without the files (and none configured): one line, exit 2, before any work.
    assert main(["-q", "campaign", str(path), "--scheduler", address, "--out", str(tmp_path / "none")]) == 2
    assert "needs the cluster's certificates" in capsys.readouterr().err
    assert not (tmp_path / "none").exists()
    # Part of them, or with plain tcp://, or without a scheduler: refused too.
    partial = ["--scheduler", address, "--tls-ca", files["--tls-ca"], "--out", str(tmp_path / "part")]
    assert main(["-q", "campaign", str(path), *partial]) == 2
    assert "missing --tls-cert, --tls-key" in capsys.readouterr().err
    assert (
        main(["-q", "campaign", str(path), "--scheduler", "tcp://127.0.0.1:1", *tls, "--out", str(tmp_path / "t")]) == 2
    )
    assert "need a tls:// scheduler" in capsys.readouterr().err
    assert main(["-q", "campaign", str(path), *tls, "--out", str(tmp_path / "local")]) == 2
    assert "apply to --scheduler tls://" in capsys.readouterr().err
