"""The rig side of the live sensor bridge (``orchestrate rig``): a sensor stream played in real time.

See :mod:`orchestrator.hil` for the streams, ports and the filter side, :mod:`sains.packets` for the
packet.  Start-up: the rig probes each stream's port with empty datagrams until the filter listens,
sends row 0 (the start point), waits for the filter's first navigation packet (its start-point
solution), then starts its clock and sends row k at ``(t_k - t_1) / rate`` seconds after row 1.
Faults injected on request (never on row 0): a packet dropped (``--loss``), held back until after the
stream's next packet (``--reorder``), sent twice (``--duplicate``), each drawn from a generator seeded
from the scenario seed; the counts, per stream, are printed as one JSON line.
"""

from __future__ import annotations

import json
import socket
import time
import zlib
from pathlib import Path

import numpy as np

from sains.blocks.replay import read_sensor_log
from sains.errors import SainsInputError
from sains.packets import TYPE_IDS, PacketError, decode, encode

from .hil import DEFAULT_LISTEN, NAV_OFFSET, PORT_OFFSETS, parse_hostport, sensor_outputs

__all__ = ["sensor_stream", "play", "cmd_rig", "PROBE_WAIT_S"]

PROBE_WAIT_S = 10.0  #: how long the rig waits for the filter to listen
#: each row's packets, the IMU's last: the filter paces itself on the IMU stream, so every other packet of a
#: row is out before the filter can finish on that row and close its ports
SEND_ORDER = ("star_sensor", "altimeter", "odometer", "imu")


