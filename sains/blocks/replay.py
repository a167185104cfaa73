"""Replay blocks: a recorded sensor log fed back, in place of a sensor, to the filter.

A run with ``--record-sensors`` writes ``sensor_log.csv``: one row per
communication step (``time_s``, then one column ``<component>.<variable>`` per
scalar the filter received, at full float precision).  A replay block has the
interface of the sensor it replaces -- the same inputs (ignored) and the same
outputs the filter is connected to, with the same names, types and units --
plus a String parameter ``log_file``.  At each communication point ``t + dt``
it outputs the logged row whose ``time_s`` equals ``t + dt`` (within
``TIME_TOL`` relative), so a replay stepped at any step multiple gives the
filter bit-for-bit the values of the recorded run.  At initialisation it
outputs the row of the start time.

Network mode, for hardware-in-the-loop runs: with ``log_file = "udp://HOST:PORT"`` the block takes
the same values from a live stream of sensor packets (:mod:`sains.packets`, received by
:mod:`sains.udp_feed`): at each communication point the packet with that time tag, awaited until its
deadline; a missed packet leaves the outputs as they were (no new sample), the IMU's increments zero.

The truth outputs of a sensor (true biases, sample counts) are not in the log
and a replay block does not offer them: it publishes only what it can replay.

``make_replay_block(Imu)`` builds the class from the original block's ports;
``REPLAY_BLOCKS`` holds the four of them, keyed by the component they replace.
"""

from __future__ import annotations

import csv
import dataclasses

import numpy as np

from ..block import Block, Port, string
from ..errors import SainsInputError
from .altimeter import Altimeter
from .ekf import SUB_INPUTS, SainsEkfBlock
from .imu import Imu
from .odometer import Odometer
from .star_sensor import StarSensor

__all__ = ["make_replay_block", "replayed_outputs", "read_sensor_log", "REPLAY_BLOCKS", "TIME_TOL",
           "ReplayImu", "ReplayStarSensor", "ReplayAltimeter", "ReplayOdometer"]

#: a row matches the communication point t if |time_s - t| <= TIME_TOL * max(1, |t|)
TIME_TOL = 1e-9
#: network mode: the outputs zeroed when a packet misses its deadline (IMU increments: nothing was
#: measured); every other output keeps its value, and an unchanged sample count means no new sample
MISSED_ZERO = ("dv_c_mps", "dtheta_c_rad", "dt_imu_s")
#: a sensor log of 24 h at 10 Hz is ~2 GB; a larger file is refused before it is read
MAX_LOG_BYTES = 8 << 30


def replayed_outputs(original: type[Block]) -> list[Port]:
    """The outputs of ``original`` that the filter takes as inputs (same name and type), but for the
    sub-step arrays: a log holds one row per step of ``step_size_s`` (a run that records one steps
    singly), and a replayed IMU gives each step's increments."""
    filter_inputs = {p.name: p.type for p in SainsEkfBlock.ports("input") if p.name not in SUB_INPUTS}
    return [p for p in original.ports("output") if filter_inputs.get(p.name) == p.type]


