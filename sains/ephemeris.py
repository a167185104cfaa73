"""Barycentric states of the Sun, Mars and the Moon from JPL DE421.

The kernel is the ``de421.bsp`` shipped by the ``skyfield-data`` package
(Folkner, Williams and Boggs 2008, IPN Progress Report 42-178), opened with
``jplephem.spk.SPK.open``.  Positions are ICRF (SPICE's ``J2000``), metres;
velocities m/s; the argument is TDB seconds past J2000 (``t_tdb_s``).

The segments of DE421 are SPK type 2 (Chebyshev position polynomials, the
velocity being their derivative).  jplephem's own ``compute_and_differentiate``
costs ~85 us per segment, which would use the whole budget of the navigation
filter's star update, so the coefficients are taken once from jplephem's
``Segment.load_array()`` and the series are summed here (~5 us per
segment).  This is the same arithmetic -- interval lookup as jplephem's
``generate`` (the final instant of the span belongs to the last record),
``s = 2 (t - t_start) / intlen - 1``, ``x = sum_k c_k T_k(s)``,
``dx/dt = (2 / intlen) sum_k c_k T_k'(s)`` -- and ``tests/test_almanac.py``
checks it against jplephem to a millimetre.

Chains of segments (DE421 has 499 relative to the Mars barycentre 4 and 301
relative to the Earth-Moon barycentre 3):

* Mars    = (0 -> 4) + (4 -> 499)
* Moon    = (0 -> 3) + (3 -> 301)
* Sun     = (0 -> 10)
* Earth   = (0 -> 3) + (3 -> 399)
* Jupiter and Saturn barycentres = (0 -> 5), (0 -> 6) (light deflection)
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import native
from .constants import J2000_JD_TDB, SECONDS_PER_DAY
from .errors import SainsInputError

__all__ = ["Ephemeris", "load_ephemeris", "barycentric_state", "default_kernel_path", "TARGETS"]

#: Target name -> chain of (centre, target) NAIF segments summed from the barycentre.
TARGETS: dict[str, tuple[tuple[int, int], ...]] = {
    "sun": ((0, 10),),
    "mars": ((0, 4), (4, 499)),
    "moon": ((0, 3), (3, 301)),
    "earth": ((0, 3), (3, 399)),
    "mars barycenter": ((0, 4),),
    "earth barycenter": ((0, 3),),
    "jupiter barycenter": ((0, 5),),
    "saturn barycenter": ((0, 6),),
}

_KM = 1000.0  # metres per kilometre (the kernel's unit)


def default_kernel_path() -> Path:
    """``de421.bsp`` of the installed ``skyfield-data`` package."""
    try:
        import skyfield_data
    except ImportError:  # the path is then reported as missing by load_ephemeris
        return Path("de421.bsp")
    # the package's data folder, read directly: get_skyfield_data_path() also warns about
    # the expiry of finals2000A.all (Earth orientation), which sains never uses
    return Path(skyfield_data.__file__).resolve().parent / "data" / "de421.bsp"


@dataclass(frozen=True)
class _ChebSegment:
    """One SPK type-2 segment as plain arrays."""

    centre: int
    target: int
    init_s: float  #: TDB seconds past J2000 at the start of the first record
    intlen_s: float  #: record length, s
    n_records: int
    coef_km: np.ndarray  #: (n_records, 3, n_coef), natural (ascending) order: a view of the kernel's records
    start_s: float  #: first covered instant (segment summary), TDB s
    end_s: float  #: last covered instant, TDB s

    def state(self, t_tdb_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (km) and velocity (km/s) of target relative to centre."""
        index, offset = divmod(t_tdb_s - self.init_s, self.intlen_s)
        index = int(index)
        if index == self.n_records:  # the very end of the span, as jplephem
            index -= 1
            offset += self.intlen_s
        c = self.coef_km[index]
        n = c.shape[1]
        s = 2.0 * offset / self.intlen_s - 1.0
        # T_k(s) and dT_k/ds by the three-term recurrences
        two_s = 2.0 * s
        t0, t1, d0, d1 = 1.0, s, 0.0, 1.0
        td = [t0, d0, t1, d1]
        for _ in range(2, n):
            t0, t1, d0, d1 = t1, two_s * t1 - t0, d1, 2.0 * t1 + two_s * d1 - d0
            td += (t1, d1)
        # (3, 2): position, d/ds, each a sum from the first coefficient to the last (accumulate adds in turn;
        # sains/native/ephemeris.c transcribes it), where a matrix product left the order to BLAS
        pv = np.add.accumulate(c[:, :, None] * np.array(td).reshape(1, n, 2), axis=1)[:, -1]
        return pv[:, 0], pv[:, 1] * (2.0 / self.intlen_s)


