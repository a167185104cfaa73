"""A sampling clock shared by the periodic sensors (altimeter, odometer)."""

from __future__ import annotations

import math


class SampleClock:
    """Samples at ``t0 + k / rate`` for k = 1, 2, ...; tells which steps hold one."""

    def __init__(self, t0_s: float, rate_hz: float):
        self.t0_s = t0_s
        self.rate_hz = rate_hz
        self.next_k = 1

    def due(self, t_end_s: float) -> bool:
        """True if a sample falls in the step ending at ``t_end_s`` (then advance)."""
        if t_end_s >= self.t0_s + self.next_k / self.rate_hz - 1e-9:
            self.next_k = int(math.floor((t_end_s - self.t0_s) * self.rate_hz + 1e-9)) + 1
            return True
        return False

    def state(self) -> tuple:
        return (self.t0_s, self.rate_hz, self.next_k)

    @classmethod
    def from_state(cls, st: tuple) -> "SampleClock":
        c = cls(st[0], st[1])
        c.next_k = st[2]
        return c