def read_sensor_log(path: str, columns: list[str], field: str) -> tuple[np.ndarray, np.ndarray]:
    """``(time_s, values)`` of the named columns of a sensor log; ``values`` has one column per name.

    Raises :class:`SainsInputError` naming ``field`` (the parameter), the file and
    the first missing column or bad cell.
    """
    if not path:
        raise SainsInputError(field, path, "must name a sensor log CSV (sensor_log.csv of a run with "
                              "--record-sensors)")
    import os
    import stat

    try:
        st = os.stat(path)
        if stat.S_ISREG(st.st_mode) and st.st_size <= MAX_LOG_BYTES:
            fh = open(path, newline="", encoding="utf-8")
    except SainsInputError:
        raise
    except (ValueError, TypeError):  # a NUL in the path
        raise SainsInputError(field, path, "is not a valid path") from None
    except FileNotFoundError:
        raise SainsInputError(field, path, "does not exist") from None
    except OSError as exc:
        raise SainsInputError(field, path, f"cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):  # (SainsInputError is a ValueError: raised outside the try above)
        raise SainsInputError(field, path, "cannot be read: it is not a regular file (a sensor log CSV)")
    if st.st_size > MAX_LOG_BYTES:
        raise SainsInputError(field, path, f"is {st.st_size} bytes; at most {MAX_LOG_BYTES >> 30} GiB")
    with fh:
        try:
            reader = csv.reader(fh)
            header = next(reader, None)
            if not header:
                raise SainsInputError(field, path, "is empty (no header line)")
            pos = {name: j for j, name in enumerate(header)}
            need = ["time_s", *columns]
            for name in need:
                if name not in pos:
                    raise SainsInputError(field, path, f"lacks column {name!r}")
            idx = [pos[n] for n in need]
            rows = []
            for line_no, row in enumerate(reader, start=2):
                if not row:
                    continue
                try:
                    rows.append([float(row[j]) for j in idx])
                except (ValueError, IndexError):
                    raise SainsInputError(field, path, f"line {line_no}: not a number in a needed column, "
                                          f"or too few cells") from None
        except (UnicodeDecodeError, csv.Error) as exc:
            raise SainsInputError(field, path, f"cannot be read as CSV ({exc})") from None
    data = np.array(rows, dtype=float).reshape(-1, len(need))
    t = data[:, 0]
    if len(t) == 0:
        raise SainsInputError(field, path, "has no rows")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
        raise SainsInputError(field, path, "column 'time_s' must be finite and strictly increasing")
    return t, data[:, 1:]


class _ReplayBase(Block):
    """Shared behaviour of the generated replay blocks (see the module docstring)."""

    ORIGINAL: type[Block] = Block

    def setup(self) -> None:
        lay = self.layout()
        prefix = self.param("log_component")
        field = f"{self.instance_name}.log_file"
        outs = [s for s in lay.scalars if s.port.causality == "output"]
        self._is_r = np.array([s.kind == "r" for s in outs], dtype=bool)
        self._r_slots = np.array([s.slot for s in outs if s.kind == "r"], dtype=np.int64)
        self._i_slots = np.array([s.slot for s in outs if s.kind != "r"], dtype=np.int64)
        if self.param("log_file").startswith("udp://"):
            self._setup_network()
            return
        self.feed = None
        columns = [f"{prefix}.{s.name}" for s in outs]
        t, vals = read_sensor_log(self.param("log_file"), columns, field)
        is_r = np.array([s.kind == "r" for s in outs], dtype=bool)
        ints = vals[:, ~is_r]
        for j, s in enumerate(s for s in outs if s.kind != "r"):
            col = ints[:, j]
            ok = np.isin(col, (0.0, 1.0)) if s.port.type == "Boolean" else (np.isfinite(col) & (col == np.round(col)))
            if not np.all(ok):
                bad = float(col[np.flatnonzero(~ok)[0]])
                raise SainsInputError(field, self.param("log_file"),
                                      f"column {prefix}.{s.name!r} holds {bad!r}, not a {s.port.type} value")
        self._times = t
        self._r_rows = np.ascontiguousarray(vals[:, is_r])
        self._i_rows = ints.astype(np.int64)
        self._emit(self.time_s)

    def _row(self, t_s: float) -> int:
        tol = TIME_TOL * max(1.0, abs(t_s))
        k = int(np.searchsorted(self._times, t_s - tol))
        if k >= len(self._times) or abs(self._times[k] - t_s) > tol:
            span = f"{float(self._times[0])!r} to {float(self._times[-1])!r} s"
            raise SainsInputError(f"{self.instance_name}.log_file", self.param("log_file"),
                                  f"has no row for time_s = {float(t_s)!r} s (the log covers {span})")
        return k

    # -- network mode (log_file = "udp://HOST:PORT"): a live stream of sensor packets -------------
    feed = None

    def bind_stream(self) -> None:
        """Bind the stream's port now (network mode), so that a rig finds every stream listening before
        the first one waits for its first packet at initialisation."""
        from ..packets import TYPE_IDS
        from ..udp_feed import UdpFeed, parse_udp_url

        field = f"{self.instance_name}.log_file"
        host, port = parse_udp_url(self.param("log_file"), field)
        n_values = sum(1 for s in self.layout().scalars if s.port.causality == "output")
        self.feed = UdpFeed(host, port, TYPE_IDS[self.ORIGINAL.NAME], n_values, field, time_tol=TIME_TOL)

    def _setup_network(self) -> None:
        if self.feed is None:
            self.bind_stream()
        zero = [s.slot for s in self.layout().scalars if s.port.name in MISSED_ZERO and s.kind == "r"]
        self._zero_on_miss = np.array(zero, dtype=np.int64)
        self.last_send_ns = 0
        self._emit(self.time_s)

    def _emit_packet(self, t_s: float) -> None:
        got = self.feed.take(t_s)
        if got is None:  # not in time: no new sample (counts unchanged), no IMU increments
            self.r[self._zero_on_miss] = 0.0
            return
        vals, self.last_send_ns = got
        self.r[self._r_slots] = vals[self._is_r]
        self.i[self._i_slots] = vals[~self._is_r].astype(np.int64)

    def close(self) -> None:
        """Release the network stream's socket (network mode)."""
        if self.feed is not None:
            self.feed.close()

    def _emit(self, t_s: float) -> None:
        if self.feed is not None:
            self._emit_packet(t_s)
            return
        k = self._row(t_s)
        self.r[self._r_slots] = self._r_rows[k]
        self.i[self._i_slots] = self._i_rows[k]

    def step(self, t_s: float, dt_s: float) -> None:
        self._emit(t_s + dt_s)

    def _restore_internal_state(self, state: dict) -> None:
        # the log is re-read by setup() when a fresh instance restores a state; a lookup by time has no state
        pass


def make_replay_block(original: type[Block], class_name: str | None = None) -> type[Block]:
    """A replay block class with the interface ``original`` presents to the filter.

    Ports: ``log_file`` and ``log_component`` (String parameters), the original's
    inputs (ignored) and its filter-connected outputs (:func:`replayed_outputs`),
    with the original's names, types, units and shapes.
    """
    comp = original.NAME
    inputs = [dataclasses.replace(p, description=f"{p.description} (ignored: the outputs come from the log)")
              for p in original.ports("input")]
    outputs = [dataclasses.replace(p, description=f"{p.description} (replayed from the log)", depends_on=())
               for p in replayed_outputs(original)]
    ports = (
        string("log_file", "parameter", "",
               f"sensor log CSV (sensor_log.csv of a run with --record-sensors: columns time_s and {comp}.<variable>)"),
        string("log_component", "parameter", comp, "column prefix of the replayed component in the log"),
        *inputs,
        *outputs,
    )
    name = class_name or "Replay" + "".join(w.capitalize() for w in comp.split("_"))
    return type(name, (_ReplayBase,), {
        "NAME": f"replay_{comp}",
        "DESCRIPTION": f"Replays the {comp} outputs of a recorded sensor log (sensor_log.csv) at each "
                       f"communication point, in place of the {comp} block",
        "PORTS": ports,
        "ORIGINAL": original,
        "__module__": __name__,
        "__doc__": f"Replay of the {comp} block's filter-connected outputs (see :mod:`sains.blocks.replay`).",
    })


ReplayImu = make_replay_block(Imu)
ReplayStarSensor = make_replay_block(StarSensor)
ReplayAltimeter = make_replay_block(Altimeter)
ReplayOdometer = make_replay_block(Odometer)

#: component replaced -> replay block class
REPLAY_BLOCKS = {"imu": ReplayImu, "star_sensor": ReplayStarSensor, "altimeter": ReplayAltimeter,
                 "odometer": ReplayOdometer}

