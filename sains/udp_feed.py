"""The receiving end of one sensor stream over UDP (the network mode of the replay blocks).

A :class:`UdpFeed` binds one UDP port (loopback by default) and hands the filter, for each
communication point, the packet whose time tag is that point (within the replay blocks' TIME_TOL):

* **bounded queue**: at most ``queue_max`` packets wait; when it is full the oldest is dropped
  (counted ``overflow``);
* **duplicates** (a sequence number already received) are dropped and counted;
* **reordering**: a packet older than the newest received is still used if it is not consumed yet
  (counted ``reordered``);
* **late**: a packet for a time already passed is dropped (counted ``late``);
* **lost**: sequence numbers never received between the first and the newest (``lost``), and the
  communication points whose packet did not come before its deadline (``missed``);
* **malformed** datagrams (bad magic, length or CRC, wrong stream, wrong number of values) are counted
  and ignored; a well-formed packet of another format version is a configuration error
  (:class:`~sains.errors.SainsInputError`).

A thread receives the datagrams into the queue while the filter computes.  The packet of the start
point (the first communication point) is awaited up to ``first_timeout_s``; the deadlines of the
others are anchored at the arrival of the first packet after it (wall time ``w0`` for its time tag
``t0``, since a rig waits for the filter's first navigation packet before it starts its clock): the
packet of ``t`` is awaited until ``w0 + (t - t0) + slack_s`` by the wall clock.  An empty datagram is
a rig's probe and is ignored.
"""

from __future__ import annotations

import errno
import socket
import threading
import time

import numpy as np

from .errors import SainsInputError
from .packets import PacketError, PacketVersionError, decode

__all__ = ["UdpFeed", "parse_udp_url", "QUEUE_MAX", "SLACK_S", "FIRST_PACKET_TIMEOUT_S"]

QUEUE_MAX = 1024  #: packets waiting at most (10 s of a 100 Hz stream)
SLACK_S = 0.25  #: how long past its nominal arrival a packet is awaited
FIRST_PACKET_TIMEOUT_S = 60.0  #: how long the first packet is awaited


def parse_udp_url(url: str, field: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> (host, port)."""
    rest = url[len("udp://"):] if url.startswith("udp://") else url
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SainsInputError(field, url, "must be udp://HOST:PORT with a port from 1 to 65535")
    return host, int(port)


class UdpFeed:
    """One stream: ``type_id`` packets of ``n_values`` values, received on ``host:port`` by a thread."""

    def __init__(self, host: str, port: int, type_id: int, n_values: int, field: str,
                 queue_max: int = QUEUE_MAX, slack_s: float = SLACK_S,
                 first_timeout_s: float = FIRST_PACKET_TIMEOUT_S, time_tol: float = 1e-9):
        self.type_id, self.n_values, self.field = type_id, n_values, field
        self.queue_max, self.slack_s = queue_max, slack_s
        self.first_timeout_s, self.time_tol = first_timeout_s, time_tol
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            why = "is in use by another process" if exc.errno == errno.EADDRINUSE else \
                f"cannot be bound ({exc.strerror or exc})"
            raise SainsInputError(field, f"udp://{host}:{port}", why) from None
        self.url = f"udp://{host}:{port}"
        self.pending: dict[int, tuple] = {}  # seq -> (time tag, values, send ns, receive ns)
        self.received: set[int] = set()
        self.counts = {"received": 0, "duplicates": 0, "reordered": 0, "late": 0, "overflow": 0, "malformed": 0,
                       "missed": 0, "used": 0}
        self.first_seq = self.max_seq = None
        self.anchor: tuple[float, float] | None = None  # (wall s, time tag s) of the deadlines' origin
        self.consumed_t = -np.inf
        self.latencies_ns: list[int] = []  # receive - send of every used packet
        self.error: SainsInputError | None = None
        self.cond = threading.Condition()
        self.closed = False
        self.thread = threading.Thread(target=self._loop, name=f"udp-feed-{port}", daemon=True)
        self.thread.start()

    # -- receiving (the feed's thread) ----------------------------------------------------------
    def _loop(self) -> None:
        self.sock.settimeout(0.1)
        while not self.closed:
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return  # closed
            now = time.time_ns()
            with self.cond:
                self._take_datagram(data, now)
                self.cond.notify_all()

    def _take_datagram(self, data: bytes, now_ns: int) -> None:
        if not data:
            return  # a rig's probe (is anyone listening?)
        try:
            p = decode(data)
        except PacketVersionError as exc:
            self.error = self.error or SainsInputError(self.field, self.url, str(exc))
            return
        except PacketError:
            self.counts["malformed"] += 1
            return
        if p.type_id != self.type_id or p.values.size != self.n_values:
            self.counts["malformed"] += 1
            return
        self.counts["received"] += 1
        if p.seq in self.received:
            self.counts["duplicates"] += 1
            return
        self.received.add(p.seq)
        if self.first_seq is None:
            self.first_seq = self.max_seq = p.seq
        elif p.seq < self.max_seq:
            self.counts["reordered"] += 1
        self.max_seq = max(self.max_seq, p.seq)
        self.first_seq = min(self.first_seq, p.seq)
        if p.time_tag_s < self.consumed_t - self.time_tol * max(1.0, abs(self.consumed_t)):
            self.counts["late"] += 1
            return
        if self.anchor is None and self.consumed_t > -np.inf:  # the first packet after the start point
            self.anchor = (time.monotonic(), p.time_tag_s)
        if len(self.pending) >= self.queue_max:
            del self.pending[min(self.pending)]
            self.counts["overflow"] += 1
        self.pending[p.seq] = (p.time_tag_s, p.values, p.send_time_ns, now_ns)

    # -- the filter's side ------------------------------------------------------------------------
    def _find(self, t_s: float):
        tol = self.time_tol * max(1.0, abs(t_s))
        found = None
        for seq, item in list(self.pending.items()):
            if abs(item[0] - t_s) <= tol:
                found = self.pending.pop(seq)
            elif item[0] < t_s - tol:
                del self.pending[seq]  # superseded: a point this component is not stepped at
        return found

    def take(self, t_s: float):
        """The values for communication point ``t_s`` and their send time (ns), or None if it did not come
        in time (counted ``missed``).  The start point waits up to ``first_timeout_s``."""
        with self.cond:
            entered = time.monotonic()
            while True:
                if self.error is not None:
                    raise self.error
                found = self._find(t_s)
                if found is not None:
                    break
                if self.anchor is not None:
                    deadline = self.anchor[0] + (t_s - self.anchor[1]) + self.slack_s
                else:  # the start point, or nothing since it yet (a rig waiting for the start solution)
                    deadline = entered + self.first_timeout_s
                left = deadline - time.monotonic()
                if left <= 0.0:
                    break
                self.cond.wait(left)
            if found is None and self.consumed_t == -np.inf:
                raise SainsInputError(self.field, self.url, f"received no packet for the start time within "
                                      f"{self.first_timeout_s:g} s (is the rig running?)")
            self.consumed_t = t_s
            if found is None:
                self.counts["missed"] += 1
                return None
            self.counts["used"] += 1
            self.latencies_ns.append(found[3] - found[2])
            return found[1], found[2]

    def stats(self) -> dict:
        with self.cond:
            span = 0 if self.first_seq is None else self.max_seq - self.first_seq + 1
            return {**self.counts, "lost": span - len(self.received), "last_seq": self.max_seq}

    def close(self) -> None:
        self.closed = True
        self.sock.close()
        self.thread.join(timeout=1.0)