def _records(coef: np.ndarray) -> np.ndarray:
    """jplephem's coefficients of a segment (3, n_records, n_coef) as (n_records, 3, n_coef), in place.

    jplephem maps the kernel's file: each record is its midpoint and radius, then the 3 x n_coef
    coefficients, so the transposed view has a record's coefficients together with a record stride of
    3 n_coef + 2.  Read in place, a run touches the pages of the few records it uses; a contiguous copy
    of the fifteen segments of DE421 took 31 ms and 16.8 MB at every start.  A kernel of the other byte
    order, or a layout without contiguous records, is copied to native doubles as before."""
    view = np.transpose(coef, (1, 0, 2))
    if (view.dtype == np.float64 and view.dtype.isnative and view.strides[2] == 8
            and view.strides[1] == 8 * view.shape[2] and view.strides[0] % 8 == 0
            and view.strides[0] >= 8 * view.shape[1] * view.shape[2]):
        return view
    return np.ascontiguousarray(view, dtype=np.float64)


class Ephemeris:
    """A JPL planetary ephemeris (SPK type 2), opened once.

    Use :func:`load_ephemeris`, which caches one instance per kernel file.
    """

    def __init__(self, path: str | Path):
        from jplephem.spk import SPK  # imported here: sains imports fast without it

        p = Path(path)
        if not p.is_file():
            raise SainsInputError("ephemeris", str(path),
                                  "file does not exist (DE421 comes with: pip install skyfield-data)")
        try:
            kernel = SPK.open(str(p))
        except (OSError, ValueError) as exc:
            raise SainsInputError("ephemeris", str(path), f"is not a readable SPK kernel ({exc})") from None
        self.path = p
        self.name = p.stem.upper()  # "DE421"
        self._kernel = kernel
        self._segments: dict[tuple[int, int], _ChebSegment] = {}
        self._chains: dict[tuple[str, ...], tuple] = {}
        #: the last :meth:`states` (t, targets, positions, velocities), read-only: the star camera and
        #: the filter ask for the same epoch in turn (a frame's time), from one process-wide instance
        self._last: tuple | None = None
        for seg in kernel.segments:
            if seg.data_type != 2:
                continue
            init_jd, intlen_d, coef = seg.load_array()  # coef (3, n_records, n_coef), km
            self._segments[(seg.center, seg.target)] = _ChebSegment(
                seg.center, seg.target,
                (init_jd - J2000_JD_TDB) * SECONDS_PER_DAY, intlen_d * SECONDS_PER_DAY,
                coef.shape[1], _records(coef), float(seg.start_second), float(seg.end_second))
        #: the compiled kernel's view of the segments (sains/native/ephemeris.c): per segment its five numbers
        #: and the address of its coefficients, in the segments' order (_seg_index); per targets, the chains' indices
        self._seg_index = {pair: j for j, pair in enumerate(self._segments)}
        self._seg_table = np.array([(g.init_s, g.intlen_s, g.n_records, g.coef_km.shape[2],
                                     g.coef_km.strides[0] // 8) for g in self._segments.values()],
                                   dtype=float).reshape(-1, 5)
        self._seg_coef = (ctypes.c_void_p * max(len(self._segments), 1))(
            *(g.coef_km.ctypes.data for g in self._segments.values()))
        self._seg_table_at = self._seg_table.ctypes.data
        self._native_chains: dict[tuple, tuple] = {}
        self.start_tdb_s = max(s.start_s for s in self._segments.values()) if self._segments else math.nan
        self.end_tdb_s = min(s.end_s for s in self._segments.values()) if self._segments else math.nan

    def __repr__(self) -> str:
        return f"Ephemeris({str(self.path)!r})"

    def describe(self) -> dict:
        """A JSON-ready record of the kernel in use."""
        return {"ephemeris": self.name, "path": str(self.path),
                "start_tdb_s": self.start_tdb_s, "end_tdb_s": self.end_tdb_s}

    def _chain(self, target: str) -> tuple[_ChebSegment, ...]:
        key = target.strip().lower() if isinstance(target, str) else target
        if key not in TARGETS:
            raise SainsInputError("target", target, "allowed values are " + ", ".join(TARGETS))
        chain = []
        for pair in TARGETS[key]:
            seg = self._segments.get(pair)
            if seg is None:
                raise SainsInputError("ephemeris", str(self.path),
                                      f"has no type-2 segment {pair[0]} -> {pair[1]} needed for {key}")
            chain.append(seg)
        return tuple(chain)

    def states(self, targets: tuple[str, ...], t_tdb_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Barycentric ICRF positions (k,3) m and velocities (k,3) m/s of several targets at once
        (read-only arrays: the last answer is kept and given again for the same time and targets)."""
        t = float(t_tdb_s)
        last = self._last
        if last is not None and last[0] == t and last[1] == targets:
            return last[2], last[3]
        chains = self._chains.get(targets)
        if chains is None:
            chains = self._chains[targets] = tuple(self._chain(t) for t in targets)
        self._check_time(t_tdb_s, t)
        kernel = native.EPHEMERIS
        if kernel is not None and len(chains) <= 16:  # compiled: the same bits
            nc = self._native_chains.get(targets)
            if nc is None:
                flat = []
                for chain in chains:
                    flat += [len(chain), *(self._seg_index[(g.centre, g.target)] for g in chain)]
                arr = np.array(flat, dtype=np.intc)
                nc = self._native_chains[targets] = (arr, arr.ctypes.data)
            out = np.empty((2, len(chains), 3))
            at = out.ctypes.data
            if kernel(len(chains), nc[1], self._seg_table_at, self._seg_coef, t, _KM, at,
                      at + 24 * len(chains)) == 0:
                pos, vel = out[0], out[1]
                pos.setflags(write=False)
                vel.setflags(write=False)
                self._last = (t, tuple(targets), pos, vel)
                return pos, vel
        pos = np.zeros((len(chains), 3))
        vel = np.zeros((len(chains), 3))
        for i, chain in enumerate(chains):
            for seg in chain:
                p, v = seg.state(t)
                pos[i] += p
                vel[i] += v
        pos, vel = pos * _KM, vel * _KM
        pos.setflags(write=False)
        vel.setflags(write=False)
        self._last = (t, tuple(targets), pos, vel)
        return pos, vel

    def _check_time(self, t_tdb_s, t: float) -> None:
        if not (self.start_tdb_s <= t <= self.end_tdb_s):  # also rejects NaN
            raise SainsInputError(
                "t_tdb_s", t_tdb_s,
                f"outside the span of {self.path.name} "
                f"[{self.start_tdb_s:.0f}, {self.end_tdb_s:.0f}] s TDB past J2000")

    def state(self, target: str, t_tdb_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Barycentric ICRF position (m) and velocity (m/s) of ``target`` at ``t_tdb_s``.

        ``target`` is one of :data:`TARGETS` (``"mars"``, ``"moon"``, ``"sun"``...).
        """
        chain = self._chain(target)
        t = float(t_tdb_s)
        self._check_time(t_tdb_s, t)
        pos = np.zeros(3)
        vel = np.zeros(3)
        for seg in chain:
            p, v = seg.state(t)
            pos += p
            vel += v
        return pos * _KM, vel * _KM


_CACHE: dict[str, Ephemeris] = {}


def load_ephemeris(path: str | Path | None = None) -> Ephemeris:
    """The ephemeris in ``path`` (default DE421 from skyfield-data), opened once per process."""
    p = Path(path) if path is not None else default_kernel_path()
    key = str(p.resolve()) if p.exists() else str(p)
    eph = _CACHE.get(key)
    if eph is None:
        eph = Ephemeris(p)
        _CACHE[key] = eph
    return eph


def barycentric_state(target: str, t_tdb_s: float,
                      path: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric ICRF position (m) and velocity (m/s) of Mars, the Moon or the Sun.

    Parameters
    ----------
    target : ``"mars"`` (4 + 499), ``"moon"`` (3 + 301), ``"sun"`` (10), or another
        name of :data:`TARGETS`.
    t_tdb_s : TDB seconds past J2000.
    path : the SPK kernel; default ``de421.bsp`` of skyfield-data.
    """
    return load_ephemeris(path).state(target, t_tdb_s)
