"""The live sensor bridge for hardware-in-the-loop tests: a rig that streams sensor packets, a filter run
that takes them.

* ``orchestrate rig SCENARIO --target HOST:PORT`` (:func:`orchestrator.rig.play`) plays a sensor
  stream in real time, as a bench rig would: a recorded ``sensor_log.csv`` (``--log``), or the scenario's sensors simulated
  first.  One UDP stream per sensor, each to its own port: IMU ``PORT``, star camera ``PORT+1``,
  altimeter ``PORT+2``, odometer ``PORT+3`` (:data:`PORT_OFFSETS`); one packet (:mod:`sains.packets`)
  per communication step and sensor.  ``--loss``/``--reorder``/``--duplicate`` inject faults.
* ``orchestrate SCENARIO --hil [HOST:PORT]`` (:func:`run_hil`) runs the scenario with the four sensors
  replaced by replay blocks in network mode (``log_file = "udp://HOST:PORT+k"``,
  :mod:`sains.blocks.replay`), in-process, paced by the stream and so by the wall clock; after each step
  the EKF's solution goes out as a navigation packet to ``--nav-target`` (default ``HOST:PORT+4``).
  ``summary.json`` gets a ``hil`` section: end-to-end latency (the rig sending an IMU packet to the
  navigation packet of that step going out) p50/p99/max, the deadline misses (that latency above one
  communication step, or a packet that did not come in time) and each stream's counts (lost,
  duplicates, reordered, late, malformed, overflow).

Loopback (127.0.0.1) by default.  With no packet lost the estimates equal, bit for bit, those of the
replay run of the same stream (:func:`stream_adapters` with the log file as every source).
"""

from __future__ import annotations

import socket
import sys
import time
from pathlib import Path

import numpy as np

from sains.blocks import BLOCKS
from sains.blocks.replay import REPLAY_BLOCKS
from sains.errors import SainsInputError
from sains.packets import NAV_VARIABLES, TYPE_IDS, encode
from sains.udp_feed import SLACK_S

from .hil_ports import DEFAULT_LISTEN, NAV_OFFSET, PORT_OFFSETS
from .master import ComponentError, InProcessComponent

__all__ = ["PORT_OFFSETS", "NAV_OFFSET", "DEFAULT_LISTEN", "stream_adapters", "run_hil", "cmd_hil", "percentiles_ms",
           "parse_hostport", "sensor_outputs"]


