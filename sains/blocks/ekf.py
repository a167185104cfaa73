"""The SAINS extended Kalman filter as a block (see :mod:`sains.ekf` for the math).

Inputs are what the sensors publish (IMU increments, star-camera slots, the
altimeter and odometer samples with their counters); outputs are the
estimates, their 1-sigma, the position covariance in metres, the innovations
and filter-health counters.  A measurement is processed once, when its
sensor's counter advances; its time tag (``frame_time_s``) sets the epoch of
the almanac.

Initial conditions follow eqs. (24) and (25): ``x_hat0 = x0 + sigma randn``
for position, velocity and attitude, drawn from the block's own generator
when ``init_perturb`` is set; the instrument-error estimates start at zero
with their specification sigma.
"""

from __future__ import annotations

import math

import numpy as np

from ..block import Block
from ..constants import ARCSEC
from .. import native
from ..ekf import _NATIVE_FITS, COUNTERS, N_ERR, N_SENS, FilterConfig, SainsEkf, inject
from ..health import HealthMonitor
from ..ins import NavState
from .altimeter import Altimeter
from .common import (SUB_MAX, body_ports, boolean, checked_sub_count, gravity_ports, integer, make_gravity,
                     mirror_ports, real, resolve_body, seed_port, unit_quaternion)
from .imu import ERROR_PORTS as IMU_ERROR_PORTS
from .imu import Imu
from .odometer import Odometer
from .star_sensor import N_SLOTS, StarSensor
from .vehicle import Vehicle

__all__ = ["SainsEkfBlock", "SENSOR_PORTS", "SUB_INPUTS", "default_config"]

#: the inputs of the IMU's sub-interval increments (``substeps``): a replayed or live IMU gives the
#: step's sums, and the filter then mechanizes each step as one interval
SUB_INPUTS = ("dv_sub_c_mps", "dtheta_sub_c_rad", "dt_sub_s", "imu_sub_count")

#: the star-camera parameters the filter models (mirrored as ``star_<name>``)
STAR_MODEL = ("bias_sigma", "scale_sigma", "nonorth_sigma_rad", "noise_sigma_rad", "almanac_error_sigma_rad",
              "exposure_s")

#: (state key, output port name, unit, size, description)
SENSOR_PORTS = (
    ("ba", "accel_bias_mps2", "m/s2", 3, "accelerometer bias"),
    ("bg", "gyro_bias_radps", "rad/s", 3, "gyro bias"),
    ("bs", "star_bias", "1", 3, "star-camera bias"),
    ("xa", "accel_scale", "1", 3, "accelerometer scale-factor errors"),
    ("xg", "gyro_scale", "1", 3, "gyro scale-factor errors"),
    ("xs", "star_scale", "1", 3, "star-camera scale-factor errors"),
    ("na", "accel_nonorth_rad", "rad", 6, "accelerometer non-orthogonality"),
    ("ng", "gyro_nonorth_rad", "rad", 6, "gyro non-orthogonality"),
    ("ns", "star_nonorth_rad", "rad", 6, "star-camera non-orthogonality"),
    ("dfl", "deflection_rad", "rad", 2, "deflection of the vertical the filter's field omits [xi north, eta east]"),
    ("dgu", "gravity_disturbance_mps2", "m/s2", 1, "vertical gravity disturbance the filter's field omits"),
    ("rot", "pf_rotation_rad", "rad", 3, "rotation of the true planet-fixed frame from the filter's (m axes)"),
    ("odo", "odometer_scale", "1", 1, "odometer scale-factor error"),
    ("tt", "turntable_home_error_rad", "rad", 1, "turntable home-angle error (case turned about z from the rover body)"),
)