def sensor_stream(scn, log: Path | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``(time_s, {sensor: values per row})``: from a recorded log, or the scenario's sensors simulated."""
    if log is not None:
        out, t = {}, None
        for comp in PORT_OFFSETS:
            t, out[comp] = read_sensor_log(str(log), [f"{comp}.{n}" for n in sensor_outputs(comp)], "log")
        return t, out
    from .run import ScenarioRun

    run = ScenarioRun(scn, None, backend="inprocess", write=False, plot=False, record_sensors=True, substeps=1)
    try:
        run.start().advance()
    finally:
        run.master.terminate()
    if run.status.error is not None:
        raise RuntimeError(f"simulating the sensors failed: {run.status.error}")
    rows = np.array(run.sensor_log.rows)
    col = {c: j for j, c in enumerate(run.sensor_log.columns)}
    return rows[:, 0], {c: rows[:, [col[f"{c}.{n}"] for n in sensor_outputs(c)]] for c in PORT_OFFSETS}


def _connect(host: str, port: int, wait_s: float) -> dict[str, socket.socket]:
    """One connected UDP socket per stream, once the filter listens (empty probe datagrams until then)."""
    socks = {c: socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for c in PORT_OFFSETS}
    end = time.monotonic() + wait_s
    try:
        for c, s in socks.items():
            s.connect((host, port + PORT_OFFSETS[c]))
        while True:
            try:
                for s in socks.values():
                    s.send(b"")  # a probe: refused (ICMP port unreachable) while nobody listens
                time.sleep(0.02)
                for s in socks.values():
                    s.send(b"")
                return socks
            except ConnectionRefusedError:
                if time.monotonic() > end:
                    raise SainsInputError("target", f"{host}:{port}", f"no one listened within {wait_s:g} s "
                                          "(start 'orchestrate SCENARIO --hil' there first)") from None
                time.sleep(0.1)
    except OSError as exc:
        if isinstance(exc, SainsInputError):
            raise
        for s in socks.values():
            s.close()
        raise SainsInputError("target", f"{host}:{port}", f"is unreachable ({exc.strerror or exc})") from None


def _nav_socket(host: str, port: int) -> socket.socket:
    """The rig's receiver of navigation packets (port PORT+4 on the loopback, or on every interface)."""
    nav = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    where = host if host.startswith("127.") else "0.0.0.0"
    try:
        nav.bind((where, port + NAV_OFFSET))
    except OSError as exc:
        nav.close()
        raise SainsInputError("target", f"{host}:{port}", f"the navigation port {port + NAV_OFFSET} cannot be "
                              f"bound here ({exc.strerror or exc}; in use by another process?)") from None
    return nav


def _drain_nav(nav: socket.socket, counts: dict) -> None:
    while True:
        try:
            data = nav.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        try:
            p = decode(data)
        except PacketError:
            counts["nav_malformed"] += 1
            continue
        if p.type_id == TYPE_IDS["nav"]:
            counts["nav_received"] += 1
            counts["nav_last_time_s"] = max(counts["nav_last_time_s"], p.time_tag_s)


def _await_start(nav: socket.socket, probe: socket.socket, target: str, timeout_s: float) -> None:
    """Wait for the filter's first navigation packet; probe that it still listens meanwhile."""
    end = time.monotonic() + timeout_s
    nav.settimeout(0.25)
    try:
        while True:
            try:
                nav.recv(65536)
                return
            except (TimeoutError, socket.timeout):
                pass
            try:
                probe.send(b"")
            except ConnectionRefusedError:
                raise SainsInputError("target", target, "stopped listening before its start-point solution "
                                      "(see the filter's error)") from None
            if time.monotonic() > end:
                raise SainsInputError("target", target, f"sent no navigation packet within {timeout_s:g} s "
                                      "of the start point (is it 'orchestrate --hil'?)")
    finally:
        nav.setblocking(False)


def _await_end(nav: socket.socket, probe: socket.socket, t_end: float, counts: dict, timeout_s: float) -> None:
    """Wait for the solution of the last row (or the filter to stop listening, or ``timeout_s``)."""
    end = time.monotonic() + timeout_s
    while counts["nav_last_time_s"] < t_end - 1e-9 * max(1.0, abs(t_end)) and time.monotonic() < end:
        time.sleep(0.05)
        _drain_nav(nav, counts)
        try:
            probe.send(b"")
        except ConnectionRefusedError:
            break  # the filter has finished (or stopped)
    _drain_nav(nav, counts)


def play(times, streams, target: str, rate: float = 1.0, loss: float = 0.0, reorder: float = 0.0,
         duplicate: float = 0.0, seed: int = 0, wait_s: float = PROBE_WAIT_S, version: int | None = None,
         start_timeout_s: float = 120.0) -> dict:
    """Send every row of every stream in real time (``rate`` times faster); returns the rig's counts.

    Row 0 (the start point) goes out first; the clock starts when the filter's first navigation packet
    (its solution at the start point) comes back, so that its start-up is not a backlog."""
    host, port = parse_hostport(target, "target")
    nav = _nav_socket(host, port)
    socks = _connect(host, port, wait_s)
    rng = np.random.default_rng(seed)
    counts = {"sent": 0, "injected_lost": 0, "injected_reordered": 0, "injected_duplicates": 0, "refused": 0,
              "nav_received": 0, "nav_malformed": 0, "nav_last_time_s": -1.0,
              "streams": {c: {"lost_seqs": [], "reordered": 0, "duplicates": 0} for c in PORT_OFFSETS}}
    held: dict[str, bytes] = {}

    def send(c: str, data: bytes) -> None:
        try:
            socks[c].send(data)
            counts["sent"] += 1
        except ConnectionRefusedError:
            counts["refused"] += 1  # the filter has stopped listening

    try:
        for k, t in enumerate(times):
            if k == 1:  # wait for the filter's start-point solution, then start the clock at row 1
                _await_start(nav, socks["imu"], target, start_timeout_s)
                counts["nav_received"] += 1
                t0, w0 = float(t), time.monotonic()
            if k >= 1:
                lag = w0 + (float(t) - t0) / rate - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
                _drain_nav(nav, counts)
            for c in SEND_ORDER:
                data = encode(TYPE_IDS[c], k, float(t), streams[c][k], time.time_ns())
                if version is not None:  # a rig of another format version (for tests of the refusal)
                    data = _reversion(data, version)
                u = rng.random(3) if k else np.ones(3)  # the start point is never dropped
                st = counts["streams"][c]
                if u[0] < loss:
                    counts["injected_lost"] += 1
                    st["lost_seqs"].append(k)
                    continue
                if u[1] < reorder and c not in held:
                    held[c] = data  # goes out after this stream's next packet
                    counts["injected_reordered"] += 1
                    st["reordered"] += 1
                    continue
                send(c, data)
                if u[2] < duplicate:
                    send(c, data)
                    counts["injected_duplicates"] += 1
                    st["duplicates"] += 1
                if c in held:
                    send(c, held.pop(c))
        for c, data in held.items():
            send(c, data)
        _await_end(nav, socks["imu"], float(times[-1]), counts, start_timeout_s)
    finally:
        for s in socks.values():
            s.close()
        nav.close()
    counts["rows"] = len(times)
    return counts


def _reversion(data: bytes, version: int) -> bytes:
    body = data[:2] + bytes([version]) + data[3:-4]
    return body + zlib.crc32(body).to_bytes(4, "big")


def cmd_rig(argv: list[str]) -> int:
    import argparse

    from sains.argtypes import OneLineParser, nonnegative_int, positive_float

    from .scenario import load_scenario

    def prob(name):
        def conv(text):
            try:
                v = float(text)
            except ValueError:
                v = float("nan")
            if not 0.0 <= v <= 1.0:
                raise argparse.ArgumentTypeError(f"{name}={text!r}: must be a probability from 0 to 1")
            return v
        return conv

    p = OneLineParser(prog="orchestrate rig", description=(
        "Play a sensor stream in real time to a filter run with --hil, as a bench rig would: UDP packets "
        "(IMU to PORT, star camera PORT+1, altimeter PORT+2, odometer PORT+3)."))
    p.add_argument("scenario", help="scenario name or TOML file")
    p.add_argument("--target", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                   help=f"where the filter listens (default {DEFAULT_LISTEN})")
    p.add_argument("--log", type=Path, default=None, help="a recorded sensor_log.csv (default: simulate the scenario)")
    p.add_argument("--duration-s", type=positive_float("duration-s"), default=None)
    p.add_argument("--seed", type=nonnegative_int("seed"), default=None,
                   help="scenario seed, and the fault injection's")
    p.add_argument("--rate", type=positive_float("rate"), default=1.0, help="times real time (default 1)")
    for name in ("loss", "reorder", "duplicate"):
        p.add_argument(f"--{name}", type=prob(name), default=0.0,
                       help={"loss": "probability that a packet is dropped", "reorder": "probability that a packet "
                             "goes out after the stream's next one", "duplicate": "probability that a packet is "
                             "sent twice"}[name])
    p.add_argument("--wait-s", type=positive_float("wait-s"), default=PROBE_WAIT_S,
                   help=f"how long to wait for the filter to listen (default {PROBE_WAIT_S:g} s)")
    p.add_argument("--start-timeout-s", type=positive_float("start-timeout-s"), default=120.0,
                   help="how long to wait for the filter's start-point solution (default 120 s)")
    p.add_argument("--packet-version", type=int, default=None, help=argparse.SUPPRESS)  # tests of the refusal
    args = p.parse_args(argv)
    scn = load_scenario(args.scenario).with_overrides(seed=args.seed, duration_s=args.duration_s)
    host_port = parse_hostport(args.target, "target")  # a bad target before the stream is computed
    times, streams = sensor_stream(scn, args.log)
    counts = play(times, streams, f"{host_port[0]}:{host_port[1]}", args.rate, args.loss, args.reorder,
                  args.duplicate, seed=scn.seed, wait_s=args.wait_s, version=args.packet_version,
                  start_timeout_s=args.start_timeout_s)
    print(json.dumps(counts))
    return 0

