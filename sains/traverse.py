"""A scripted rover traverse: legs of driving and stopping over a terrain profile.

A traverse is a list of legs.  A *drive* leg turns the rover in place to its
heading (at ``turn_rate``, about the local vertical), then drives: the
horizontal speed rises from 0 to the leg's speed over ``ramp_s`` with a
raised-cosine acceleration, cruises, and falls back to 0 over ``ramp_s`` (so
the acceleration is continuous and the rover is at rest between legs).  Its
``duration_s`` is the driving time, ramps included, and its horizontal
distance ``speed (duration - ramp)``.  A *stop* leg rests ``duration_s`` and
may index the IMU through an :class:`~sains.indexing.IndexSchedule` (whole
periods, then at rest at the first angle).

The terrain is a profile along the path: with ``S`` the horizontal distance
travelled, the height is ``h(S) = h0 + tan(slope) S + sum_k A_k (sin(2 pi S /
L_k + p_k) - sin(p_k))`` and the cross-slope (roll) ``phi(S) = sum_k B_k sin(2 pi S / L'_k
+ p'_k)``, with seeded phases and amplitudes set so that the roughness of the
pitch and of the roll both have the RMS ``roughness``.  The rover's forward
axis (case y) follows the path: heading ``psi`` clockwise from north, pitch
``atan(h'(S))`` about the case x axis, roll about y (the site convention of
:mod:`orchestrator.scenario`).  Everything is analytic in time but latitude
and longitude, which :class:`Traverse` integrates (eq. 13) with RK4.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .attitude import quat_mult, quat_to_mat, rotvec_to_quat
from .geodesy import radii_of_curvature

__all__ = ["Leg", "Terrain", "Traverse", "leg_distance_m", "latitude_extent", "MAX_ABS_LAT_RAD",
           "terrain_from_params", "start_attitude"]

#: wavelengths of the roughness relative to terrain_wavelength (incommensurate: 1, 1/phi, 1/phi^2)
_ROUGH_RATIOS = (1.0, 0.6180339887498949, 0.3819660112501051)
#: largest RK4 sub-step of the latitude/longitude integration (s): below 1e-12 m over a 0.1 m/s leg
RK4_MAX_STEP_S = 0.05


@dataclass(frozen=True)
class Leg:
    heading_rad: float
    speed_mps: float  # 0 for a stop
    duration_s: float  # driving time (ramps included) or stop time
    index: bool = False  # a stop that indexes the IMU


def leg_distance_m(leg: Leg, ramp_s: float) -> float:
    """Horizontal distance of a leg: ``speed (duration - ramp)`` for a drive, 0 for a stop."""
    return leg.speed_mps * (leg.duration_s - ramp_s) if leg.speed_mps > 0.0 else 0.0


class Terrain:
    """The height and cross-slope profile along the path (seeded)."""

    def __init__(self, h0_m: float, slope_rad: float, roughness_rad: float, wavelength_m: float,
                 rng: np.random.Generator):
        self.h0, self.grade = h0_m, math.tan(slope_rad)
        n = len(_ROUGH_RATIOS)
        self.k_h = [2 * math.pi / (wavelength_m * r) for r in _ROUGH_RATIOS]
        self.k_r = [1.1 * k for k in self.k_h]
        self.p_h = [float(x) for x in rng.uniform(0.0, 2 * math.pi, n)]
        self.p_r = [float(x) for x in rng.uniform(0.0, 2 * math.pi, n)]
        # slope amplitude of each sinusoid: RMS of sum_k a_k cos(...) is sqrt(sum a_k^2 / 2)
        self.a = roughness_rad * math.sqrt(2.0 / n)
        self.h_off = sum(self.a / k * math.sin(p) for k, p in zip(self.k_h, self.p_h))
        self.rough = roughness_rad > 0.0

    def height(self, s: float) -> tuple[float, float, float]:
        """``(h, dh/dS, d2h/dS2)``."""
        if not self.rough:
            return self.h0 + self.grade * s, self.grade, 0.0
        h, hp, hpp = self.h0 + self.grade * s - self.h_off, self.grade, 0.0
        a = self.a
        for k, p in zip(self.k_h, self.p_h):
            sn, cs = math.sin(k * s + p), math.cos(k * s + p)
            h += a / k * sn
            hp += a * cs
            hpp -= a * k * sn
        return h, hp, hpp

    def roll(self, s: float) -> tuple[float, float]:
        """``(phi, dphi/dS)``."""
        if not self.rough:
            return 0.0, 0.0
        phi = dphi = 0.0
        for k, p in zip(self.k_r, self.p_r):
            phi += self.a * math.sin(k * s + p)
            dphi += self.a * k * math.cos(k * s + p)
        return phi, dphi


def _ramp(tau: float, ramp_s: float, v: float) -> tuple[float, float, float]:
    """Raised-cosine start from rest: ``(s, ds/dt, d2s/dt2)`` at ``tau`` in [0, ramp]."""
    w = 2 * math.pi / ramp_s
    k = v / ramp_s
    return (k * (0.5 * tau * tau + (math.cos(w * tau) - 1.0) / (w * w)), k * (tau - math.sin(w * tau) / w),
            k * (1.0 - math.cos(w * tau)))


class Traverse:
    """The rover's motion in time: phases, terrain, and the integrated latitude and longitude."""

    #: the turntable's home-angle error (rad, about the case z axis): at its home angle the case is
    #: turned by this from the rover body (set by the vehicle block; zero: exactly home)
    home_offset_rad = 0.0

    def __init__(self, body, lat0_rad: float, lon0_rad: float, heading0_rad: float, legs, turn_rate_radps: float,
                 ramp_s: float, terrain: Terrain, schedule=None):
        self.body, self.terrain, self.schedule = body, terrain, schedule
        self.ramp = ramp_s
        # phases: (t_start, t_end, kind, data); kinds: turn (psi0, rate), drive (S0, speed, psi), rest (psi,
        # index start or None)
        ph = []
        t, s_acc, psi = 0.0, 0.0, heading0_rad
        for leg in legs:
            if leg.speed_mps > 0.0:
                d = (leg.heading_rad - psi + math.pi) % (2 * math.pi) - math.pi  # the shorter way round
                if d != 0.0:
                    dur = abs(d) / turn_rate_radps
                    ph.append((t, t + dur, "turn", (psi, math.copysign(turn_rate_radps, d))))
                    t += dur
                psi = psi + d
                ph.append((t, t + leg.duration_s, "drive", (s_acc, leg.speed_mps, psi, leg.duration_s)))
                t += leg.duration_s
                s_acc += leg_distance_m(leg, ramp_s)
            else:
                idx = None
                if leg.index and schedule is not None:
                    n = math.floor(leg.duration_s / schedule.period_s)
                    idx = (t, t + n * schedule.period_s) if n > 0 else None
                ph.append((t, t + leg.duration_s, "rest", (psi, idx)))
                t += leg.duration_s
        self.phases = ph
        self.t_end = t
        self.distance_m = s_acc
        self.starts = [p[0] for p in ph]
        s_at, s_run = [], 0.0  # distance at the start of each phase
        for a, b, kind, data in ph:
            s_at.append(s_run)
            if kind == "drive":
                s_run = data[0] + data[1] * (data[3] - ramp_s)
        self.s_at = s_at
        self._cuts = self._all_breakpoints()
        self.final_heading = psi
        # RK4 state of (lat, lon): the latest point reached, and the step start to go back to
        self._state = (0.0, lat0_rad, lon0_rad)
        self._mark = self._state
        self._kcache: dict[float, tuple] = {}

    def _all_breakpoints(self) -> list[float]:
        pts = []
        for a, b, kind, data in self.phases:
            pts += [a, b]
            if kind == "drive":
                pts += [a + self.ramp, b - self.ramp]
            elif kind == "rest" and data[1] is not None:
                i0, i1 = data[1]
                n = round((i1 - i0) / self.schedule.period_s)
                pts += [i0 + k * self.schedule.period_s + s for k in range(n) for s in self.schedule.starts_s]
                pts.append(i1)
        return sorted(set(pts))

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        """The times in (t0, t1) where a derivative of the motion jumps."""
        pts = self._cuts
        return pts[bisect.bisect_right(pts, t0):bisect.bisect_left(pts, t1)]

    def _phase_index(self, t: float) -> int | None:
        """The index of the phase holding ``t``; None after the last leg (at rest where it ended)."""
        if t >= self.t_end:
            return None
        return max(bisect.bisect_right(self.starts, t) - 1, 0)

    def _phase(self, t: float):
        k = self._phase_index(t)
        if k is None:
            return (self.t_end, math.inf, "rest", (self.final_heading, None)), self.distance_m
        return self.phases[k], None

    def _kin(self, t: float) -> tuple:
        """``motion(t)`` followed by the terrain's ``(h, dh/dS, d2h/dS2)`` at ``S(t)``, computed once
        per time (the truth asks for the same instants several times: RK4 mid-points, the step
        nodes' position, velocity and attitude)."""
        c = self._kcache.get(t)
        if c is None:
            m = self._motion(t)
            c = m + self.terrain.height(m[0])
            if len(self._kcache) > 256:
                self._kcache.clear()
            self._kcache[t] = c
        return c

    def phase_kind(self, t0: float, t1: float) -> str:
        """"rest" if ``[t0, t1]`` lies in one rest phase without indexing, else "moving"."""
        (a, b, kind, data), s_end = self._phase(t0)
        if s_end is not None:
            return "rest"
        if kind == "rest" and t1 <= b and (data[1] is None or t0 >= data[1][1]):
            return "rest"
        return "moving"

    def motion(self, t: float):
        """``(S, dS/dt, d2S/dt2, psi, dpsi/dt, index_angle, index_rate)`` at ``t``."""
        return self._kin(t)[:7]

    def _motion(self, t: float):
        k = self._phase_index(t)
        if k is None:  # after the last leg: at rest where it ended
            return self.distance_m, 0.0, 0.0, self.final_heading, 0.0, 0.0, 0.0
        a, b, kind, data = self.phases[k]
        if kind == "turn":
            psi0, r = data
            return self.s_at[k], 0.0, 0.0, psi0 + r * (t - a), r, 0.0, 0.0
        if kind == "drive":
            s0, v, psi, dur = data
            tau = t - a
            if tau < self.ramp:
                s, sd, sdd = _ramp(tau, self.ramp, v)
            elif tau > dur - self.ramp:
                u = dur - tau
                s1, sd1, sdd1 = _ramp(u, self.ramp, v)
                s, sd, sdd = v * (dur - self.ramp) - s1, sd1, -sdd1
            else:
                s, sd, sdd = v * (tau - 0.5 * self.ramp), v, 0.0
            return s0 + s, sd, sdd, psi, 0.0, 0.0, 0.0
        psi, idx = data
        s0 = self.s_at[k]
        if idx is not None and idx[0] <= t < idx[1]:
            ang, rate = self.schedule.angle_rate(t - idx[0])
            return s0, 0.0, 0.0, psi, 0.0, ang, rate
        return s0, 0.0, 0.0, psi, 0.0, 0.0, 0.0

    def height(self, t: float) -> tuple[float, float, float]:
        """``(h, dh/dt, d2h/dt2)``."""
        s, sd, sdd, _, _, _, _, h, hp, hpp = self._kin(t)
        return h, hp * sd, hpp * sd * sd + hp * sdd

    def velocity_l(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """ENU velocity and its time derivative (components)."""
        s, sd, sdd, psi, _, _, _, _, hp, hpp = self._kin(t)
        sp, cp = math.sin(psi), math.cos(psi)
        v = np.array([sd * sp, sd * cp, hp * sd])
        a = np.array([sdd * sp, sdd * cp, hpp * sd * sd + hp * sdd])
        return v, a

    def attitude(self, t: float, axis_c: np.ndarray | None = None):
        """``(q_lc, omega_lc_c)``: heading, pitch along the path, roll, then an indexing turn about
        ``axis_c`` (case frame) on top."""
        s, sd, _, psi, psid, ang, rate, _, hp, hpp = self._kin(t)
        theta, thetad = math.atan(hp), hpp / (1.0 + hp * hp) * sd
        phi, phip = self.terrain.roll(s)
        phid = phip * sd
        q = np.array(_heading_pitch_roll(psi, theta, phi))
        # omega_lc_c = Ry(phi)^T Rx(theta)^T (-psid z) + Ry(phi)^T (thetad x) + phid y
        ct, st, cf, sf = math.cos(theta), math.sin(theta), math.cos(phi), math.sin(phi)
        w_x0, w_x1, w_x2 = 0.0, 0.0, -psid  # about the local vertical, in the heading frame
        w_p0, w_p1, w_p2 = w_x0 + thetad, w_x1 * ct + w_x2 * st, -w_x1 * st + w_x2 * ct
        w = np.array([cf * w_p0 - sf * w_p2, w_p1 + phid, sf * w_p0 + cf * w_p2])
        ang += self.home_offset_rad  # the turntable's home-angle error (zero: exactly home)
        if axis_c is not None and (ang or rate):
            qi = rotvec_to_quat(axis_c * ang)
            q = quat_mult(q, qi)
            w = quat_to_mat(qi).T @ w + axis_c * rate
        return q, w

    # -- latitude and longitude (eq. 13, RK4) ------------------------------------------------
    def _rate(self, t: float, lat: float) -> tuple[float, float]:
        _, sd, _, psi, _, _, _, h, _, _ = self._kin(t)
        rm, rp = radii_of_curvature(self.body, lat)
        return sd * math.cos(psi) / (rm + h), sd * math.sin(psi) / ((rp + h) * math.cos(lat))

    def mark(self) -> None:
        """Remember the point reached: later calls for earlier times restart from it."""
        self._mark = self._state

    def lat_lon(self, t: float) -> tuple[float, float]:
        if t == self._state[0]:
            return self._state[1], self._state[2]
        t0, lat, lon = self._state if t >= self._state[0] else self._mark
        if t < t0:
            raise ValueError(f"traverse position asked at {t} s, before {t0} s")
        n = max(1, math.ceil((t - t0) / RK4_MAX_STEP_S - 1e-9))
        hs = (t - t0) / n
        for k in range(n):
            ta = t0 + k * hs
            if self._still(ta, ta + hs):
                continue
            k1 = self._rate(ta, lat)
            k2 = self._rate(ta + 0.5 * hs, lat + 0.5 * hs * k1[0])
            k3 = self._rate(ta + 0.5 * hs, lat + 0.5 * hs * k2[0])
            k4 = self._rate(ta + hs, lat + hs * k3[0])
            lat += hs / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            lon += hs / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self._state = (t, lat, lon)
        return lat, lon

    def _still(self, ta: float, tb: float) -> bool:
        """No horizontal motion on [ta, tb] (inside one turn or rest phase)."""
        (a, b, kind, _), s_end = self._phase(ta)
        return s_end is not None or (kind != "drive" and tb <= b)


def _axis_quat(i: int, angle: float) -> tuple[float, float, float, float]:
    """``rotvec_to_quat`` of ``angle`` about case axis ``i``, the same arithmetic in floats."""
    ang = math.sqrt(angle * angle)
    if ang < 1e-8:
        sc, c = 0.5 - ang * ang / 48.0, 1.0 - ang * ang / 8.0
    else:
        sc, c = math.sin(0.5 * ang) / ang, math.cos(0.5 * ang)
    q = [0.0 * sc, 0.0 * sc, 0.0 * sc, c]
    q[i] = angle * sc
    return q[0], q[1], q[2], q[3]


def _qmul(a, b) -> tuple[float, float, float, float]:
    """:func:`sains.attitude.quat_mult` in floats (the same arithmetic)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def _heading_pitch_roll(psi: float, theta: float, phi: float) -> tuple[float, float, float, float]:
    """``q_lc`` of heading ``psi`` (clockwise from north), pitch ``theta`` about x, roll ``phi`` about y."""
    return _qmul(_qmul(_axis_quat(2, -psi), _axis_quat(0, theta)), _axis_quat(1, phi))


#: the valid latitude range of a traverse: the ENU mechanization divides by cos(lat) (eq. 13),
#: 1/cos = 115 at 89.5 deg
MAX_ABS_LAT_RAD = math.radians(89.5)


def latitude_extent(body, lat0_rad: float, legs, ramp_s: float) -> tuple[float, float]:
    """Lowest and highest latitude of the path (each leg's north displacement over its radius of
    curvature; a leg's latitude is monotonic)."""
    lat, lo, hi = lat0_rad, lat0_rad, lat0_rad
    for leg in legs:
        d = leg_distance_m(leg, ramp_s)
        if d > 0.0:
            rm, _ = radii_of_curvature(body, lat)
            lat += d * math.cos(leg.heading_rad) / rm
            lo, hi = min(lo, lat), max(hi, lat)
    return lo, hi


def terrain_from_params(get) -> Terrain:
    """The vehicle's terrain from its parameters (``get(name)``: a block's param or a dict's
    ``__getitem__``), seeded from its seed: one definition for the vehicle and the assembly."""
    return Terrain(get("h_m"), get("terrain_slope_rad"), get("terrain_roughness_rad"), get("terrain_wavelength_m"),
                   np.random.Generator(np.random.PCG64([int(get("seed")), 4])))


def start_attitude(heading_rad: float, terrain: Terrain) -> np.ndarray:
    """``q_lc`` at the start of a traverse: the heading, and the terrain's pitch and roll at S = 0."""
    _, hp, _ = terrain.height(0.0)
    phi, _ = terrain.roll(0.0)
    return np.array(_heading_pitch_roll(heading_rad, math.atan(hp), phi))
