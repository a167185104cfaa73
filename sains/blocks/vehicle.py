"""Vehicle and environment truth: a vehicle on the surface of Mars or the Moon.

The vehicle stands at a site (planetodetic latitude, longitude, height) with a
case attitude ``q_lc``.  Its attitude may follow a profile (``static``, or
``rotate`` at a constant rate about a case axis, for IMU indexing); subclasses
can override :meth:`Vehicle.attitude_profile` and :meth:`Vehicle.site_at` for
other motions.  It outputs what an ideal IMU would sense, the specific force
and the inertial angular rate of the case, in the case frame, averaged over
the last communication step (Simpson's rule), beside the true position,
velocity, attitude and time.

The truth gravity model and its degree are parameters.  The planet's rotation
is either the full IAU model (``rotation = iau``: the angular velocity of the
planet-fixed frame from the rotation model, including precession and, for the
Moon, the physical librations of the periodic terms) or a uniform rotation at
the mean sidereal rate about the pole (``uniform``: the filter's own model, for
closed-loop tests).
"""

from __future__ import annotations

import math

import numpy as np

from .. import native
from ..attitude import quat_mult, quat_normalize, quat_to_mat, rotvec_to_quat
from ..geodesy import cross3, cross_rows, mat3_rows, mat_lm, omega_ml_l, r_l
from ..block import Block
from ..constants import ARCSEC
from ..errors import SainsInputError
from ..indexing import IndexSchedule
from .common import (SUB_MAX, body_ports, boolean, gravity_ports, integer, make_gravity, real, resolve_body,
                     seed_port, string, sub_interval_bounds, unit_quaternion)

__all__ = ["Vehicle", "INDEX_MAX", "LEGS_MAX"]

#: most index angles a schedule may list
INDEX_MAX = 8
#: most legs a traverse may have
LEGS_MAX = 64
#: Gauss-Legendre nodes and weights on [0, 1] of the moving vehicle's step means (exact to degree 7)
# Python floats (the times built from them feed the path's scalar arithmetic)
_GL_X, _GL_W = ((0.5 * (np.polynomial.legendre.leggauss(4)[0] + 1.0)).tolist(),
                (0.5 * np.polynomial.legendre.leggauss(4)[1]).tolist())


