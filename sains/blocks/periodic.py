"""A sampling clock shared by the periodic sensors (altimeter, odometer)."""

from __future__ import annotations

import math

#: Clock tolerance, as a fraction of a sample interval.  A master that keeps time by
#: repeated addition drifts: ecos is 1.6e-10 s off after 1000 s of 0.1 s steps, which an
#: absolute 1e-9 tolerance on a 100 Hz sample clock could not absorb (a step then took 9
#: samples and the next 11).  A millionth of an interval absorbs such drift for years of
#: simulated time, and is far below any real timing difference.
CLOCK_TOL = 1e-6


def samples_until(t_s: float, rate_hz: float, t0_s: float = 0.0) -> int:
    """Number of samples ``t0 + k / rate`` (k >= 1) at or before ``t_s``, drift-tolerant."""
    return int(math.floor((t_s - t0_s) * rate_hz + CLOCK_TOL))


class SampleClock:
    """Samples at ``t0 + k / rate`` for k = 1, 2, ...; tells which steps hold one."""

    def __init__(self, t0_s: float, rate_hz: float):
        self.t0_s = t0_s
        self.rate_hz = rate_hz
        self.next_k = 1

    def due(self, t_end_s: float) -> bool:
        """True if a sample falls in the step ending at ``t_end_s`` (then advance)."""
        if samples_until(t_end_s, self.rate_hz, self.t0_s) >= self.next_k:
            self.next_k = samples_until(t_end_s, self.rate_hz, self.t0_s) + 1
            return True
        return False

    def state(self) -> tuple:
        return (self.t0_s, self.rate_hz, self.next_k)

    @classmethod
    def from_state(cls, st: tuple) -> "SampleClock":
        c = cls(st[0], st[1])
        c.next_k = st[2]
        return c


class PeriodicSensor:
    """Mixin for a sensor sampled at ``rate_hz`` with its own seeded generator.

    The block calls :meth:`_setup_periodic` in ``setup``; ``step`` then calls
    :meth:`sample` (implemented by the sensor) at each sample time.
    """

    def _setup_periodic(self) -> None:
        import numpy as np

        self.rng = np.random.Generator(np.random.PCG64(self.param("seed")))
        self.clock = SampleClock(self.time_s, self.param("rate_hz"))
        from ..faults import FaultSet
        self.fault_set = FaultSet.for_block(self)

    def setup(self) -> None:
        self._setup_periodic()

    def step(self, t_s: float, dt_s: float) -> None:
        t1 = t_s + dt_s
        if self.clock.due(t1):
            self.sample(t1)

    def sample(self, t_s: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _internal_state(self) -> dict:
        from ..block import rng_state
        return {"rng": rng_state(self.rng), "clock": self.clock.state(), "faults": self.fault_set.get_state()}

    def _restore_internal_state(self, st: dict) -> None:
        from ..block import rng_from_state
        self.rng = rng_from_state(st["rng"])
        self.clock = SampleClock.from_state(st["clock"])
        if "faults" in st:
            self.fault_set.set_state(st["faults"])

    def _apply_faults(self, t1: float, value_port: str, valid_port: str, time_port: str) -> None:
        """The scheduled faults (:mod:`sains.faults`) on the sample just taken."""
        fs = self.fault_set
        x, lost = fs.apply_values(t1, self.fault_channel, self.out(value_port))
        self.out(value_port)[:] = x
        if lost:
            self.out(valid_port)[0] = 0
        self.out(time_port)[0] += fs.time_shift(t1, self.fault_channel)