def _norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a vector: what it computes (``sqrt(v.dot(v))``), without its wrapper."""
    return math.sqrt(float(v.dot(v)))


class SainsEkfBlock(Block):
    NAME = "ekf"
    DESCRIPTION = "SAINS error-state extended Kalman filter (stars, altitude, speed / zero-velocity updates)"
    PORTS = (
        *body_ports(""),
        *gravity_ports("filter", ""),
        real("lat0_rad", "parameter", 0.0, "rad", "nominal initial latitude x0", min=-np.pi / 2, max=np.pi / 2,
             origin="site"),
        real("lon0_rad", "parameter", 0.0, "rad", "nominal initial longitude x0", min=-2 * np.pi, max=2 * np.pi,
             origin="site"),
        real("h0_m", "parameter", 0.0, "m", "nominal initial height x0", min=-3e4, max=1e5, origin="site"),
        real("v0_l_mps", "parameter", 0.0, "m/s", "nominal initial ENU velocity x0", shape=(3,), min=-1e3, max=1e3,
             origin="site"),
        real("q_lc0", "parameter", [0.0, 0.0, 0.0, 1.0], "1", "nominal initial attitude quaternion x0", shape=(4,),
             origin="site"),
        boolean("init_perturb", "parameter", True, "initial estimate x0 + sigma randn (eq. 24)"),
        seed_port("seed of the filter's initial-error draw"),
        real("init_sigma_north_m", "parameter", 1e4, "m", "initial north position 1-sigma", min=0.0, max=1e7),
        real("init_sigma_east_m", "parameter", 1e4, "m", "initial east position 1-sigma", min=0.0, max=1e7),
        real("init_sigma_up_m", "parameter", 100.0, "m", "initial height 1-sigma", min=0.0, max=1e6),
        real("init_sigma_v_mps", "parameter", 0.1, "m/s", "initial velocity 1-sigma per axis", min=0.0, max=1e3),
        real("init_sigma_tilt_rad", "parameter", 60 * ARCSEC, "rad",
             "initial attitude 1-sigma about the horizontal axes, relative to the planet-fixed frame "
             "(a star-camera fix)", min=0.0, max=0.1, user_unit="arcsec"),
        real("init_sigma_heading_rad", "parameter", 60 * ARCSEC, "rad",
             "initial attitude 1-sigma about the vertical, relative to the planet-fixed frame", min=0.0, max=0.1,
             user_unit="arcsec"),
        *mirror_ports(Imu, [p.name for p in IMU_ERROR_PORTS], "", "filter's IMU model"),
        *mirror_ports(StarSensor, STAR_MODEL, "star_", "filter's star-camera model"),
        *mirror_ports(Altimeter, ("sigma_m",), "altimeter_", "filter's altimeter model (R_h)"),
        *mirror_ports(Odometer, ("sigma_mps", "scale_sigma", "slip_sigma"), "odometer_", "filter's odometer model"),
        *mirror_ports(Vehicle, ("turntable_home_error_sigma_rad",), "", "filter's model of the turntable"),
        real("zupt_sigma_mps", "parameter", 0.001, "m/s", "zero-velocity update 1-sigma per axis",
             min=1e-6, max=100.0),
        boolean("odometer_body_update", "parameter", False,
                "odometer update as the body-frame velocity: the forward speed and the non-holonomic "
                "constraints (zero lateral and vertical velocity of a wheeled rover; SainsEkf."
                "update_body_velocity); off: the scalar speed |v| (eq. 11)"),
        real("nonholonomic_sigma_mps", "parameter", 0.005, "m/s",
             "1-sigma of the rover's lateral and vertical body velocity (skid, suspension) in the "
             "non-holonomic constraints", min=1e-6, max=100.0),
        real("speed_update_min_mps", "parameter", 0.05, "m/s",
             "smallest estimated speed for a speed update (|v| has no derivative at rest)", min=1e-6, max=100.0),
        real("gate_probability", "parameter", 0.9999, "1", "chi-square gate: innovations beyond this quantile "
             "are rejected", min=0.5, max=1.0 - 1e-12),
        real("cov_dt_s", "parameter", 1.0, "s", "covariance propagation interval", min=1e-3, max=100.0),
        real("instrument_q_fraction_per_s", "parameter", 1e-6, "1/s",
             "instrument-error process noise, as a fraction of the prior variance per second", min=0.0, max=1.0),
        real("deflection_sigma_rad", "parameter", 0.0, "rad",
             "prior 1-sigma per axis of the deflection of the vertical the filter's field omits", min=0.0,
             max=0.01, user_unit="arcsec"),
        real("gravity_disturbance_sigma_mps2", "parameter", 0.0, "m/s2",
             "prior 1-sigma of the vertical gravity disturbance the filter's field omits", min=0.0, max=1.0,
             user_unit="mGal"),
        real("pf_rotation_sigma_rad", "parameter", 0.0, "rad",
             "prior 1-sigma per axis of the rotation of the true planet-fixed frame from the filter's "
             "(rotation-model difference)", min=0.0, max=0.01, user_unit="arcsec"),
        real("time_tag_bias_sigma_s", "parameter", 0.0, "s", "prior 1-sigma of the star-camera time-tag bias",
             min=0.0, max=10.0),
        real("time_tag_jitter_sigma_s", "parameter", 0.0, "s", "1-sigma of the star-camera time-tag jitter",
             min=0.0, max=10.0),
        real("catalogue_sigma_rad", "parameter", 0.0, "rad",
             "1-sigma per axis of the catalogue's star places at the epoch (added to the almanac error)",
             min=0.0, max=0.01, user_unit="arcsec"),
        boolean("motion_corrections", "parameter", False,
                "two-sample coning and sculling corrections in the mechanization (sains.ins.Mechanization); "
                "on by default when the vehicle's attitude profile turns it"),
        integer("recovery_star_rejections", "parameter", 20, "stars rejected in a row (no star accepted "
                "between) that trigger a recovery: the attitude covariance is inflated to cover the innovation",
                min=1, max=10**6),
        integer("recovery_alt_rejections", "parameter", 5, "altimeter samples rejected in a row that trigger a "
                "recovery: the height covariance is inflated to cover the innovation", min=1, max=10**6),
        integer("recovery_odometer_rejections", "parameter", 5, "speed / zero-velocity updates rejected in a "
                "row that trigger a recovery: the velocity covariance is inflated", min=1, max=10**6),
        integer("recovery_attempts", "parameter", 3, "recoveries of a sensor that fail in a row (another full "
                "run of rejections, nothing accepted) before the filter is lost on it (filter_ok = 0)",
                min=1, max=10**6),
        boolean("recovery_enabled", "parameter", True, "recover from rejection runs (off: a run only marks "
                "the filter lost on that sensor)"),
        boolean("use_stars", "parameter", True, "process star frames"),
        boolean("stars_while_moving", "parameter", True, "process star frames while the rover drives (the "
                "smear is bounded by the star sensor's blur limit); off: star fixes only at stops, judged by "
                "the odometer's last sample (the stars of a skipped frame are counted in n_star_skipped_moving)"),
        boolean("use_altimeter", "parameter", True, "process altimeter samples"),
        boolean("use_odometer", "parameter", True, "process odometer samples (speed and zero-velocity updates)"),
        # inputs
        real("dv_c_mps", "input", 0.0, "m/s", "IMU velocity increment, case frame", shape=(3,)),
        real("dtheta_c_rad", "input", 0.0, "rad", "IMU angle increment, case frame", shape=(3,)),
        real("dt_imu_s", "input", 0.0, "s", "interval of the IMU increments"),
        real("dv_sub_c_mps", "input", 0.0, "m/s", "IMU velocity increment over each sub-interval of the step, "
             "case frame", shape=(SUB_MAX, 3)),
        real("dtheta_sub_c_rad", "input", 0.0, "rad", "IMU angle increment over each sub-interval of the step, "
             "case frame", shape=(SUB_MAX, 3)),
        real("dt_sub_s", "input", 0.0, "s", "interval of each sub-interval's IMU increments", shape=(SUB_MAX,)),
        integer("imu_sub_count", "input", 0, "sub-intervals in the *_sub_* inputs, mechanized one after the "
                "other (0: not connected; dv_c_mps, dtheta_c_rad and dt_imu_s cover the step)"),
        integer("star_hip", "input", 0, "HIP number per star slot", shape=(N_SLOTS,)),
        real("s_c", "input", 0.0, "1", "measured star unit vector per slot, case frame", shape=(N_SLOTS, 3)),
        boolean("star_valid", "input", False, "star slot holds a measurement", shape=(N_SLOTS,)),
        integer("frame_count", "input", 0, "star-camera frame counter"),
        real("frame_time_s", "input", 0.0, "s", "simulation time of the star frame"),
        real("h_meas_m", "input", 0.0, "m", "altimeter height"),
        boolean("h_valid", "input", False, "altimeter sample valid"),
        integer("h_count", "input", 0, "altimeter sample counter"),
        real("speed_mps", "input", 0.0, "m/s", "odometer speed"),
        boolean("speed_valid", "input", False, "odometer sample valid"),
        boolean("wheels_still", "input", False, "odometer: wheels still (zero-velocity update)"),
        integer("speed_count", "input", 0, "odometer sample counter"),
        # outputs: estimates
        real("lat_rad", "output", 0.0, "rad", "estimated latitude"),
        real("lon_rad", "output", 0.0, "rad", "estimated longitude"),
        real("h_m", "output", 0.0, "m", "estimated height"),
        real("v_l_mps", "output", 0.0, "m/s", "estimated ENU velocity", shape=(3,)),
        real("q_lc", "output", [0.0, 0.0, 0.0, 1.0], "1", "estimated attitude quaternion q_lc", shape=(4,)),
        *(real(name, "output", 0.0, unit, f"estimated {what}", shape=(n,)) for _, name, unit, n, what in SENSOR_PORTS),
        # outputs: 1-sigma
        real("sigma_lat_rad", "output", 0.0, "rad", "1-sigma of the latitude"),
        real("sigma_lon_rad", "output", 0.0, "rad", "1-sigma of the longitude"),
        real("sigma_h_m", "output", 0.0, "m", "1-sigma of the height"),
        real("sigma_v_l_mps", "output", 0.0, "m/s", "1-sigma of the ENU velocity", shape=(3,)),
        real("sigma_att_l_rad", "output", 0.0, "rad", "1-sigma of the attitude error (ENU axes)", shape=(3,)),
        *(real(f"sigma_{name}", "output", 0.0, unit, f"1-sigma of the {what}", shape=(n,))
          for _, name, unit, n, what in SENSOR_PORTS),
        real("sigma_north_m", "output", 0.0, "m", "1-sigma of the position error, north"),
        real("sigma_east_m", "output", 0.0, "m", "1-sigma of the position error, east"),
        real("sigma_up_m", "output", 0.0, "m", "1-sigma of the position error, up"),
        real("cov_enu_m2", "output", 0.0, "m2", "position error covariance, east-north-up", shape=(3, 3)),
        real("t_nav_s", "output", 0.0, "s", "time of the navigation solution (sum of IMU intervals)"),
        # outputs: innovations and health
        real("innov_s_c", "output", 0.0, "1", "star innovations of the last frame, per slot", shape=(N_SLOTS, 3)),
        real("innov_h_m", "output", 0.0, "m", "altimeter innovation of the last sample"),
        real("astro_lat_rad", "output", 0.0, "rad",
             "estimated astronomic latitude: geodetic latitude plus the filter's deflection (field and state)"),
        real("astro_lon_rad", "output", 0.0, "rad", "estimated astronomic longitude"),
        real("sigma_astro_north_m", "output", 0.0, "m", "1-sigma of the astronomic position, north"),
        real("sigma_astro_east_m", "output", 0.0, "m", "1-sigma of the astronomic position, east"),
        real("nis_star", "output", 0.0, "1", "mean normalised innovation squared of the last frame's stars"),
        real("nis_alt", "output", 0.0, "1", "normalised innovation squared of the last altimeter sample"),
        real("nis_zupt", "output", 0.0, "1", "normalised innovation squared of the last zero-velocity update"),
        *(integer(f"n_{c}", "output", 0, f"count of {c.replace('_', ' ')} measurements") for c in COUNTERS),
        *(integer(f"n_recoveries_{k}", "output", 0, f"recoveries after runs of rejected {w} updates")
          for k, w in (("star", "star"), ("alt", "altimeter"), ("odometer", "odometer"))),
        integer("health_code", "output", 0, "why the filter is not healthy: 0 healthy; bits 1 covariance or state "
                "not finite, 2 lost on the stars, 4 on the altimeter, 8 on the odometer (sains.health)"),
        boolean("filter_ok", "output", True, "healthy: covariance finite, non-negative diagonal, state finite, "
                "and no sensor lost (health_code = 0)"),
    )

    # -- set-up -----------------------------------------------------------------------------
    def _config(self) -> FilterConfig:
        """The filter's configuration: its parameters, by name."""
        return FilterConfig.from_values(self.param)

    def setup(self) -> None:
        from ..almanac import Almanac

        self.body, self.epoch_tdb_s = resolve_body(self)
        self.gravity = make_gravity(self, self.body)
        self.almanac = Almanac(self.body, mag_max=6.0)
        cfg = self._config()
        self.filter = SainsEkf(self.body, self.gravity, cfg, self.almanac.star_directions_pf)
        q0 = unit_quaternion(self, "q_lc0")
        lat0, lon0, h0 = self.param("lat0_rad"), self.param("lon0_rad"), self.param("h0_m")
        nav0 = NavState(lat0, lon0, h0, np.asarray(self.param("v0_l_mps"), dtype=float), q0)
        P0 = self.filter.initial_covariance(lat0, h0)
        rng = np.random.Generator(np.random.PCG64(self.param("seed")))
        if self.param("init_perturb"):
            z = np.zeros(N_ERR)
            z[:9] = self.filter.initial_sigmas(lat0, h0)[:9] * rng.standard_normal(9)
            d = self.filter.initial_transform(lat0) @ z
            nav0, _ = inject(nav0, np.zeros(N_SENS), -d)  # estimate = truth + sigma randn (eq. 24)
        self.filter.reset(nav0, P0, t_nav_s=self.time_s)
        self.health = HealthMonitor({k: self.param(f"recovery_{k}_rejections") for k in ("star", "alt", "odometer")},
                                    self.param("recovery_enabled"), self.param("recovery_attempts"))
        self._health_dirty = True
        self.last = {"frame": int(self.value("frame_count")), "h": int(self.value("h_count")),
                     "speed": int(self.value("speed_count"))}
        self._lay = self._layout_slots()
        # the store's address (never reallocated) and the slots sains_filter_outputs writes, for the kernel
        self._r_at, self._native_slots_at = self.r.ctypes.data, self._lay["native"].ctypes.data
        self._p_written = -1
        self._write()

    # -- stepping ---------------------------------------------------------------------------
    def step(self, t_s: float, dt_s: float) -> None:
        f = self.filter
        v = self.v
        n_sub = checked_sub_count(self.instance_name, "imu_sub_count", v["imu_sub_count"][0])
        if n_sub > 0:
            self._propagate_sub(v["dv_sub_c_mps"][:n_sub], v["dtheta_sub_c_rad"][:n_sub], v["dt_sub_s"][:n_sub])
        else:
            self._propagate(v["dv_c_mps"], v["dtheta_c_rad"], float(v["dt_imu_s"][0]))
        frame = int(v["frame_count"][0])
        if frame != self.last["frame"]:
            self.last["frame"] = frame
            moving = self.last["speed"] > 0 and not self.value("wheels_still")
            if self.param("use_stars") and moving and not self.param("stars_while_moving"):
                f.counts["star_skipped_moving"] += int(np.count_nonzero(np.asarray(self.inp("star_valid"))))
            elif self.param("use_stars"):
                valid = np.asarray(self.inp("star_valid")) != 0
                hips = np.asarray(self.inp("star_hip"))[valid]
                s = np.asarray(self.inp("s_c"), dtype=float)[valid]
                self.out("innov_s_c")[:] = 0.0
                known = self.almanac.catalogue.known(hips)
                if not known.all():  # an unknown star ID is an invalid measurement: counted, never fatal
                    n_unknown = int((~known).sum())
                    f.counts["star_invalid"] += n_unknown
                    f.counts["star_rejected"] += n_unknown
                    valid[np.flatnonzero(valid)[~known]] = False
                    hips, s = hips[known], s[known]
                if len(hips):
                    inv0 = f.counts["star_invalid"]
                    acc, rej = f.update_stars(self.epoch_tdb_s + self.value("frame_time_s"), hips, s)
                    innov = f.last_star_innov.reshape(-1, 3)
                    self.out("innov_s_c")[np.flatnonzero(valid)[:len(innov)]] = innov
                    gated = rej - (f.counts["star_invalid"] - inv0)
                    # np.sqrt(np.mean(np.sum(innov ** 2, axis=1))) without the wrappers: the same reductions
                    rms = (math.sqrt(float(np.add.reduce(np.add.reduce(innov * innov, axis=1))) / len(innov))
                           if len(innov) else 0.0)
                    self._observe("star", acc, gated, rms)
        hc = int(v["h_count"][0])
        if hc != self.last["h"]:
            self.last["h"] = hc
            if self.param("use_altimeter") and self.value("h_valid"):
                h_meas = self.value("h_meas_m")
                self.out("innov_h_m")[0] = h_meas - f.nav.h_m
                ok = f.update_altitude(h_meas)
                if math.isfinite(h_meas):
                    self._observe("alt", ok, not ok, abs(float(self.out("innov_h_m")[0])))
        sc = int(v["speed_count"][0])
        if sc != self.last["speed"]:
            self.last["speed"] = sc
            if self.param("use_odometer") and self.value("speed_valid"):
                n0 = f.counts["zupt_rejected"] + f.counts["speed_rejected"] - f.counts["invalid_input"]
                a0 = f.counts["zupt_accepted"] + f.counts["speed_accepted"]
                if self.value("wheels_still") and math.isfinite(self.value("speed_mps")):  # NaN: invalid
                    innov = _norm(f.nav.v_l_mps)
                    f.update_zupt()
                else:
                    innov = abs(self.value("speed_mps") - _norm(f.nav.v_l_mps))
                    if self.param("odometer_body_update"):
                        f.update_body_velocity(self.value("speed_mps"))
                    else:
                        f.update_speed(self.value("speed_mps"))
                acc = f.counts["zupt_accepted"] + f.counts["speed_accepted"] - a0
                rej = f.counts["zupt_rejected"] + f.counts["speed_rejected"] - f.counts["invalid_input"] - n0
                self._observe("odometer", acc, rej, innov)
        self._write()

    def _propagate(self, dv_c: np.ndarray, dth_c: np.ndarray, dt_imu: float) -> None:
        """Mechanize one interval of IMU increments (a non-finite one is counted and skipped)."""
        f = self.filter
        if dt_imu > 0.0 or not math.isfinite(dt_imu):
            dv = dv_c.copy()
            dth = dth_c.copy()
            if math.isfinite(dt_imu + float(dv.sum()) + float(dth.sum())):
                f.propagate(dv, dth, dt_imu)
            else:
                f.counts["invalid_input"] += 1

    def _propagate_sub(self, dv_c: np.ndarray, dth_c: np.ndarray, dt_imu: np.ndarray) -> None:
        """:meth:`_propagate` of each sub-interval in turn (n x 3 increments, n intervals); when all are
        finite and positive, the filter corrects them at once."""
        # all finite when their sum is (a NaN or infinity makes it one; a sum that is not finite goes to the
        # interval-by-interval path, which settles each); all positive when the least is
        if math.isfinite(float(dt_imu.sum()) + float(dv_c.sum()) + float(dth_c.sum())) and float(dt_imu.min()) > 0.0:
            self.filter.propagate_intervals(dv_c, dth_c, dt_imu)
            return
        for j in range(len(dt_imu)):
            self._propagate(dv_c[j], dth_c[j], float(dt_imu[j]))

    def _observe(self, sensor: str, accepted: int, rejected: int, innovation: float) -> None:
        """Feed one sensor's update outcome to the health monitor (recovery, lost state)."""
        h = self.health
        lost = h.lost[sensor]
        h.observe(self.filter, sensor, accepted, rejected, innovation)
        self._health_dirty = self._health_dirty or lost != h.lost[sensor]

    def _write(self) -> None:
        f = self.filter
        lay = self._lay
        kernel = native.FILTER_OUTPUTS
        if kernel is not None and f.p_version != self._p_written and _NATIVE_FITS:  # compiled: the same bits
            a = f._kernel_args()
            a.load(f.nav, f.sens)
            P = np.ascontiguousarray(f.P, dtype=float)
            ok = kernel(P.ctypes.data, a.st_at, a.sens_at, *f.enu_scales(), self._r_at, self._native_slots_at)
            self._p_written = f.p_version
            self._write_rest(ok == 1)
            return
        nav = f.nav
        r = self.r
        r[lay["lat"]] = nav.lat_rad
        r[lay["lon"]] = nav.lon_rad
        r[lay["h"]] = nav.h_m
        r[lay["v"]] = nav.v_l_mps
        r[lay["q"]] = nav.q_lc
        r[lay["sens"]] = f.sens
        if f.p_version != self._p_written:  # sigmas change only when P does
            sig = f.sigmas()
            r[lay["sig_sens"]] = sig[9:]
            r[lay["sig_pos"]] = sig[0:3]
            r[lay["sig_v"]] = sig[3:6]
            r[lay["sig_att"]] = sig[6:9]
            cov = f.position_cov_enu_m2()
            r[lay["cov"]] = cov.ravel()
            d = np.sqrt(np.maximum(cov.diagonal(), 0.0))  # np.clip(.., 0.0, None) is this np.maximum
            r[lay["sig_e"]], r[lay["sig_n"]], r[lay["sig_u"]] = d[0], d[1], d[2]
            self._p_written = f.p_version
            self._health_dirty = True
        self._write_rest(None)

    def _write_rest(self, healthy: bool | None) -> None:
        """The outputs besides the estimate and its covariance's; ``healthy``: the filter's
        ``healthy()`` when its covariance changed (else None: the health code only when dirty)."""
        f = self.filter
        r = self.r
        lay = self._lay
        if healthy is not None or self._health_dirty:
            code = self.health.code(f, healthy)
            self.i[lay["code"]] = code
            self.i[lay["ok"]] = 1 if code == 0 else 0
            self._health_dirty = False
        r[lay["astro"]] = f.astronomic()
        r[lay["t_nav"]] = f.t_nav_s
        for key, name in (("star", "nis_star"), ("alt", "nis_alt"), ("zupt", "nis_zupt")):
            v = f.last_nis[key]
            r[lay[name]] = v if math.isfinite(v) else 0.0
        self.i[lay["counts"]] = list(map(f.counts.__getitem__, COUNTERS))
        self.i[lay["recoveries"]] = [self.health.recoveries[k] for k in ("star", "alt", "odometer")]

    def _layout_slots(self) -> dict:
        """Store slots of the outputs written at every step (vectorised writes)."""
        L = self.layout()

        def rs(name):
            kind, off = L.port_slot[name]
            return slice(off, off + L.ports[name].size)

        def one(name):
            return L.port_slot[name][1]

        first, last = SENSOR_PORTS[0][1], SENSOR_PORTS[-1][1]
        sens = slice(rs(first).start, rs(last).stop)
        sig_sens = slice(rs("sigma_" + first).start, rs("sigma_" + last).stop)
        assert sens.stop - sens.start == N_SENS and sig_sens.stop - sig_sens.start == N_SENS
        sig_pos = slice(one("sigma_lat_rad"), one("sigma_h_m") + 1)
        assert sig_pos.stop - sig_pos.start == 3
        counts = [one(f"n_{c}") for c in COUNTERS]
        return {"lat": one("lat_rad"), "lon": one("lon_rad"), "h": one("h_m"), "v": rs("v_l_mps"), "q": rs("q_lc"),
                "sens": sens, "sig_sens": sig_sens, "sig_pos": sig_pos, "sig_v": rs("sigma_v_l_mps"),
                "sig_att": rs("sigma_att_l_rad"), "cov": rs("cov_enu_m2"), "sig_e": one("sigma_east_m"),
                "sig_n": one("sigma_north_m"), "sig_u": one("sigma_up_m"), "t_nav": one("t_nav_s"),
                "nis_star": one("nis_star"), "nis_alt": one("nis_alt"), "nis_zupt": one("nis_zupt"),
                "counts": np.array(counts), "ok": one("filter_ok"), "code": one("health_code"),
                "recoveries": np.array([one(f"n_recoveries_{k}") for k in ("star", "alt", "odometer")]),
                "astro": [one(n) for n in ("astro_lat_rad", "astro_lon_rad", "sigma_astro_north_m",
                                           "sigma_astro_east_m")],
                # the slots sains_filter_outputs writes (sains/native/outputs.c): the sigmas, the ENU covariance by
                # rows, its sigmas (east, north, up), the estimate (lat, lon, h, v_l, q_lc), the instrument estimates
                "native": np.array([*range(sig_pos.start, sig_pos.stop), *range(rs("sigma_v_l_mps").start,
                                    rs("sigma_v_l_mps").stop), *range(rs("sigma_att_l_rad").start,
                                    rs("sigma_att_l_rad").stop), *range(sig_sens.start, sig_sens.stop),
                                    *range(rs("cov_enu_m2").start, rs("cov_enu_m2").stop), one("sigma_east_m"),
                                    one("sigma_north_m"), one("sigma_up_m"), one("lat_rad"), one("lon_rad"), one("h_m"),
                                    *range(rs("v_l_mps").start, rs("v_l_mps").stop),
                                    *range(rs("q_lc").start, rs("q_lc").stop), *range(sens.start, sens.stop)],
                                   dtype=np.intc)}

    # -- state ------------------------------------------------------------------------------
    def _internal_state(self) -> dict:
        # whether the covariance outputs in r are those of the current P: they are written when P changes,
        # with the position of that moment (cov_enu), so a restore keeps them rather than recomputing
        return {"filter": self.filter.get_state(), "last": dict(self.last), "health": self.health.get_state(),
                "p_written_current": self._p_written == self.filter.p_version}

    def _restore_internal_state(self, st: dict) -> None:
        self.filter.set_state(st["filter"])
        self.last = dict(st["last"])
        if "health" in st:
            self.health.set_state(st["health"])
        self._p_written = self.filter.p_version if st.get("p_written_current") else -1
        self._health_dirty = True



def default_config(**overrides) -> FilterConfig:
    """The filter's configuration from the EKF block's parameter defaults, with ``overrides``
    (port name -> SI value): a filter set up outside a co-simulation (tests, analyses)."""
    values = {p.name: p.start for p in SainsEkfBlock.ports("parameter")}
    unknown = set(overrides) - set(values)
    if unknown:
        raise KeyError(f"not parameters of the EKF: {sorted(unknown)}")
    values.update(overrides)
    return FilterConfig.from_values(values.__getitem__)