class Vehicle(Block):
    NAME = "vehicle"
    DESCRIPTION = "SAINS vehicle and planetary environment truth (stationary or attitude profile)"
    PORTS = (
        *body_ports("truth"),
        real("lat_rad", "parameter", 0.0, "rad", "planetodetic latitude of the site", min=-np.pi / 2, max=np.pi / 2,
             origin="site"),
        real("lon_rad", "parameter", 0.0, "rad", "east longitude of the site", min=-2 * np.pi, max=2 * np.pi,
             origin="site"),
        real("h_m", "parameter", 0.0, "m", "height of the site above the reference ellipsoid",
             min=-3.0e4, max=1.0e5, origin="site"),
        real("q_lc", "parameter", [0.0, 0.0, 0.0, 1.0], "1",
             "case attitude quaternion q_lc (scalar last; mat_lc maps case to ENU)", shape=(4,),
             origin="site"),
        *gravity_ports("truth", "truth"),
        string("gravity_tail", "parameter", "none",
               "synthetic field beyond the file's degree: none, or kaula (seeded coefficients to degree 360 "
               "following the field's fitted degree-variance law)", choices=("none", "kaula"), origin="truth"),
        real("deflection_error_sigma_rad", "parameter", 0.0, "rad",
             "a random deflection of the vertical of this 1-sigma per axis, drawn once per run and added to "
             "the field (stands for local gravity known to this accuracy)", min=0.0, max=0.01,
             user_unit="arcsec", origin="truth"),
        seed_port("seed of the vehicle's random draws (synthetic tail, deflection error)"),
        string("rotation", "parameter", "iau", "planet rotation truth: iau (full model) or uniform (mean rate)",
               choices=("iau", "uniform")),
        string("attitude_profile", "parameter", "static",
               "attitude profile: static, rotate (continuous carouseling at profile_rate) or index (discrete "
               "indexing: dwell at each of index_angles, turn at index_rate to the next, back to the first)",
               choices=("static", "rotate", "index")),
        string("indexing", "parameter", "turntable",
               "what turns for rotate/index: turntable (the IMU and camera on a turntable, about profile_axis_c "
               "fixed in the case) or rover (the whole rover turns in place, about the local vertical)",
               choices=("turntable", "rover")),
        real("profile_axis_c", "parameter", [0.0, 0.0, 1.0], "1",
             "turntable axis of the rotate and index profiles (case frame)", shape=(3,)),
        real("turntable_home_error_sigma_rad", "parameter", 0.0, "rad",
             "1-sigma of a traverse's turntable home-angle error, from which the scenario draws "
             "turntable_home_error once per run (orchestrator.scenario.resolve)", min=0.0, max=0.1,
             user_unit="deg"),
        real("turntable_home_error_rad", "parameter", 0.0, "rad",
             "a traverse's turntable home-angle error: at its home angle the turntable, and so the IMU case, is "
             "turned by this about the case z axis from the rover body (q_lc is the body's start attitude; the "
             "filter starts from the case's); needs a traverse and indexing = turntable about the case z axis",
             min=-0.1, max=0.1, user_unit="deg"),
        real("profile_rate_radps", "parameter", 0.0, "rad/s", "rate of the rotate profile", min=-10.0, max=10.0,
             user_unit="deg/s"),
        real("index_angles_rad", "parameter", [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi, 0.0, 0.0, 0.0, 0.0], "rad",
             "index angles about the axis (2 to 8; relative to the first, which is the site's attitude)",
             shape=(INDEX_MAX,), min=-4 * np.pi, max=4 * np.pi, user_unit="deg", min_count=2,
             count_port="index_count"),
        integer("index_count", "parameter", 4, "number of index angles used", min=2, max=INDEX_MAX, origin="count"),
        real("index_dwell_s", "parameter", 300.0, "s", "dwell at each index angle", min=0.0, max=1e6),
        real("index_rate_radps", "parameter", 5.0 * np.pi / 180.0, "rad/s", "turn rate between index angles",
             min=1e-6, max=10.0, user_unit="deg/s"),
        # a scripted traverse (sains.traverse), set from [[traverse.legs]]
        integer("leg_count", "parameter", 0, "number of traverse legs (0: no traverse)", min=0, max=LEGS_MAX,
                origin="traverse"),
        real("leg_heading_rad", "parameter", [0.0] * LEGS_MAX, "rad", "heading of each drive leg, clockwise "
             "from north", shape=(LEGS_MAX,), min=-2 * np.pi, max=2 * np.pi, origin="traverse"),
        real("leg_speed_mps", "parameter", [0.0] * LEGS_MAX, "m/s", "horizontal cruise speed of each leg "
             "(0: a stop)", shape=(LEGS_MAX,), min=0.0, max=10.0, origin="traverse"),
        real("leg_duration_s", "parameter", [0.0] * LEGS_MAX, "s", "driving time (ramps included) or stop "
             "time of each leg", shape=(LEGS_MAX,), min=0.0, max=1e7, origin="traverse"),
        boolean("leg_index", "parameter", [False] * LEGS_MAX, "a stop that indexes the IMU", shape=(LEGS_MAX,),
                origin="traverse"),
        real("turn_rate_radps", "parameter", 5.0 * np.pi / 180.0, "rad/s",
             "rate at which the rover turns in place to a drive leg's heading", min=1e-4, max=1.0,
             user_unit="deg/s"),
        real("ramp_s", "parameter", 10.0, "s", "time to reach a leg's speed from rest (raised-cosine "
             "acceleration), and to stop", min=0.1, max=1000.0),
        real("terrain_slope_rad", "parameter", 0.0, "rad", "grade of the terrain along the path",
             min=-0.5, max=0.5, user_unit="deg"),
        real("terrain_roughness_rad", "parameter", 0.0, "rad", "RMS of the pitch and of the roll roughness",
             min=0.0, max=0.3, user_unit="deg"),
        real("terrain_wavelength_m", "parameter", 20.0, "m", "longest wavelength of the roughness",
             min=0.1, max=1e5),
        integer("substeps", "parameter", 1, "equal sub-intervals of each communication step: the truth's "
                "step means are taken over each (f_sub_ic_c_mps2, omega_sub_ic_c_radps), the IMU forms one "
                "increment per sub-interval and the filter mechanizes each, so a step of n sub-intervals gives "
                "the numerics of n steps (README: FMUs, the master and other FMI tools)", min=1, max=SUB_MAX,
                origin="scenario"),
        # outputs
        real("f_ic_c_mps2", "output", 0.0, "m/s2",
             "true specific force of the case, case frame (mean over the step's last sub-interval)", shape=(3,)),
        real("omega_ic_c_radps", "output", 0.0, "rad/s",
             "true angular rate of the case relative to inertial space, case frame (mean over the step's last "
             "sub-interval)", shape=(3,)),
        real("f_sub_ic_c_mps2", "output", 0.0, "m/s2",
             "true specific force of the case, case frame: the mean over each sub-interval of the step "
             "(rows beyond sub_count are zero)", shape=(SUB_MAX, 3)),
        real("omega_sub_ic_c_radps", "output", 0.0, "rad/s",
             "true inertial angular rate of the case, case frame: the mean over each sub-interval of the step",
             shape=(SUB_MAX, 3)),
        integer("sub_count", "output", 1, "sub-intervals in the last step (the substeps parameter)"),
        real("lat_true_rad", "output", 0.0, "rad", "true planetodetic latitude"),
        real("lon_true_rad", "output", 0.0, "rad", "true east longitude"),
        real("h_true_m", "output", 0.0, "m", "true height above the ellipsoid"),
        real("v_true_l_mps", "output", 0.0, "m/s", "true ENU velocity", shape=(3,)),
        real("speed_true_mps", "output", 0.0, "m/s", "true ground speed"),
        real("q_lc_true", "output", [0.0, 0.0, 0.0, 1.0], "1", "true attitude quaternion q_lc (scalar last)",
             shape=(4,)),
        real("t_tdb_s", "output", 0.0, "s", "TDB seconds past J2000 of the current time"),
        real("astro_lat_true_rad", "output", 0.0, "rad",
             "true astronomic latitude: of the plumb line of the true gravity (field plus deflection error)"),
        real("astro_lon_true_rad", "output", 0.0, "rad", "true astronomic longitude"),
        real("distance_true_m", "output", 0.0, "m", "horizontal distance travelled"),
    )

    def setup(self) -> None:
        self.body, self.epoch_tdb_s = resolve_body(self)
        self.gravity = make_gravity(self, self.body, tail=self.param("gravity_tail"), seed=self.param("seed"))
        rng = np.random.Generator(np.random.PCG64([self.param("seed"), 1]))
        sig = self.param("deflection_error_sigma_rad")
        #: the deflection error added to the field, (xi north, eta east) rad
        self.deflection_error_rad = tuple(float(x) for x in sig * rng.standard_normal(2)) if sig > 0 else (0.0, 0.0)
        self.turntable_home_error_rad = float(self.param("turntable_home_error_rad"))
        self.q0 = unit_quaternion(self, "q_lc")
        self.axis, self.schedule = self._profile()
        self.lat, self.lon, self.h = self.param("lat_rad"), self.param("lon_rad"), self.param("h_m")
        self.traverse = self._traverse()
        if self.turntable_home_error_rad and self.traverse is None:
            raise SainsInputError(f"{self.instance_name}.turntable_home_error_rad", self.turntable_home_error_rad,
                                  "needs a traverse ([[traverse.legs]]): a turntable's home angle matters only "
                                  "to the odometer's body-frame update")
        self._g_cache: tuple | None = None
        self._astro_cache: tuple | None = None
        self._w_nodes = None
        moving = self.traverse is not None or type(self).site_at is not Vehicle.site_at
        self._static = self.param("attitude_profile") == "static" and not moving
        self._turning_at_rest = (self.schedule is not None and not moving
                                 and type(self).attitude_profile is Vehicle.attitude_profile)
        if moving and self.gravity.degree:
            # a moving vehicle on a spherical-harmonic field: evaluate it on a local grid and interpolate
            # (sains.gravity_cache: below 3e-8 m/s^2 on a 500 m grid, against 0.3-5 ms per direct call)
            from ..gravity_cache import CachedGravity

            self.gravity = CachedGravity(self.gravity)
        self._iau = self.param("rotation") == "iau"
        self._static_frames = None
        #: what _write writes of a case at rest besides its specific force and rate (made at its first step)
        self._write_const: tuple | None = None
        if self._static and type(self).attitude_profile is Vehicle.attitude_profile:
            q, w_lc_c = self.attitude_profile(0.0)
            self._static_frames = (quat_to_mat(q), mat_lm(self.lat, self.lon), r_l(self.body, self.lat, self.h),
                                   self._gravitation_l(self.lat, self.lon, self.h), w_lc_c)
            c_lc, m_lm, r, g, _ = self._static_frames
            # the same frames packed for sains/native/sensing.c
            self._static_packed = np.concatenate([np.ravel(m_lm), r, g, np.ravel(c_lc.T), w_lc_c]).astype(float)
            self._static_packed_at = self._static_packed.ctypes.data
        self._substeps = int(self.param("substeps"))  # in [1, SUB_MAX]: Block.validate
        self._f_sub = self.out("f_sub_ic_c_mps2")
        self._w_sub = self.out("omega_sub_ic_c_radps")
        self._sub_at = (self._f_sub.ctypes.data, self._w_sub.ctypes.data)  # the stores are never reallocated
        self._nodes_at: tuple | None = None  # the rate nodes' arrays and addresses (sains/native/sensing.c)
        self.out("sub_count")[0] = self._substeps
        f, w = self._sense(0.0)
        self._f_sub[: self._substeps] = f  # before the first step: the values at the start, as f_ic_c_mps2
        self._w_sub[: self._substeps] = w
        self._write(0.0, f, w)

    # -- motion hooks ----------------------------------------------------------------------
    def _profile(self) -> tuple[np.ndarray, IndexSchedule | None]:
        """The turning axis (case frame, unit) and the angle schedule of the rotate/index profiles."""
        name = self.instance_name
        prof = self.param("attitude_profile")
        if prof == "static":
            return np.array([0.0, 0.0, 1.0]), None
        if self.param("indexing") == "rover":  # the local vertical, in the case frame
            axis = quat_to_mat(self.q0).T @ np.array([0.0, 0.0, 1.0])
        else:
            axis = np.asarray(self.param("profile_axis_c"), dtype=float)
            n = float(np.linalg.norm(axis))
            if not (math.isfinite(n) and n > 0.0):
                raise SainsInputError(f"{name}.profile_axis_c", axis.tolist(), "must be a non-zero vector")
            axis = axis / n
        if prof == "rotate":
            return axis, IndexSchedule.continuous(self.param("profile_rate_radps"))
        n_ang = int(self.param("index_count"))
        if not 2 <= n_ang <= INDEX_MAX:
            raise SainsInputError(f"{name}.index_count", n_ang, f"allowed range is [2, {INDEX_MAX}] (index angles)")
        angles = [float(a) for a in np.asarray(self.param("index_angles_rad"))[:n_ang]]
        rate, dwell = self.param("index_rate_radps"), self.param("index_dwell_s")
        if not rate > 0.0:
            raise SainsInputError(f"{name}.index_rate_radps", rate, "must be > 0")
        try:
            return axis, IndexSchedule.discrete(angles, dwell, rate)
        except ValueError as exc:
            raise SainsInputError(f"{name}.index_angles_rad", angles, str(exc)) from None

    def _traverse(self):
        """The scripted traverse of the leg ports, or None."""
        n = int(self.param("leg_count"))
        if n == 0:
            return None
        from ..traverse import MAX_ABS_LAT_RAD, Leg, Traverse, latitude_extent, start_attitude, terrain_from_params
        if self.param("attitude_profile") == "rotate":
            raise SainsInputError(f"{self.instance_name}.attitude_profile", "rotate",
                                  "a traverse allows static or index (indexing at the stops that ask for it)")

        hd, sp, du = (np.asarray(self.param(k), dtype=float)[:n] for k in ("leg_heading_rad", "leg_speed_mps",
                                                                        "leg_duration_s"))
        ix = np.asarray(self.param("leg_index"))[:n]
        ramp = self.param("ramp_s")
        legs = [Leg(float(hd[k]), float(sp[k]), float(du[k]), bool(ix[k])) for k in range(n)]
        for k, leg in enumerate(legs):
            if leg.speed_mps > 0.0 and not leg.duration_s > 2.0 * ramp:
                raise SainsInputError(f"{self.instance_name}.leg_duration_s[{k + 1}]", leg.duration_s,
                                      f"a drive leg must last more than twice ramp_s ({2 * ramp:g} s)")
        lo, hi = latitude_extent(self.body, self.lat, legs, ramp)
        if max(-lo, hi) > MAX_ABS_LAT_RAD:
            raise SainsInputError(f"{self.instance_name}.leg_duration_s", [round(math.degrees(lo), 3),
                                  round(math.degrees(hi), 3)], "the traverse must stay within latitude +-89.5 deg")
        terrain = terrain_from_params(self.param)
        c = quat_to_mat(self.q0)
        heading0 = math.atan2(c[0, 1], c[1, 1])  # of the case y axis, clockwise from north
        q_start = start_attitude(heading0, terrain)
        if not abs(abs(float(q_start @ self.q0)) - 1.0) < 1e-9:
            raise SainsInputError(f"{self.instance_name}.q_lc", self.q0.tolist(),
                                  f"must be the traverse's start attitude {q_start.tolist()} (the heading, and the "
                                  "terrain's pitch and roll at the start: sains.traverse.start_attitude)")
        sched = self.schedule if self.param("attitude_profile") == "index" else None
        tr = Traverse(self.body, self.lat, self.lon, heading0, legs, self.param("turn_rate_radps"), ramp,
                      terrain, sched)
        if self.turntable_home_error_rad:
            if self.param("indexing") != "turntable" or not np.allclose(self.axis, [0.0, 0.0, 1.0], rtol=0.0,
                                                                          atol=1e-12):
                raise SainsInputError(f"{self.instance_name}.turntable_home_error_rad",
                                      self.param("turntable_home_error_rad"),
                                      "needs indexing = turntable about the case z axis (profile_axis_c = [0, 0, 1])")
            tr.home_offset_rad = self.turntable_home_error_rad
        return tr

    def attitude_profile(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q_lc, omega_lc_c)`` at time ``t_s``: attitude and its rate relative to l."""
        if self.traverse is not None:
            turntable = self.schedule is not None or self.traverse.home_offset_rad
            return self.traverse.attitude(t_s, self.axis if turntable else None)
        if self.schedule is not None:
            psi, rate = self.schedule.angle_rate(t_s)
            return quat_mult(self.q0, rotvec_to_quat(self.axis * psi)), self.axis * rate
        return self.q0, np.zeros(3)

    def site_at(self, t_s: float) -> tuple[float, float, float, np.ndarray]:
        """``(lat, lon, h, v_l)`` at ``t_s``; the stationary vehicle stays put."""
        if self.traverse is not None:
            lat, lon = self.traverse.lat_lon(t_s)
            return lat, lon, self.traverse.height(t_s)[0], self.traverse.velocity_l(t_s)[0]
        return self.lat, self.lon, self.h, np.zeros(3)

    # -- physics ---------------------------------------------------------------------------
    def _gravitation_l(self, lat: float, lon: float, h: float) -> np.ndarray:
        key = (lat, lon, h)
        if self._g_cache is None or self._g_cache[0] != key:
            g = np.asarray(self.gravity.gravitation_l(lat, lon, h), dtype=float)
            xi, eta = self.deflection_error_rad
            if xi or eta:  # the horizontal gravity of a zenith tilted by (xi north, eta east)
                g = g + np.array([g[2] * eta, g[2] * xi, 0.0])
            self._g_cache = (key, g)
        return self._g_cache[1]

    def _astronomic(self, lat: float, lon: float, h: float) -> tuple[float, float]:
        """True astronomic latitude and longitude at a point: of the plumb line of the field plus
        the deflection error (only at the communication points: the field's deflection costs
        more than its gravitation)."""
        key = (lat, lon, h)
        if self._astro_cache is None or self._astro_cache[0] != key:
            xi, eta = self.deflection_error_rad
            xi_f, eta_f = self.gravity.deflection(lat, lon, h)  # arcsec, of gravity (centrifugal included)
            self._astro_cache = (key, (lat + xi_f * ARCSEC + xi, lon + (eta_f * ARCSEC + eta) / math.cos(lat)))
        return self._astro_cache[1]

    def _omega_m(self, t_s: float) -> np.ndarray:
        """The planet's inertial angular velocity in m, linear between 1-s nodes.

        The IAU rate varies over days (the Moon's librations: 1e-3 of the spin
        over a month), so linear interpolation on a 1 s grid is exact to ~1e-15
        rad/s and saves the rotation model at every step.
        """
        k = math.floor(t_s)
        if self._w_nodes is None or self._w_nodes[0] != k:
            if self._w_nodes is not None and self._w_nodes[0] == k - 1:  # the next second: its start node is known
                w0 = self._w_nodes[2]
            else:
                _, w0 = self.body.rotation.mat_mj_and_omega(self.epoch_tdb_s + k)
            _, w1 = self.body.rotation.mat_mj_and_omega(self.epoch_tdb_s + (k + 1))  # the same time as node k + 1
            self._w_nodes = (k, w0, w1)
        _, w0, w1 = self._w_nodes
        return w0 + (t_s - k) * (w1 - w0)

    def _omega_mj_l(self, t_s: float, lat: float, lon: float) -> np.ndarray:
        if self._iau:
            return mat_lm(lat, lon) @ self._omega_m(t_s)
        w = self.body.omega_radps
        return np.array([0.0, w * np.cos(lat), w * np.sin(lat)])

    def _sense_l(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """True specific force and inertial rate of l (a vehicle at rest), l frame."""
        lat, lon, h, _ = self.site_at(t_s)
        w_il = self._omega_mj_l(t_s, lat, lon)
        cen = -cross3(w_il, cross3(w_il, r_l(self.body, lat, h)))
        return -self._gravitation_l(lat, lon, h) - cen, w_il

    def _sense_static(self, t_s: np.ndarray, into: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_sense` at the times ``t_s`` (n) of a case at rest in its static frames (n x 3 each): the
        same arithmetic for one time as for many, the constant factors computed once.  ``into``: the results
        go into the first n rows of the sub-interval outputs (the compiled kernel writes them there), and
        views of those rows are returned."""
        c_lc, m_lm, r, g, w_lc_c = self._static_frames
        if self._iau:
            k = math.floor(t_s[0])
            if math.floor(t_s[-1]) == k:  # one second's rate nodes (the usual: a step within a second)
                self._omega_m(float(t_s[0]))
                _, w0, w1 = self._w_nodes
                if native.SENSE_STATIC is not None:  # the rest in C, the same bits
                    t = np.ascontiguousarray(t_s, dtype=float)
                    n = len(t)
                    nodes = self._nodes_at
                    if nodes is None or nodes[0] is not w0 or nodes[1] is not w1:  # the node arrays' addresses
                        c0, c1 = np.ascontiguousarray(w0, dtype=float), np.ascontiguousarray(w1, dtype=float)
                        nodes = self._nodes_at = (w0, w1, c0, c1, c0.ctypes.data, c1.ctypes.data)
                    if into:
                        f, w = self._f_sub[:n], self._w_sub[:n]
                        f_at, w_at = self._sub_at
                    else:
                        f, w = np.empty((n, 3)), np.empty((n, 3))
                        f_at, w_at = f.ctypes.data, w.ctypes.data
                    native.SENSE_STATIC(n, t.ctypes.data, float(k), nodes[4], nodes[5], self._static_packed_at,
                                        f_at, w_at)
                    return f, w
                w_m = w0 + (t_s - k)[:, None] * (w1 - w0)
            else:
                w_m = np.array([self._omega_m(t) for t in t_s.tolist()])
            w_il = mat3_rows(m_lm, w_m)
        else:
            w_il = np.tile(self._omega_mj_l(float(t_s[0]), self.lat, self.lon), (len(t_s), 1))
        cen = -cross_rows(w_il, cross_rows(w_il, r))
        c_cl = c_lc.T
        f, w = mat3_rows(c_cl, -g - cen), mat3_rows(c_cl, w_il) + w_lc_c
        if into:
            n = len(t_s)
            self._f_sub[:n], self._w_sub[:n] = f, w
            return self._f_sub[:n], self._w_sub[:n]
        return f, w

    def _sense(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Instantaneous true specific force and inertial rate of the case, case frame."""
        if self._static_frames is not None:
            f, w = self._sense_static(np.array([t_s], dtype=float))
            return f[0], w[0]
        q, w_lc_c = self.attitude_profile(t_s)
        c_lc = quat_to_mat(q)
        f_l, w_il = self._sense_l(t_s)
        return c_lc.T @ f_l, c_lc.T @ w_il + w_lc_c

    def _sense_moving(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Instantaneous specific force and inertial rate of a case on the traverse (eq. 16 solved
        for ``mat_lc a_c``, eq. 20 for ``omega_ic_c``), case frame."""
        tr = self.traverse
        lat, lon = tr.lat_lon(t_s)
        h = tr.height(t_s)[0]
        v, a_l = tr.velocity_l(t_s)
        q, w_lc_c = self.attitude_profile(t_s)
        c_lc = quat_to_mat(q)
        w_im = self._omega_mj_l(t_s, lat, lon)
        w_ml = omega_ml_l(self.body, lat, h, v)
        cen = -cross3(w_im, cross3(w_im, r_l(self.body, lat, h)))
        f_l = a_l - self._gravitation_l(lat, lon, h) - cen + cross3(w_ml + 2.0 * w_im, v)
        return c_lc.T @ f_l, c_lc.T @ (w_im + w_ml) + w_lc_c

    def _sense_traverse(self, t_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Step means on the traverse: Gauss-Legendre (4 nodes) on each piece between the times where
        the motion's derivatives jump."""
        self.traverse.mark()
        if self.traverse.phase_kind(t_s, t_s + dt_s) == "rest":  # at rest: the mid-step value is the mean
            return self._sense(t_s + 0.5 * dt_s)
        cuts = [t_s, *self.traverse.breakpoints(t_s, t_s + dt_s), t_s + dt_s]
        f, w = np.zeros(3), np.zeros(3)
        for a, b in zip(cuts[:-1], cuts[1:]):
            for x, wt in zip(_GL_X, _GL_W):
                fk, wk = self._sense_moving(a + x * (b - a))
                f += (wt * (b - a)) * fk
                w += (wt * (b - a)) * wk
        return f / dt_s, w / dt_s

    def _sense_turning(self, t_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact step means for the rotate/index profiles of a vehicle at rest
        (:meth:`sains.indexing.IndexSchedule.mean_seen`): ``f_l`` and ``w_il`` change only with
        the planet's rotation (over days), so their mid-step values hold over the step."""
        f_l, w_il = self._sense_l(t_s + 0.5 * dt_s)
        c0t = quat_to_mat(self.q0).T
        sch, t1 = self.schedule, t_s + dt_s
        f = sch.mean_seen(self.axis, c0t @ f_l, t_s, t1)
        w = sch.mean_seen(self.axis, c0t @ w_il, t_s, t1)
        w = w + self.axis * ((sch.angle_rate(t1)[0] - sch.angle_rate(t_s)[0]) / dt_s)
        return f, w

    def _write(self, t_s: float, f_c: np.ndarray, w_c: np.ndarray) -> None:
        c = self._write_const
        if c is None:
            lat, lon, h, v = self.site_at(t_s)
            q, _ = self.attitude_profile(t_s)
            c = (lat, lon, h, v, quat_normalize(q), self._astronomic(lat, lon, h), float(np.linalg.norm(v)))
            if self._static_frames is not None:  # a case at rest in its static frames: the same at every step
                self._write_const = c
        lat, lon, h, v, q, astro, speed = c
        out = self.v
        out["f_ic_c_mps2"][:] = f_c
        out["omega_ic_c_radps"][:] = w_c
        out["v_true_l_mps"][:] = v
        out["q_lc_true"][:] = q
        out["astro_lat_true_rad"][0], out["astro_lon_true_rad"][0] = astro
        if self.traverse is not None:
            out["distance_true_m"][0] = self.traverse.motion(t_s)[0]
        for name, val in (("lat_true_rad", lat), ("lon_true_rad", lon), ("h_true_m", h),
                          ("speed_true_mps", speed), ("t_tdb_s", self.epoch_tdb_s + t_s)):
            out[name][0] = val

    def step(self, t_s: float, dt_s: float) -> None:
        n = self._substeps
        h = dt_s / n
        bounds = sub_interval_bounds(t_s, dt_s, n)
        if self._static and self._static_frames is not None:  # every sub-interval's mean at once
            f_all, w_all = self._sense_static(np.array([b + 0.5 * h for b in bounds[:n]]), into=True)
            self._write(bounds[n], f_all[-1], w_all[-1])
            return
        for j in range(n):
            f, w = self._step_mean(bounds[j], h)
            self._f_sub[j], self._w_sub[j] = f, w
            if j < n - 1 and self.traverse is not None:
                # the path is integrated on from the last time asked: ask at each sub-interval's end, as
                # single steps do (their outputs), so that its rounding does not depend on the grouping
                self.traverse.lat_lon(bounds[j + 1])
        self._write(bounds[n], f, w)

    def _step_mean(self, t_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The means of the case's specific force and inertial rate over ``[t_s, t_s + dt_s]``."""
        t1 = t_s + dt_s
        if self._static:
            # only the planet's rotation varies (over days): the mid-step value is the mean
            f, w = self._sense(t_s + 0.5 * dt_s)
        elif self._turning_at_rest:
            f, w = self._sense_turning(t_s, dt_s)
        elif self.traverse is not None:
            f, w = self._sense_traverse(t_s, dt_s)
        else:  # Simpson mean over the step
            f0, w0 = self._sense(t_s)
            fm, wm = self._sense(t_s + 0.5 * dt_s)
            f1, w1 = self._sense(t1)
            f, w = (f0 + 4 * fm + f1) / 6.0, (w0 + 4 * wm + w1) / 6.0
        return f, w

    def _internal_state(self) -> dict:
        return {}

    def _restore_internal_state(self, state: dict) -> None:
        self._g_cache = None
        self._astro_cache = None
        self._w_nodes = None
        self._write_const = None
