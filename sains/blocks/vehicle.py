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

from ..attitude import quat_mult, quat_normalize, quat_to_mat, rotvec_to_quat
from ..geodesy import cross3, mat_lm, r_l
from ..block import Block
from ..constants import ARCSEC
from ..errors import SainsInputError
from .common import body_ports, gravity_ports, make_gravity, real, resolve_body, seed_port, string, unit_quaternion

__all__ = ["Vehicle"]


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
        string("attitude_profile", "parameter", "static", "attitude profile: static or rotate",
               choices=("static", "rotate")),
        real("profile_axis_c", "parameter", [0.0, 0.0, 1.0], "1", "rotation axis of the rotate profile (case frame)",
             shape=(3,)),
        real("profile_rate_radps", "parameter", 0.0, "rad/s", "rate of the rotate profile", min=-10.0, max=10.0,
             user_unit="deg/s"),
        # outputs
        real("f_ic_c_mps2", "output", 0.0, "m/s2", "true specific force of the case, case frame (step mean)",
             shape=(3,)),
        real("omega_ic_c_radps", "output", 0.0, "rad/s",
             "true angular rate of the case relative to inertial space, case frame (step mean)", shape=(3,)),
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
    )

    def setup(self) -> None:
        self.body, self.epoch_tdb_s = resolve_body(self)
        self.gravity = make_gravity(self, self.body, tail=self.param("gravity_tail"), seed=self.param("seed"))
        rng = np.random.Generator(np.random.PCG64([self.param("seed"), 1]))
        sig = self.param("deflection_error_sigma_rad")
        #: the deflection error added to the field, (xi north, eta east) rad
        self.deflection_error_rad = tuple(float(x) for x in sig * rng.standard_normal(2)) if sig > 0 else (0.0, 0.0)
        self.q0 = unit_quaternion(self, "q_lc")
        axis = np.asarray(self.param("profile_axis_c"), dtype=float)
        if self.param("attitude_profile") == "rotate":
            n = float(np.linalg.norm(axis))
            if not n > 0.0:
                raise SainsInputError(f"{self.instance_name}.profile_axis_c", axis.tolist(), "must be a non-zero vector")
            axis = axis / n
        self.axis = axis
        self.lat, self.lon, self.h = self.param("lat_rad"), self.param("lon_rad"), self.param("h_m")
        self._g_cache: tuple | None = None
        self._w_nodes = None
        self._static = self.param("attitude_profile") == "static" and type(self).site_at is Vehicle.site_at
        if type(self).site_at is not Vehicle.site_at and self.gravity.degree and self.gravity.degree > 20:
            # a moving vehicle on a high-degree field: evaluate it on a local grid and interpolate
            # (sains.gravity_cache: below 3e-8 m/s^2 on a 500 m grid, against 0.3-5 ms per direct call)
            from ..gravity_cache import CachedGravity

            self.gravity = CachedGravity(self.gravity)
        f, w = self._sense(0.0)
        self._write(0.0, f, w)

    # -- motion hooks ----------------------------------------------------------------------
    def attitude_profile(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q_lc, omega_lc_c)`` at time ``t_s``: attitude and its rate relative to l."""
        if self.param("attitude_profile") == "rotate":
            rate = self.param("profile_rate_radps")
            return quat_mult(self.q0, rotvec_to_quat(self.axis * rate * t_s)), self.axis * rate
        return self.q0, np.zeros(3)

    def site_at(self, t_s: float) -> tuple[float, float, float, np.ndarray]:
        """``(lat, lon, h, v_l)`` at ``t_s``; the stationary vehicle stays put."""
        return self.lat, self.lon, self.h, np.zeros(3)

    # -- physics ---------------------------------------------------------------------------
    def _gravitation_l(self, lat: float, lon: float, h: float) -> np.ndarray:
        key = (lat, lon, h)
        if self._g_cache is None or self._g_cache[0] != key:
            g = np.asarray(self.gravity.gravitation_l(lat, lon, h), dtype=float)
            xi, eta = self.deflection_error_rad
            if xi or eta:  # the horizontal gravity of a zenith tilted by (xi north, eta east)
                g = g + np.array([g[2] * eta, g[2] * xi, 0.0])
            xi_f, eta_f = self.gravity.deflection(lat, lon, h)  # arcsec, of gravity (centrifugal included)
            astro = (lat + xi_f * ARCSEC + xi, lon + (eta_f * ARCSEC + eta) / math.cos(lat))
            self._g_cache = (key, g, astro)
        return self._g_cache[1]

    def _omega_m(self, t_s: float) -> np.ndarray:
        """The planet's inertial angular velocity in m, linear between 1-s nodes.

        The IAU rate varies over days (the Moon's librations: 1e-3 of the spin
        over a month), so linear interpolation on a 1 s grid is exact to ~1e-15
        rad/s and saves the rotation model at every step.
        """
        k = math.floor(t_s)
        if self._w_nodes is None or self._w_nodes[0] != k:
            _, w0 = self.body.rotation.mat_mj_and_omega(self.epoch_tdb_s + k)
            _, w1 = self.body.rotation.mat_mj_and_omega(self.epoch_tdb_s + k + 1.0)
            self._w_nodes = (k, w0, w1)
        _, w0, w1 = self._w_nodes
        return w0 + (t_s - k) * (w1 - w0)

    def _omega_mj_l(self, t_s: float, lat: float, lon: float) -> np.ndarray:
        if self.param("rotation") == "iau":
            return mat_lm(lat, lon) @ self._omega_m(t_s)
        w = self.body.omega_radps
        return np.array([0.0, w * np.cos(lat), w * np.sin(lat)])

    def _sense(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Instantaneous true specific force and inertial rate of the case, case frame."""
        lat, lon, h, _ = self.site_at(t_s)
        q, w_lc_c = self.attitude_profile(t_s)
        c_lc = quat_to_mat(q)
        w_il = self._omega_mj_l(t_s, lat, lon)
        cen = -cross3(w_il, cross3(w_il, r_l(self.body, lat, h)))
        f_l = -self._gravitation_l(lat, lon, h) - cen
        return c_lc.T @ f_l, c_lc.T @ w_il + w_lc_c

    def _write(self, t_s: float, f_c: np.ndarray, w_c: np.ndarray) -> None:
        lat, lon, h, v = self.site_at(t_s)
        q, _ = self.attitude_profile(t_s)
        self.out("f_ic_c_mps2")[:] = f_c
        self.out("omega_ic_c_radps")[:] = w_c
        self.out("v_true_l_mps")[:] = v
        self.out("q_lc_true")[:] = quat_normalize(q)
        self._gravitation_l(lat, lon, h)
        self.out("astro_lat_true_rad")[0], self.out("astro_lon_true_rad")[0] = self._g_cache[2]
        for name, val in (("lat_true_rad", lat), ("lon_true_rad", lon), ("h_true_m", h),
                          ("speed_true_mps", float(np.linalg.norm(v))), ("t_tdb_s", self.epoch_tdb_s + t_s)):
            self.out(name)[0] = val

    def step(self, t_s: float, dt_s: float) -> None:
        t1 = t_s + dt_s
        if self._static:
            # only the planet's rotation varies (over days): the mid-step value is the mean
            f, w = self._sense(t_s + 0.5 * dt_s)
        else:  # Simpson mean over the step
            f0, w0 = self._sense(t_s)
            fm, wm = self._sense(t_s + 0.5 * dt_s)
            f1, w1 = self._sense(t1)
            f, w = (f0 + 4 * fm + f1) / 6.0, (w0 + 4 * wm + w1) / 6.0
        self._write(t1, f, w)

    def _internal_state(self) -> dict:
        return {}

    def _restore_internal_state(self, state: dict) -> None:
        self._g_cache = None
        self._w_nodes = None
        self._static = self.param("attitude_profile") == "static" and type(self).site_at is Vehicle.site_at
