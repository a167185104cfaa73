"""Strapdown navigation in the locally level frame: the paper's eqs. (13)-(22).

The navigation state is planetodetic position (lat, lon, h), the ENU velocity
``v_l`` (the velocity of the locally level frame over the planet) and the
attitude quaternion ``q_lc``.  Its continuous dynamics are

    d(lat, lon, h)/dt = eq. (13)
    dv_l/dt = mat_lc a_c + g_l - W_im x (W_im x r_l) - (W_ml + 2 W_im) x v_l   (eq. 16)
    dq_lc/dt = 1/2 q_lc (x) [omega_ic_c - mat_lc^T (W_im + W_ml), 0]        (eq. 20)

with ``a_c`` and ``omega_ic_c`` the specific force and inertial rate after
the instrument-error corrections of eqs. (3) and (6), ``g_l`` the mass
attraction of the body (the centrifugal term is explicit), ``W_im`` and
``W_ml`` the rates of eq. (18) and ``r_l`` the position of eq. (19).

:class:`Mechanization` integrates these from IMU increments (delta-v and
delta-theta over an interval): the attitude by exact rotation composition,
the velocity with the attitude at mid-interval, the position with the mean
velocity.  For a stationary vehicle with error-free increments the result is
exact to rounding, which is the closed-loop test of the implementation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .attitude import as_floats, quat_mult, quat_to_mat
from .bodies import Body
from .geodesy import cross3, omega_im_l, omega_ml_l, position_rate, r_l, radii_of_curvature

__all__ = ["NavState", "Mechanization", "specific_force_l_stationary", "nav_derivative"]


@dataclass
class NavState:
    """Position, velocity and attitude (SI; see the conventions in :mod:`sains`)."""

    lat_rad: float
    lon_rad: float
    h_m: float
    v_l_mps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q_lc: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))

    def copy(self) -> "NavState":
        return NavState(self.lat_rad, self.lon_rad, self.h_m, self.v_l_mps.copy(), self.q_lc.copy())

    def as_vector(self) -> np.ndarray:
        return np.concatenate([[self.lat_rad, self.lon_rad, self.h_m], self.v_l_mps, self.q_lc])

    @classmethod
    def from_vector(cls, x: np.ndarray) -> "NavState":
        x = np.asarray(x, dtype=float)
        return cls(float(x[0]), float(x[1]), float(x[2]), x[3:6].copy(), x[6:10].copy())


def centrifugal_l(body: Body, lat_rad: float, h_m: float) -> np.ndarray:
    """``-W_im x (W_im x r_l)``: the centrifugal acceleration in ENU (eq. 16)."""
    w = omega_im_l(body, lat_rad)
    r = r_l(body, lat_rad, h_m)
    return -cross3(w, cross3(w, r))


def specific_force_l_stationary(body: Body, gravitation_l: np.ndarray, lat_rad: float, h_m: float) -> np.ndarray:
    """Specific force that holds a vehicle still on a uniformly rotating body.

    Setting ``dv_l/dt = 0`` with ``v_l = 0`` in eq. (16) gives
    ``mat_lc a_c = -g_l + W_im x (W_im x r_l)``.
    """
    return -np.asarray(gravitation_l) - centrifugal_l(body, lat_rad, h_m)


def nav_derivative(body: Body, gravity, nav: NavState, a_c: np.ndarray, omega_ic_c: np.ndarray):
    """Continuous-time derivative of the navigation state (eqs. 13, 16, 20).

    ``gravity`` is an object with ``gravitation_l(lat, lon, h)``.  Returns
    ``(d_pos (3,), d_v (3,), d_q (4,))``.
    """
    lat, h, v = nav.lat_rad, nav.h_m, nav.v_l_mps
    c_lc = quat_to_mat(nav.q_lc)
    w_im = omega_im_l(body, lat)
    w_ml = omega_ml_l(body, lat, h, v)
    g = gravity.gravitation_l(lat, nav.lon_rad, h)
    dv = c_lc @ a_c + g + centrifugal_l(body, lat, h) - cross3(w_ml + 2.0 * w_im, v)
    w_lc_c = omega_ic_c - c_lc.T @ (w_im + w_ml)
    dq = 0.5 * quat_mult(nav.q_lc, np.append(w_lc_c, 0.0))
    return position_rate(body, lat, h, v), dv, dq


class _GravityCache:
    """Filter gravity at the current position, re-evaluated after a move.

    Between evaluations (moves below ``move_m``) the vertical component
    follows the free-air gradient ``dg_up/dh = 2 |g| / r``; the error of this
    first-order step is below 1e-10 m/s^2 for a 10 m move.
    """

    def __init__(self, body: Body, gravity, move_m: float = 10.0, horizontal_gradient: bool = False):
        self.body = body
        self.gravity = gravity
        self.move_m = move_m
        self.key: tuple[float, float, float] | None = None
        self.g0 = np.zeros(3)
        self.grad_up = 0.0
        self._key_terms: tuple | None = None
        #: also follow the horizontal gradient of every component (central differences over 1 m
        #: at each evaluation): a moving vehicle, where the 10 m steps of g0 would otherwise be
        #: errors of ~6e-8 m/s^2 (normal gravity's latitude gradient over 10 m on Mars)
        self.horizontal_gradient = horizontal_gradient
        self.grad_ne = np.zeros((3, 2))

    def __call__(self, lat: float, lon: float, h: float) -> np.ndarray:
        return np.array(self.components(lat, lon, h))

    def components(self, lat: float, lon: float, h: float) -> tuple[float, float, float]:
        """The same value as Python floats (the mechanization's scalar arithmetic)."""
        if self.key is not None:
            _, lat0, lon0, h0, r_m, r_p, cos0, g0, gn = self._current_terms()
            dn = (lat - lat0) * r_m
            de = (lon - lon0) * r_p * cos0
            if dn * dn + de * de + (h - h0) ** 2 < self.move_m ** 2:
                if self.horizontal_gradient:
                    return (g0[0] + (gn[0][0] * dn + gn[0][1] * de), g0[1] + (gn[1][0] * dn + gn[1][1] * de),
                            (g0[2] + self.grad_up * (h - h0)) + (gn[2][0] * dn + gn[2][1] * de))
                return g0[0], g0[1], g0[2] + self.grad_up * (h - h0)
        self.key = (lat, lon, h)
        self.g0 = np.asarray(self.gravity.gravitation_l(lat, lon, h), dtype=float)
        r = float(np.linalg.norm(r_l(self.body, lat, h)))
        self.grad_up = 2.0 * float(np.linalg.norm(self.g0)) / r
        if self.horizontal_gradient:
            r_m, r_p = radii_of_curvature(self.body, lat)
            e_lat, e_lon = 1.0 / r_m, 1.0 / (r_p * math.cos(lat))  # 1 m north, 1 m east
            gl = self.gravity.gravitation_l
            self.grad_ne[:, 0] = (np.asarray(gl(lat + e_lat, lon, h)) - np.asarray(gl(lat - e_lat, lon, h))) / 2.0
            self.grad_ne[:, 1] = (np.asarray(gl(lat, lon + e_lon, h)) - np.asarray(gl(lat, lon - e_lon, h))) / 2.0
        self._set_terms()
        return tuple(self._key_terms[7])

    def native_terms(self) -> tuple[float, ...] | None:
        """What :meth:`components` reads of the current key, for the compiled mechanization
        (:mod:`sains.native`): ``(lat0, lon0, h0, r_m, r_p, cos0, g0_e, g0_n, g0_u, grad_up, move_m)``;
        None before the first evaluation and with the horizontal gradient (which it does not transcribe)."""
        if self.key is None or self.horizontal_gradient:
            return None
        _, lat0, lon0, h0, r_m, r_p, cos0, g0, _ = self._current_terms()
        return (lat0, lon0, h0, r_m, r_p, cos0, g0[0], g0[1], g0[2], self.grad_up, self.move_m)

    def _current_terms(self) -> tuple:
        """The terms of the current key (made again when the key or g0 was set from outside)."""
        if self._key_terms is None or self._key_terms[0] is not self.key:
            self._set_terms()
        return self._key_terms

    def _set_terms(self) -> None:
        """What the move test and the cached value need of the key, computed once per key (Python
        floats: the scalar arithmetic of every IMU interval runs on them)."""
        lat0, lon0, h0 = self.key
        r_m, r_p = radii_of_curvature(self.body, lat0)
        self._key_terms = (self.key, lat0, lon0, h0, float(r_m), float(r_p), math.cos(lat0), self.g0.tolist(),
                           self.grad_ne.tolist())


class Mechanization:
    """Integrates corrected IMU increments into the navigation state."""

    def __init__(self, body: Body, gravity, motion_corrections: bool = False):
        self.body = body
        self.gravity = gravity
        self._g = _GravityCache(body, gravity, horizontal_gradient=motion_corrections)
        #: corrections for a turning or moving case (``motion_corrections``): the gravity cache
        #: follows the horizontal gradient, and two-sample coning and sculling corrections from the previous interval's increments
        #: (Ignagni 1990, "Efficient class of optimized coning compensation algorithms", and
        #: Savage 1998, Strapdown Analytics eqs. 7.1.1.1-11 and 7.2.2.2.2-15):
        #: ``phi = dtheta + dtheta_prev x dtheta / 12`` and
        #: ``dv_scul = (dtheta_prev x dv + dv_prev x dtheta) / 12``.  Off (the default), the
        #: attitude is one rotation by dtheta: exact for a case at rest, where both terms vanish
        #: but for noise; a turning case at 5 deg/s drifts 1e-7 rad in 20 min without them.
        self.motion_corrections = bool(motion_corrections)
        #: the previous interval's corrected (dv_c, dtheta_c), or None after a reset
        self.prev: tuple[np.ndarray, np.ndarray] | None = None
        #: a deflection of the vertical added to the field, (xi north, eta east) rad: the
        #: horizontal gravity becomes g_up * (eta, xi) more (the filter's estimate of what its
        #: field omits)
        self.deflection_rad = (0.0, 0.0)
        #: and a vertical gravity disturbance (m/s^2) added to the up component
        self.dg_up_mps2 = 0.0

    def gravitation_l(self, lat: float, lon: float, h: float) -> np.ndarray:
        return self._g(lat, lon, h)

    def step(self, nav: NavState, dv_c: np.ndarray, dtheta_c: np.ndarray, dt_s: float) -> NavState:
        """Advance ``nav`` by one interval of corrected increments (c frame).

        ``dv_c`` is the integral of ``a_c`` and ``dtheta_c`` the integral of
        ``omega_ic_c`` over ``dt_s``.  Written in scalar arithmetic: it runs
        at every IMU interval.
        """
        if self.motion_corrections:
            dv_c = np.asarray(dv_c, dtype=float)
            dtheta_c = np.asarray(dtheta_c, dtype=float)
            prev, self.prev = self.prev, (dv_c.copy(), dtheta_c.copy())
            if prev is not None:
                dv_p, dth_p = prev
                dv_c = dv_c + (cross3(dth_p, dv_c) + cross3(dv_p, dtheta_c)) / 12.0
                dtheta_c = dtheta_c + cross3(dth_p, dtheta_c) / 12.0
        body = self.body
        lat, lon, h = nav.lat_rad, nav.lon_rad, nav.h_m
        ve, vn, vu = as_floats(nav.v_l_mps)
        e2 = body.e2
        sl, cl = math.sin(lat), math.cos(lat)
        w2 = 1.0 - e2 * sl * sl
        wr = math.sqrt(w2)
        r_p = body.a_m / wr
        r_m = body.a_m * (1.0 - e2) / (w2 * wr)
        RM, RN = r_m + h, r_p + h
        om = body.omega_radps
        # eq. (18): W_im and W_ml in ENU
        wim = (0.0, om * cl, om * sl)
        wml = (-vn / RM, ve / RN, ve * sl / cl / RN)
        wil = (wim[0] + wml[0], wim[1] + wml[1], wim[2] + wml[2])
        # attitude: q1 = q(-w_il dt) (x) q0 (x) q(dtheta); q_mid with half of each
        q0 = as_floats(nav.q_lc)
        dth = as_floats(dtheta_c)
        q_body_half = _rv2q(0.5 * dth[0], 0.5 * dth[1], 0.5 * dth[2])
        q_nav_half = _rv2q(-0.5 * wil[0] * dt_s, -0.5 * wil[1] * dt_s, -0.5 * wil[2] * dt_s)
        q_mid = _qmul(q_nav_half, _qmul(q0, q_body_half))
        q1 = _qmul(q_nav_half, _qmul(q_mid, q_body_half))
        n = math.sqrt(q1[0] ** 2 + q1[1] ** 2 + q1[2] ** 2 + q1[3] ** 2)
        sgn = 1.0 / n if q1[3] >= 0.0 else -1.0 / n
        q1 = np.array([q1[0] * sgn, q1[1] * sgn, q1[2] * sgn, q1[3] * sgn])
        # velocity (eq. 16): rotate the increment with the mid-interval attitude
        dv = _qrot(q_mid, as_floats(dv_c))
        g = self._g.components(lat, lon, h)
        xi, eta = self.deflection_rad
        dgu = self.dg_up_mps2
        if xi or eta or dgu:
            g = (g[0] + g[2] * eta, g[1] + g[2] * xi, g[2] + dgu)
        # centrifugal -W_im x (W_im x r_l) with r_l of eq. (19)
        rn = -body.a_m * e2 * cl * sl / wr
        ru = body.a_m * wr + h
        # W_im x r_l (W_im has no east component, r_l no east component)
        c0 = wim[1] * ru - wim[2] * rn
        cen = (0.0, -wim[2] * c0, wim[1] * c0)  # -(W x (W x r)), with W x r = (c0, 0, 0)
        # coriolis and transport: (W_ml + 2 W_im) x v
        a0, a1, a2 = wml[0] + 2 * wim[0], wml[1] + 2 * wim[1], wml[2] + 2 * wim[2]
        cor = (a1 * vu - a2 * vn, a2 * ve - a0 * vu, a0 * vn - a1 * ve)
        v1e = ve + dv[0] + (g[0] + cen[0] - cor[0]) * dt_s
        v1n = vn + dv[1] + (g[1] + cen[1] - cor[1]) * dt_s
        v1u = vu + dv[2] + (g[2] + cen[2] - cor[2]) * dt_s
        # position (eq. 13) with the mean velocity, radii at the mid-point
        me, mn, mu = 0.5 * (ve + v1e), 0.5 * (vn + v1n), 0.5 * (vu + v1u)
        lat_mid = lat + 0.5 * mn / RM * dt_s
        h_mid = h + 0.5 * mu * dt_s
        sm, cm = math.sin(lat_mid), math.cos(lat_mid)
        w2m = 1.0 - e2 * sm * sm
        wrm = math.sqrt(w2m)
        RMm = body.a_m * (1.0 - e2) / (w2m * wrm) + h_mid
        RNm = body.a_m / wrm + h_mid
        return NavState(lat + mn / RMm * dt_s, lon + me / (RNm * cm) * dt_s, h + mu * dt_s,
                        np.array([v1e, v1n, v1u]), q1)


def _rv2q(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Quaternion of a rotation vector (scalar last), exact (series below 1e-8 rad)."""
    a2 = x * x + y * y + z * z
    if a2 < 1e-16:
        s, c = 0.5 - a2 / 48.0, 1.0 - a2 / 8.0
    else:
        a = math.sqrt(a2)
        s, c = math.sin(0.5 * a) / a, math.cos(0.5 * a)
    return (x * s, y * s, z * s, c)


def _qmul(a, b) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _qrot(q, v) -> tuple[float, float, float]:
    """``quat_to_mat(q) @ v`` for a unit quaternion."""
    x, y, z, w = q
    vx, vy, vz = v
    # t = 2 q_v x v ; v' = v + w t + q_v x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))
