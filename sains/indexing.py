"""IMU indexing: the case turned about a fixed axis through a schedule of angles.

An indexing schedule is a periodic, piecewise-linear angle ``psi(t)`` about an
axis ``a`` fixed in the case: the case dwells at each angle of a list, turns at
a constant rate to the next, and after the last turns back to the first (the
signed differences of the list, so a turntable's cables unwind).  Continuous
carouseling is the one-segment schedule ``psi = rate t``.

The case attitude is ``q_lc(t) = q_lc0 (x) q(a psi(t))``, so ``mat_lc(t) =
mat_lc0 R(a, psi)`` and a vector ``v_l`` fixed in l is seen in the case as
``R(a, psi)^T mat_lc0^T v_l``.  With ``psi`` linear on a piece, its integral
has the closed form (Rodrigues' formula integrated term by term):

    int R(a, psi)^T v dt = v Ic - (a x v) Is + a (a . v) (dt - Ic),
    Ic = int cos(psi) dt = dt cos(psi_m) sinc(delta / 2),
    Is = int sin(psi) dt = dt sin(psi_m) sinc(delta / 2),

with ``delta = rate dt`` and ``psi_m`` the mid-piece angle.  This gives the
truth IMU the exact step means of the specific force and angular rate of the
turning case (:func:`rotating_mean`), even when a step straddles the start or
end of a turn (:meth:`IndexSchedule.pieces` splits it there).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .geodesy import cross3, cross_rows

__all__ = ["IndexSchedule", "rotating_mean", "sinc", "star_smear_variances"]


def sinc(x: float) -> float:
    """``sin(x) / x`` (unnormalised), with its series below 1e-4."""
    if abs(x) < 1e-4:
        return 1.0 - x * x / 6.0
    return math.sin(x) / x


def rotating_mean(axis: np.ndarray, v: np.ndarray, psi0_rad: float, rate_radps: float, dt_s: float) -> np.ndarray:
    """``int_0^dt R(a, psi0 + rate t)^T v dt``: a fixed vector seen from a case turning about ``a``.

    ``axis`` is a unit vector; the closed form is in the module docstring.
    """
    half = 0.5 * rate_radps * dt_s
    psi_m = psi0_rad + half
    k = dt_s * sinc(half)
    ic, is_ = k * math.cos(psi_m), k * math.sin(psi_m)
    return v * ic - cross3(axis, v) * is_ + axis * (float(axis @ v) * (dt_s - ic))


@dataclass(frozen=True)
class IndexSchedule:
    """A periodic piecewise-linear angle: segment ``k`` starts at ``starts_s[k]`` (within a
    period) at angle ``psi0_rad[k]`` and turns at ``rate_radps[k]``; ``period_s`` is inf for a
    continuous rotation."""

    starts_s: tuple[float, ...]
    psi0_rad: tuple[float, ...]
    rate_radps: tuple[float, ...]
    period_s: float

    @classmethod
    def discrete(cls, angles_rad, dwell_s: float, rate_radps: float) -> "IndexSchedule":
        """Dwell ``dwell_s`` at each angle, turn at ``|rate_radps|`` to the next (after the last,
        back to the first).  Angles are relative to the first (the case starts at ``q_lc0``)."""
        ang = [float(a) - float(angles_rad[0]) for a in angles_rad]
        r = abs(float(rate_radps))
        if len(ang) < 2 or not r > 0.0 or not dwell_s >= 0.0:
            raise ValueError("an index schedule needs two angles or more, a rate > 0 and a dwell >= 0")
        starts, psi, rate = [], [], []
        t = 0.0
        for k, a in enumerate(ang):
            nxt = ang[(k + 1) % len(ang)]
            if dwell_s > 0.0:
                starts.append(t), psi.append(a), rate.append(0.0)
                t += dwell_s
            d = nxt - a
            if d != 0.0:
                starts.append(t), psi.append(a), rate.append(math.copysign(r, d))
                t += abs(d) / r
        if not t > 0.0:
            raise ValueError("an index schedule must take time (a dwell > 0 or two different angles)")
        return cls(tuple(starts), tuple(psi), tuple(rate), t)

    @classmethod
    def continuous(cls, rate_radps: float) -> "IndexSchedule":
        """Carouseling: ``psi = rate t``."""
        return cls((0.0,), (0.0,), (float(rate_radps),), math.inf)

    def _locate(self, t_s: float) -> tuple[float, int]:
        """(start time of the period containing ``t_s``, segment index)."""
        if math.isinf(self.period_s):
            return 0.0, 0
        n = math.floor(t_s / self.period_s)
        tp = t_s - n * self.period_s
        k = bisect.bisect_right(self.starts_s, tp) - 1  # np.searchsorted(..., side="right"), on the tuple
        return n * self.period_s, max(k, 0)

    def _seg_end(self, base: float, k: int) -> float:
        if math.isinf(self.period_s):
            return math.inf
        return base + (self.starts_s[k + 1] if k + 1 < len(self.starts_s) else self.period_s)

    def angle_rate(self, t_s: float) -> tuple[float, float]:
        """``(psi, dpsi/dt)`` at ``t_s``."""
        base, k = self._locate(t_s)
        r = self.rate_radps[k]
        return self.psi0_rad[k] + r * (t_s - base - self.starts_s[k]), r

    def pieces(self, t0_s: float, t1_s: float) -> list[tuple[float, float, float, float]]:
        """``[(ta, tb, psi(ta), rate)]``: ``[t0, t1]`` cut where the rate changes."""
        out = []
        t = t0_s
        while t < t1_s:
            base, k = self._locate(t)
            end = min(self._seg_end(base, k), t1_s)
            if end <= t:  # rounding at a segment boundary: step into the next one
                end = min(math.nextafter(t, math.inf), t1_s)
                base, k = self._locate(end)
                end = min(self._seg_end(base, k), t1_s)
            r = self.rate_radps[k]
            out.append((t, end, self.psi0_rad[k] + r * (t - base - self.starts_s[k]), r))
            t = end
        return out

    def mean_seen(self, axis: np.ndarray, v: np.ndarray, t0_s: float, t1_s: float) -> np.ndarray:
        """Mean over ``[t0, t1]`` of ``R(a, psi(t))^T v`` (exact; ``v`` fixed)."""
        acc = np.zeros(3)
        for ta, tb, psi, r in self.pieces(t0_s, t1_s):
            acc += rotating_mean(axis, v, psi, r, tb - ta)
        return acc / (t1_s - t0_s)


def star_smear_variances(exposure_s: float, omega_ic_c_radps: np.ndarray, s_c: np.ndarray) -> np.ndarray:
    """Variance per axis a star's smear adds, for each direction (row) of ``s_c`` (n x 3): a uniform
    streak of length ``exposure |omega x s|`` (the star's apparent motion over the exposure) has the RMS
    ``length / sqrt(12)`` about its centre, the direction at mid-exposure."""
    s_c = np.asarray(s_c, dtype=float)
    if exposure_s <= 0.0:
        return np.zeros(len(s_c))
    streak = exposure_s * cross_rows(omega_ic_c_radps, s_c)
    return np.einsum("ja,ja->j", streak, streak) / 12.0
