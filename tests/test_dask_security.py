"""Dask for the Monte Carlo: checked addresses, no hang, tls:// through Dask's security, no HTTP port."""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import threading
import time
import urllib.request

import pytest

from orchestrator.dask_cluster import TIMEOUT_S, check_address, connect, tls_security
from sains.errors import SainsInputError


@pytest.mark.parametrize("address", ["tcp://[::1]:99999", "tcp://localhost:-5", "tcp://localhost:0", "http://x:1",
                                     "tcp://:8786", "tcp://host:port", "tcp://a\0b:1"])
def test_bad_scheduler_addresses_are_one_line(address):
    with pytest.raises(SainsInputError, match="scheduler"):
        check_address(address)


def test_a_server_that_accepts_and_never_answers_times_out():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []

    def accept():
        while True:
            try:
                held.append(srv.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(SainsInputError, match="no Dask scheduler answered"):
            connect(f"tcp://127.0.0.1:{srv.getsockname()[1]}", None)
    finally:
        srv.close()
    assert time.perf_counter() - t0 < TIMEOUT_S + 6.0  # measured 10.3 s on a loaded 2-core machine


def _http_ports(pids) -> list[int]:
    """Listening TCP ports of the processes that answer HTTP."""
    import psutil

    ports = []
    for pid in pids:
        for c in psutil.Process(pid).net_connections(kind="tcp"):
            if c.status == psutil.CONN_LISTEN:
                try:
                    urllib.request.urlopen(f"http://127.0.0.1:{c.laddr.port}/health", timeout=2)
                    ports.append(c.laddr.port)
                except Exception:  # noqa: BLE001 - not HTTP (a Dask comm), or refused
                    pass
    return ports


def test_local_cluster_opens_no_http_port_without_dashboard():
    import psutil

    client, cluster = connect(None, 1)
    try:
        assert client.submit(sum, [1, 2]).result() == 3
        me = psutil.Process()
        pids = [me.pid] + [p.pid for p in me.children(recursive=True)]
        assert _http_ports(pids) == []
    finally:
        client.close()
        cluster.close()


def test_the_local_cluster_keeps_house_at_its_own_intervals_in_every_process():
    """The scheduler, the nanny and the worker process each run their event loop's tick every 500 ms
    (LOCAL_QUIET, not distributed's 20 ms), the nanny checks the worker's memory every second, and the
    worker process, which distributed starts in a new interpreter, received that configuration; this
    process's own configuration is left as it was."""
    import dask

    from orchestrator.dask_cluster import LOCAL_QUIET

    before = dask.config.get("distributed.admin.tick.interval")
    client, cluster = connect(None, 1)
    try:
        assert LOCAL_QUIET["distributed.admin.tick.interval"] == "500ms"
        assert cluster.scheduler.periodic_callbacks["tick"].callback_time == 500.0
        (nanny,) = cluster.workers.values()
        assert nanny.periodic_callbacks["tick"].callback_time == 500.0
        assert nanny.periodic_callbacks["memory_monitor"].callback_time == 1000.0
        seen = client.run(lambda dask_worker: (dask_worker.periodic_callbacks["tick"].callback_time,
                                               dask.config.get("distributed.worker.profile.enabled")))
        assert list(seen.values()) == [(500.0, False)]
    finally:
        client.close()
        cluster.close()
    assert dask.config.get("distributed.admin.tick.interval") == before


def _certs(tmp):
    """A CA and a certificate signed by it (for the scheduler and the client), with openssl."""
    def run(*args):
        subprocess.run(["openssl", *args], cwd=tmp, check=True, capture_output=True)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
        "-subj", "/CN=sains-test-ca")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "node.key", "-out", "node.csr", "-subj", "/CN=127.0.0.1")
    (tmp / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1\n")
    run("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out",
        "node.pem", "-days", "2", "-extfile", "ext.cnf")
    return tmp / "ca.pem", tmp / "node.pem", tmp / "node.key"


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl to make certificates")
def test_tls_scheduler_through_dask_security(tmp_path):
    ca, cert, key = _certs(tmp_path)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                             "--port", str(port), "--protocol", "tls", "--tls-ca-file", str(ca), "--tls-cert",
                             str(cert), "--tls-key", str(key), "--no-dashboard", "--no-show"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    address = f"tls://127.0.0.1:{port}"
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.3)
        client, cluster = connect(address, None, tls_security(ca, cert, key))
        try:
            assert cluster is None and client.scheduler_info()["address"] == address
        finally:
            client.close()
        with pytest.raises(SainsInputError, match="tls"):
            connect(address, None)  # no certificates: refused before any connection
        with pytest.raises(SainsInputError, match="tls-key"):
            tls_security(ca, cert, tmp_path / "missing.key")
    finally:
        proc.terminate()
        proc.wait(timeout=30)