def parse_hostport(text: str, field: str) -> tuple[str, int]:
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) <= 65535 - NAV_OFFSET:
        raise SainsInputError(field, text, f"must be HOST:PORT with PORT from 1 to {65535 - NAV_OFFSET} "
                              f"(the streams use PORT to PORT+{NAV_OFFSET})")
    try:
        addr = socket.getaddrinfo(host, int(port), socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
    except socket.gaierror as exc:
        raise SainsInputError(field, text, f"cannot be resolved ({exc.strerror})") from None
    return addr, int(port)


def sensor_outputs(comp: str) -> list[str]:
    return [s.name for s in REPLAY_BLOCKS[comp].scalars() if s.port.causality == "output"]


# -- the filter side ----------------------------------------------------------------------------------
class StreamComponent(InProcessComponent):
    """A sensor slot fed by a replay block: from a log file, or from ``udp://HOST:PORT``."""

    def __init__(self, name: str, source: str, slack_s: float = SLACK_S):
        super().__init__(name, REPLAY_BLOCKS[name])
        self.block.set("log_file", source)
        if source.startswith("udp://"):
            self.block.bind_stream()  # every stream listens before the first waits for its first packet
            self.block.feed.slack_s = slack_s

    def set_parameter(self, name: str, value) -> None:
        pass  # the sensor's model parameters mean nothing to a replay of its outputs

    def do_step(self, t_s: float, dt_s: float) -> None:
        try:
            self.block.do_step(t_s, dt_s)
        except SainsInputError:
            raise  # a configuration error of the rig (another packet version): one line, exit 2
        except Exception as exc:  # noqa: BLE001 - a model failure: the component's error, as in-process
            raise ComponentError(self.name, f"{type(exc).__name__}: {exc}") from exc

    def terminate(self) -> None:
        if getattr(self.block, "feed", None) is not None:
            self.block.close()


class NavComponent(InProcessComponent):
    """The EKF, sending its solution as a navigation packet after each step and timing it."""

    def __init__(self, name: str, nav_target: tuple[str, int], imu: StreamComponent, deadline_s: float):
        super().__init__(name, BLOCKS[name])
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.target, self.imu, self.deadline_ns = nav_target, imu, int(deadline_s * 1e9)
        lay = self.block.layout()
        self.nav_slots = np.array([lay.by_name[n].slot for n in NAV_VARIABLES])
        self.latencies_ns: list[int] = []
        self.sent = self.late = self.send_errors = 0
        self._used = 0

    def _send(self, t_s: float) -> int:
        now = time.time_ns()
        try:
            self.sock.sendto(encode(TYPE_IDS["nav"], self.sent, t_s, self.block.r[self.nav_slots], now), self.target)
            self.sent += 1
        except OSError:
            self.send_errors += 1  # nobody listens for the solution: the run goes on
        return now

    def initialize(self, t0_s: float) -> None:
        super().initialize(t0_s)
        self._send(t0_s)  # the start point's solution: tells the rig the filter is ready

    def do_step(self, t_s: float, dt_s: float) -> None:
        super().do_step(t_s, dt_s)
        now = self._send(t_s + dt_s)
        feed = self.imu.block.feed
        if feed.counts["used"] > self._used:  # this step's IMU packet came: time it
            self._used = feed.counts["used"]
            lat = now - self.imu.block.last_send_ns
            self.latencies_ns.append(lat)
            self.late += lat > self.deadline_ns

    def terminate(self) -> None:
        self.sock.close()


def stream_adapters(sources: dict[str, str], nav_target: tuple[str, int] | None = None, deadline_s: float = 0.0,
                    slack_s: float = SLACK_S):
    """An adapters factory: the sensor slots of ``sources`` fed by replay blocks, the rest in-process."""
    def factory(system) -> dict:
        ads = {}
        for c in system.components:
            if c.name in sources:
                ads[c.name] = StreamComponent(c.name, sources[c.name], slack_s)
            elif c.name == "ekf" and nav_target is not None:
                ads[c.name] = NavComponent(c.name, nav_target, ads["imu"], deadline_s)
            else:
                ads[c.name] = InProcessComponent(c.name, BLOCKS[c.name])
        return ads
    return factory


def percentiles_ms(ns: list[int]) -> dict:
    if not ns:
        return {"n": 0, "p50": None, "p99": None, "max": None}
    a = np.asarray(ns, dtype=float) * 1e-6
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def _check_free(host: str, port: int, field: str) -> None:
    for comp, off in PORT_OFFSETS.items():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind((host, port + off))
        except OSError as exc:
            raise SainsInputError(field, f"{host}:{port}", f"port {port + off} ({comp} stream) cannot be bound: "
                                  f"{exc.strerror or exc} (in use by another process?)") from None
        finally:
            s.close()


def run_hil(scn, out_dir: Path | None, listen: str = DEFAULT_LISTEN, nav_target: str | None = None,
            plot: bool = False, slack_s: float = SLACK_S):
    """Run the filter against the live stream on ``listen``; returns the RunResult (summary with ``hil``).
    ``slack_s``: how long past its nominal arrival a packet is awaited before the step goes on without it."""
    from .master import terminating
    from .run import ScenarioRun

    host, port = parse_hostport(listen, "hil")
    nav = parse_hostport(nav_target, "nav-target") if nav_target else (host, port + NAV_OFFSET)
    _check_free(host, port, "hil")
    dt = float(scn["scenario"]["step_size_s"])
    sources = {c: f"udp://{host}:{port + off}" for c, off in PORT_OFFSETS.items()}
    run = ScenarioRun(scn, out_dir, backend="inprocess", plot=plot, write=out_dir is not None,
                      adapters_factory=stream_adapters(sources, nav, dt, slack_s), substeps=1)  # a packet per step

    def extra() -> dict:
        ekf = run.adapters["ekf"]
        streams = {c: run.adapters[c].block.feed.stats() for c in PORT_OFFSETS}
        transport = [x for c in PORT_OFFSETS for x in run.adapters[c].block.feed.latencies_ns]
        return {"hil": {
            "listen": f"{host}:{port}", "nav_target": f"{nav[0]}:{nav[1]}", "deadline_s": dt, "slack_s": slack_s,
            "latency_ms": percentiles_ms(ekf.latencies_ns),
            "transport_latency_ms": percentiles_ms(transport),
            "deadline_misses": int(ekf.late + sum(s["missed"] for s in streams.values())),
            "lost_packets": int(sum(s["lost"] for s in streams.values())),
            "nav_packets_sent": ekf.sent, "streams": streams,
            "note": ("latency_ms: the rig sending a step's IMU packet to the navigation packet of that step "
                     "going out; a deadline miss: that latency above one step, or a packet not in time")}}
    run.summary_extra = extra
    with terminating(run.adapters):
        run.start().advance()
    return run.finish()


def cmd_hil(scn, args) -> int:
    from .run import prepare_out_dir

    for opt in ("monte_carlo", "checkpoint_every_s", "realtime", "record_sensors"):
        if getattr(args, opt, None):
            raise SainsInputError("hil", args.hil, f"cannot be combined with --{opt.replace('_', '-')} (one run "
                                  "against one live stream, paced by the rig)")
    _check_free(*parse_hostport(args.hil, "hil"), "hil")  # before anything is written
    out = prepare_out_dir(args.out, scn.name + "-hil")
    res = run_hil(scn, out, args.hil, args.nav_target, plot=not args.no_plot)
    h = res.summary["hil"]
    lat = h["latency_ms"]
    err = res.summary["error"]
    if err:
        print(f"orchestrate: hil run stopped: component {err['component']}: {err['message']}", file=sys.stderr)
        return 1
    fmt = lambda x: "n/a" if x is None else f"{x:.2f}"  # noqa: E731
    print(f"{scn.name}: hil on {h['listen']}: {res.summary['duration_s']:g} s, latency p50 {fmt(lat['p50'])} ms, "
          f"p99 {fmt(lat['p99'])} ms, max {fmt(lat['max'])} ms; {h['deadline_misses']} deadline misses, "
          f"{h['lost_packets']} lost packets; outputs: {out}/summary.json")
    return 0
