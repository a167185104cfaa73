"""The Dask cluster of a Monte Carlo study: an existing scheduler (tcp:// or tls://) or a LocalCluster.

* An address is checked before any connection (scheme, host, port 1..65535), probed with
  a plain TCP connect, then Dask's comm handshake is made under a hard deadline of
  :data:`TIMEOUT_S`, so that a server that accepts and never answers fails within that
  time instead of hanging (measured without it: no answer after 300 s).
* ``tls://`` goes through Dask's own security configuration
  (:class:`distributed.security.Security` with ``require_encryption``), from a CA file,
  a client certificate and its key (:func:`tls_security`).
* The LocalCluster opens no HTTP port unless ``dashboard`` is set: distributed starts an
  HTTP server (dashboard, /health, /metrics) in the scheduler and in every worker even
  with ``dashboard_address=None`` (measured, distributed 2026.11: 127.0.0.1:8787 and a
  random port per worker), so while the cluster starts, and in the workers through the
  preload :mod:`orchestrator.dask_nohttp`, that server is not started.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from sains.errors import SainsInputError

__all__ = ["connect", "probe", "tls_security", "TIMEOUT_S", "check_address", "LOCAL_QUIET", "LOCAL_NO_DASHBOARD"]

TIMEOUT_S = 8.0  #: connect and handshake timeout of an existing scheduler (s)

#: the LocalCluster's housekeeping, at intervals that suit a study of runs of a second or more (an
#: existing scheduler keeps its own configuration).  Its processes pass it to the workers they start.
#: distributed's defaults kept an idle cluster of two workers at 9.6-11.4 % of a core (the event loop's
#: tick every 20 ms in the scheduler, the nannies and the workers, above all; the nannies' memory check
#: every 100 ms), taken from the runs when both vCPUs work; with these, 1.6-2.0 %
#: (``benchmarks/bench_montecarlo.py --idle``).  The tick only times the event loop (its warning of an
#: unresponsive loop comes from the same check), the memory check still stops a worker past its limit
#: within a second.  Work stealing stays: it evens out a study's last tasks.
LOCAL_QUIET = {
    "distributed.admin.tick.interval": "500ms",  # distributed's default 20ms
    "distributed.worker.memory.monitor-interval": "1s",  # default 100ms
}
#: without a dashboard: nobody reads the workers' statistical profiler, which samples every thread's
#: stack every 10 ms and holds the GIL to do it (measured: runs 5-15 % slower), nor the system monitor
#: (its CPU and memory series are the dashboard's)
LOCAL_NO_DASHBOARD = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",  # default 500ms
}
_SCHEMES = ("tcp", "tls")


def check_address(address: str) -> tuple[str, str, int]:
    """(scheme, host, port) of a scheduler address, or one clear error."""
    from urllib.parse import urlparse

    text = address if "://" in address else f"tcp://{address}"
    allowed = "must be a Dask scheduler address such as tcp://HOST:PORT or tls://HOST:PORT (port 1-65535)"
    if "\0" in text or len(text) > 1024:
        raise SainsInputError("scheduler", address, allowed)
    try:
        u = urlparse(text)
        port = u.port
    except ValueError:
        raise SainsInputError("scheduler", address, allowed) from None
    if u.scheme not in _SCHEMES or not u.hostname or not port or not 0 < port < 65536:
        raise SainsInputError("scheduler", address, allowed)
    return u.scheme, u.hostname, port


def probe(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast, naming the address, when nothing listens there."""
    import socket

    _, host, port = check_address(address)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise SainsInputError("scheduler", address, f"unreachable ({exc.strerror or type(exc).__name__}); "
                              "is a Dask scheduler running there?") from None


def tls_security(ca_file: Path | None, cert: Path | None, key: Path | None):
    """Dask ``Security`` for a tls:// scheduler (every file required, readable, regular)."""
    from distributed.security import Security

    files = {"tls-ca-file": ca_file, "tls-cert": cert, "tls-key": key}
    for opt, p in files.items():
        if p is None:
            raise SainsInputError(opt, None, "is required with a tls:// scheduler (with --tls-ca-file, --tls-cert "
                                  "and --tls-key)")
        p = Path(p)
        if not p.is_file() or p.stat().st_size > 1 << 20:
            raise SainsInputError(opt, str(p), "must be a readable PEM file (at most 1 MiB)")
    try:
        return Security(tls_ca_file=str(ca_file), tls_client_cert=str(cert), tls_client_key=str(key),
                        require_encryption=True)
    except (OSError, ValueError) as exc:
        raise SainsInputError("tls-cert", str(cert), f"cannot be used ({exc})") from None


def _handshake(address: str, security) -> None:
    """Dask's comm handshake with the scheduler, under a hard deadline: distributed's Client waits
    for it without end when a server accepts and never answers (measured: no answer after 300 s)."""
    import asyncio

    from distributed.comm import connect as comm_connect

    async def shake():
        kw = security.get_connection_args("client") if security is not None else {}
        comm = await asyncio.wait_for(comm_connect(address, timeout=TIMEOUT_S, **kw), TIMEOUT_S)
        await comm.close()

    asyncio.run(shake())


@contextlib.contextmanager
def _no_http_server():
    """Within the block, distributed servers start no HTTP server (see the module doc)."""
    import distributed.node as node

    from . import dask_nohttp

    saved = node.ServerNode.start_http_server
    node.ServerNode.start_http_server = dask_nohttp.no_http_server
    try:
        yield
    finally:
        node.ServerNode.start_http_server = saved


def connect(scheduler: str | None, workers: int | None, security=None, dashboard: bool = False):
    """A Dask client and its LocalCluster (None for an existing scheduler)."""
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler:
        scheme, _, _ = check_address(scheduler)
        if scheme == "tls" and security is None:
            raise SainsInputError("scheduler", scheduler, "is a tls:// address: give --tls-ca-file, --tls-cert "
                                  "and --tls-key")
        if scheme == "tcp" and security is not None:
            raise SainsInputError("scheduler", scheduler, "is a tcp:// address: the TLS options need tls://")
        probe(scheduler)
        timeouts = {"distributed.comm.timeouts.connect": f"{TIMEOUT_S:g}s"}
        try:
            with dask.config.set(timeouts):
                _handshake(scheduler, security)
                return Client(scheduler, timeout=f"{TIMEOUT_S:g}s", security=security), None
        except Exception as exc:  # noqa: BLE001 - whatever answered there is not a usable scheduler
            raise SainsInputError("scheduler", scheduler, f"unreachable: no Dask scheduler answered within "
                                  f"{TIMEOUT_S:g} s ({type(exc).__name__})") from None
    n = workers or 2
    kw = dict(n_workers=n, threads_per_worker=1, processes=True, silence_logs=40)
    if dashboard:
        with dask.config.set(LOCAL_QUIET):
            cluster = LocalCluster(dashboard_address="127.0.0.1:8787", **kw)
        print(f"orchestrate: Dask dashboard at {cluster.dashboard_link}")
    else:
        with _no_http_server(), dask.config.set({**LOCAL_QUIET, **LOCAL_NO_DASHBOARD}):
            cluster = LocalCluster(dashboard_address=None, preload=["orchestrator.dask_nohttp"],
                                   **kw)
    return Client(cluster), cluster
