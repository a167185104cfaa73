"""Star camera: the paper's equations (7)-(9).

Every ``frame_interval_s`` the camera takes a frame.  A star is reported if it
is brighter than ``mag_max`` (Hipparcos Hp), inside the field of view (a cone
of half-angle ``fov_half_angle_rad`` about the boresight, given in the case
frame; default zenith-pointing for a level case), above the elevation mask,
and farther than ``sun_exclusion_rad`` from the Sun.  The brightest
``max_stars`` go into fixed slots ``k = 1..N_SLOTS``: ``star_hip[k]``,
``s_c[k,1..3]`` and ``star_valid[k]``.

The measured unit vector is eq. (9):

    y_s = (I + Y_s + Xi_s)(mat_lc^T mat_lm s_m + b_s) + u_s,  u_s ~ N(0, sigma^2 I)

with ``s_m`` the true apparent direction of the star.  The truth almanac is
the filter's almanac plus an optional almanac error (``almanac_error_sigma_rad``
per tangent axis, white from frame to frame or constant per star), as in the
paper's "1 as stochastic errors".
"""

from __future__ import annotations

import math

import numpy as np

from ..attitude import quat_to_mat
from ..block import Block, rng_from_state, rng_state
from ..constants import ARCSEC, DEG
from ..errors import SainsInputError
from ..faults import FaultSet, faults_port
from .. import native
from ..geodesy import cross_rows, dot3_rows, geodetic_to_pf, mat3_rows, mat_lm
from ..indexing import star_smear_variances
from ..instruments import TriadErrors
from ..units import ppm_to_ratio
from .common import (body_ports, boolean, integer, real, resolve_body, seed_port, triad_truth_ports)
from .periodic import samples_until

__all__ = ["StarSensor", "N_SLOTS"]

N_SLOTS = 10  #: star slots per frame (a structural constant of the interface)


def _norms(v: np.ndarray) -> np.ndarray:
    """The length of each row of ``v`` (n x 3), its squares summed in the order of sains/native/camera.c."""
    return np.sqrt(dot3_rows(v, v))


def _tangent_bases(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``s`` (n x 3), two unit vectors orthogonal to it and to each other."""
    a = np.zeros_like(s)
    near_x = np.abs(s[:, 0]) >= 0.9
    a[~near_x, 0] = 1.0
    a[near_x, 1] = 1.0
    e1 = cross_rows(s, a)
    e1 /= _norms(e1)[:, None]
    return e1, cross_rows(s, e1)


class StarSensor(Block):
    NAME = "star_sensor"
    DESCRIPTION = "Star camera with bias, scale-factor, non-orthogonality and white noise (SAINS eqs. 7-9)"
    PORTS = (
        *body_ports("truth"),
        real("frame_interval_s", "parameter", 2.0, "s", "time between frames", min=0.01, max=86400.0),
        integer("max_stars", "parameter", N_SLOTS, f"stars reported per frame (at most {N_SLOTS})",
                min=0, max=N_SLOTS),
        real("boresight_c", "parameter", [0.0, 0.0, 1.0], "1", "camera boresight in the case frame (any length; "
             "components within +-1000 so that its norm is finite)", shape=(3,), min=-1e3, max=1e3),
        real("fov_half_angle_rad", "parameter", 10.0 * DEG, "rad", "half-angle of the field of view",
             min=0.0, max=np.pi / 2, user_unit="deg"),
        real("mag_max", "parameter", 5.5, "1", "faintest Hipparcos Hp magnitude detected", min=-2.0, max=12.0),
        real("elevation_mask_rad", "parameter", 5.0 * DEG, "rad", "lowest elevation of a usable star",
             min=-np.pi / 2, max=np.pi / 2, user_unit="deg"),
        real("sun_exclusion_rad", "parameter", 30.0 * DEG, "rad", "smallest angle between a star and the Sun",
             min=0.0, max=np.pi, user_unit="deg"),
        real("noise_sigma_rad", "parameter", ARCSEC, "rad", "white noise u_s, 1-sigma per component",
             min=0.0, max=0.1, user_unit="arcsec", variability="tunable"),
        real("bias_sigma", "parameter", ARCSEC, "1", "bias b_s 1-sigma per component (unit-vector units)",
             min=0.0, max=0.1, user_unit="arcsec"),
        real("scale_sigma", "parameter", ppm_to_ratio(10.0), "1", "scale-factor error 1-sigma", min=0.0, max=0.1,
             user_unit="ppm"),
        real("nonorth_sigma_rad", "parameter", ARCSEC, "rad", "non-orthogonality 1-sigma", min=0.0, max=0.1,
             user_unit="arcsec"),
        real("almanac_error_sigma_rad", "parameter", ARCSEC, "rad",
             "almanac error 1-sigma per tangent axis (truth minus almanac)", min=0.0, max=0.01, user_unit="arcsec"),
        boolean("almanac_error_per_star", "parameter", False,
                "almanac error constant for each star (True) or white from frame to frame (False)"),
        boolean("catalogue_errors", "parameter", False,
                "the world's star places differ from the catalogue by each star's Hipparcos 2 standard errors "
                "(drawn once per run, propagated to the epoch)", origin="truth"),
        real("time_tag_bias_s", "parameter", 0.0, "s", "frame time tag minus the true time of the frame",
             min=-10.0, max=10.0, origin="truth"),
        real("time_tag_jitter_s", "parameter", 0.0, "s", "white time-tag jitter, 1-sigma per frame",
             min=0.0, max=10.0, origin="truth"),
        real("exposure_s", "parameter", 0.0, "s",
             "exposure time: a star smears over exposure x |omega_ic_c x s| (0 = an instantaneous frame, the "
             "paper's)", min=0.0, max=10.0),
        real("blur_limit_rad", "parameter", 60.0 * ARCSEC, "rad",
             "longest smear a frame may have: a frame with a longer one is rejected (counted in "
             "n_frames_blurred); shorter smears add (length^2 / 12) to the noise variance", min=0.0, max=0.1,
             user_unit="arcsec"),
        boolean("errors_enabled", "parameter", True, "draw the systematic errors"),
        boolean("noise_enabled", "parameter", True, "add the white noise u_s", variability="tunable"),
        seed_port("seed of the star camera's random generator"),
        faults_port(),
        real("lat_true_rad", "input", 0.0, "rad", "true latitude"),
        real("lon_true_rad", "input", 0.0, "rad", "true longitude"),
        real("h_true_m", "input", 0.0, "m", "true height"),
        real("q_lc_true", "input", [0.0, 0.0, 0.0, 1.0], "1", "true attitude quaternion q_lc", shape=(4,)),
        real("omega_ic_c_radps", "input", 0.0, "rad/s", "true inertial angular rate of the case, case frame",
             shape=(3,)),
        integer("star_hip", "output", 0, "HIP number of the star in each slot (0 = empty)", shape=(N_SLOTS,)),
        real("s_c", "output", 0.0, "1", "measured unit vector of the star in each slot, case frame",
             shape=(N_SLOTS, 3)),
        boolean("star_valid", "output", False, "slot holds a measurement", shape=(N_SLOTS,)),
        integer("n_stars", "output", 0, "number of stars in the last frame"),
        integer("frame_count", "output", 0, "number of frames taken so far"),
        integer("n_frames_blurred", "output", 0, "frames rejected for a smear above blur_limit_rad"),
        real("frame_time_s", "output", 0.0, "s", "time tag of the last frame (simulation time)"),
        real("sun_elevation_rad", "output", 0.0, "rad", "elevation of the Sun at the last frame"),
        *triad_truth_ports("star", "star camera", "1", ""),
    )

    def setup(self) -> None:
        from ..almanac import Almanac

        self.body, self.epoch_tdb_s = resolve_body(self)
        b = np.asarray(self.param("boresight_c"), dtype=float)
        nb = float(np.linalg.norm(b))
        if not nb > 1e-9:
            raise SainsInputError(f"{self.instance_name}.boresight_c", b.tolist(), "must be a non-zero vector")
        self.boresight = b / nb
        catalogue = None
        if self.param("catalogue_errors"):
            from ..almanac import load_catalogue, load_catalogue_errors
            from ..catalogue_errors import draw_catalogue_errors, perturb_catalogue

            cat = load_catalogue(self.param("mag_max"))
            draw = draw_catalogue_errors(cat, load_catalogue_errors().for_catalogue(cat),
                                         np.random.Generator(np.random.PCG64([self.param("seed"), 2])))
            catalogue = perturb_catalogue(cat, draw)
        self.almanac = Almanac(self.body, catalogue, mag_max=self.param("mag_max"))
        self.rng = np.random.Generator(np.random.PCG64(self.param("seed")))
        self.time_rng = np.random.Generator(np.random.PCG64([self.param("seed"), 3]))
        if self.param("errors_enabled"):
            self.err = TriadErrors.draw(self.rng, self.param("bias_sigma"), self.param("scale_sigma"),
                                        self.param("nonorth_sigma_rad"))
        else:
            self.err = TriadErrors.zero()
        self._m = self.err.matrix()
        self.t0_s = self.time_s
        self.fault_set = FaultSet.for_block(self)
        cat = self.almanac.catalogue
        self._fault_hips = cat.hip[cat.hp_mag <= self.param("mag_max")] if self.fault_set else cat.hip[:0]
        self.next_k = 1  # frame k is taken at t0 + k * frame_interval_s
        self._per_star: dict[int, np.ndarray] = {}
        self.out("star_bias_true")[:] = self.err.bias
        self.out("star_scale_true")[:] = self.err.scale
        self.out("star_nonorth_true_rad")[:] = self.err.nonorth

    def _almanac_error(self, hip: int, s: np.ndarray, sig: float | None = None,
                       per_star: bool | None = None) -> np.ndarray:
        """:meth:`_almanac_errors` of one star (its normals drawn here)."""
        if sig is None:
            sig, per_star = self.param("almanac_error_sigma_rad"), self.param("almanac_error_per_star")
        normals = None if sig == 0.0 or per_star else self.rng.standard_normal((1, 2))
        return self._almanac_errors([hip], np.reshape(s, (1, 3)), sig, per_star, normals)[0]

    def _almanac_errors(self, hips, s: np.ndarray, sig: float, per_star: bool, normals) -> np.ndarray:
        """The directions ``s`` (n x 3) with the almanac's error of ``sig`` rad per axis
        (``almanac_error_sigma_rad``) across each line of sight: each star's own fixed draw with
        ``per_star`` (``almanac_error_per_star``: a function of the seed and the HIP number), else
        ``normals`` (n x 2), drawn by the caller from the camera's generator."""
        if sig == 0.0:
            return s
        if per_star:  # each star's own draw, kept
            normals = self._kept_normals(hips)
        e1, e2 = _tangent_bases(s)
        v = s + sig * (normals[:, :1] * e1 + normals[:, 1:] * e2)
        return v / _norms(v)[:, None]

    def _kept_normals(self, hips) -> np.ndarray:
        """The almanac-error normals of the stars ``hips`` (n x 2), each star's own (almanac_error_per_star)."""
        return np.array([self._per_star_normals(int(h)) for h in hips])

    def _per_star_normals(self, hip: int) -> np.ndarray:
        n = self._per_star.get(hip)
        if n is None:
            n = self._per_star[hip] = np.random.Generator(np.random.PCG64([self.param("seed"), hip])).standard_normal(2)
        return n

    def select(self, t_tdb_s: float, lat: float, lon: float, h: float, c_lc: np.ndarray):
        """Stars visible to the camera: (hip, mag, s_m) sorted brightest first."""
        c_lm = mat_lm(lat, lon)
        return self._select(t_tdb_s, lat, lon, h, c_lm, c_lc.T @ c_lm)

    def _select(self, t_tdb_s: float, lat: float, lon: float, h: float, c_lm: np.ndarray, c_cm: np.ndarray):
        """:meth:`select` with the site's ``mat_lm`` and the camera's ``c_cm = c_lc^T c_lm``."""
        fov = self.param("fov_half_angle_rad")
        mask = math.sin(self.param("elevation_mask_rad"))
        margin = 1e-3  # rad; the coarse places are good to ~25"
        b_m = c_cm.T @ self.boresight
        coarse = self.almanac.coarse_cosines(t_tdb_s, np.array([b_m, c_lm[2]]))
        cos = coarse.cos
        cand = np.flatnonzero(cos[:, 0] >= math.cos(min(fov + margin, np.pi)))  # in the field, then above the mask
        cand = cand[cos[cand, 1] >= mask - margin]
        if cand.size == 0:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3))
        hip = coarse.hip[cand]
        site = geodetic_to_pf(self.body, lat, lon, h)
        s_m = self.almanac.star_directions_pf(t_tdb_s, site, index=coarse.rows[cand])
        sun = self.almanac.sun_pf(t_tdb_s, lat, lon, h)
        self.out("sun_elevation_rad")[0] = sun.elevation_rad
        ok = ((s_m @ b_m >= math.cos(fov)) & (s_m @ c_lm[2] >= mask)
              & (s_m @ sun.s_m <= math.cos(self.param("sun_exclusion_rad"))))
        mag = coarse.mag[cand][ok]
        order = np.argsort(mag, kind="stable")
        return hip[ok][order], mag[order], s_m[ok][order]

    def measure(self, s_c_true: np.ndarray, smear_var: float = 0.0) -> np.ndarray:
        """:meth:`measure_frame` of one star (its noise drawn here)."""
        return self.measure_frame(np.reshape(s_c_true, (1, 3)), np.array([smear_var]),
                                  self.rng.standard_normal((1, 3)))[0]

    def measure_frame(self, s_c_true: np.ndarray, smear_var: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Eq. (7) plus the white noise of eq. (9) for each row of ``s_c_true`` (n x 3):
        ``(I + Y + Xi)(s_c + b) + u``, ``u`` the ``normals`` (n x 3) times the noise sigma; a smear adds
        ``smear_var`` (n) to the noise variance (:func:`sains.indexing.star_smear_variances`)."""
        sigma = self._noise_sigma()
        sig = np.where(smear_var > 0.0, np.sqrt(sigma * sigma + smear_var), sigma)
        return mat3_rows(self._m, np.asarray(s_c_true) + self.err.bias) + normals * sig[:, None]

    def _noise_sigma(self) -> float:
        return self.param("noise_sigma_rad") if self.param("noise_enabled") else 0.0

    def _measurements(self, hips, s_m: np.ndarray, c_cm: np.ndarray, smear: np.ndarray, sig: float,
                      per_star: bool, alm_normals, noise_normals) -> np.ndarray:
        """The frame's measured directions (n x 3, case frame) of the stars ``s_m`` (n x 3, planet-fixed):
        :meth:`_almanac_errors`, the turn into the case frame by ``c_cm``, then :meth:`measure_frame`;
        compiled when the kernels are (sains/native/camera.c, the same bits)."""
        kernel = native.STAR_MEASURE
        if kernel is None:
            s_true = self._almanac_errors(hips, s_m, sig, per_star, alm_normals)
            return self.measure_frame(mat3_rows(c_cm, s_true), smear, noise_normals)
        if sig != 0.0 and per_star:
            alm_normals = self._kept_normals(hips)
        n = len(s_m)
        prm = np.concatenate((np.ravel(c_cm), self.err.bias, np.ravel(self._m), (sig, self._noise_sigma())))
        s_m = np.ascontiguousarray(s_m, dtype=float)
        smear = np.ascontiguousarray(smear, dtype=float)
        out = np.empty((n, 3))
        alm = noise_normals if alm_normals is None else alm_normals
        kernel(n, s_m.ctypes.data, alm.ctypes.data, alm.strides[0] // 8, noise_normals.ctypes.data,
               noise_normals.strides[0] // 8, smear.ctypes.data, prm.ctypes.data, out.ctypes.data)
        return out

    def take_frame(self, frame_time_s: float) -> None:
        lat, lon, h = self.value("lat_true_rad"), self.value("lon_true_rad"), self.value("h_true_m")
        q = np.asarray(self.inp("q_lc_true"), dtype=float)
        if not (all(map(math.isfinite, q.tolist())) and math.isfinite(lat) and math.isfinite(lon)
                and math.isfinite(h)):
            raise SainsInputError(f"{self.instance_name} input", "NaN", "true position and attitude must be finite")
        c_lc = quat_to_mat(q / np.linalg.norm(q))
        t_tdb = self.epoch_tdb_s + frame_time_s
        c_lm = mat_lm(lat, lon)
        c_cm = c_lc.T @ c_lm
        hip, _, s_m = self._select(t_tdb, lat, lon, h, c_lm, c_cm)
        n = min(len(hip), self.param("max_stars"))
        slots_hip = self.out("star_hip")
        slots_s = self.out("s_c")
        slots_v = self.out("star_valid")
        slots_hip[:] = 0
        slots_s[:] = 0.0
        slots_v[:] = 0
        exposure = self.param("exposure_s")
        smear = np.zeros(n)
        if exposure > 0.0 and n:
            w = np.asarray(self.inp("omega_ic_c_radps"), dtype=float)
            smear = star_smear_variances(exposure, w, s_m[:n] @ c_cm.T)
            if math.sqrt(12.0 * float(smear.max())) > self.param("blur_limit_rad"):
                self.out("n_frames_blurred")[0] += 1
                n = 0
        if n:
            sig, per_star = self.param("almanac_error_sigma_rad"), self.param("almanac_error_per_star")
            # the draws in the order of one star at a time: its almanac error (when drawn), then its noise
            alm = sig != 0.0 and not per_star
            z = self.rng.standard_normal((n, 5 if alm else 3))
            slots_s[:n] = self._measurements(hip[:n], s_m[:n], c_cm, smear[:n], sig, per_star,
                                             z[:, :2] if alm else None, z[:, 2:] if alm else z)
            slots_hip[:n] = hip[:n]
            slots_v[:n] = 1
        tag = frame_time_s + self.param("time_tag_bias_s")
        if self.fault_set:
            tag += self.fault_set.apply_star_frame(frame_time_s, slots_hip, slots_s, slots_v, self._fault_hips)
            n = int(np.count_nonzero(slots_v))
        self.out("n_stars")[0] = n
        self.out("frame_count")[0] += 1
        jitter = self.param("time_tag_jitter_s")
        if jitter > 0.0:
            tag += jitter * float(self.time_rng.standard_normal())
        self.out("frame_time_s")[0] = tag

    def step(self, t_s: float, dt_s: float) -> None:
        t1 = t_s + dt_s
        interval = self.param("frame_interval_s")
        if samples_until(t1, 1.0 / interval, self.t0_s) >= self.next_k:
            self.take_frame(t1)
            self.next_k = samples_until(t1, 1.0 / interval, self.t0_s) + 1

    def _internal_state(self) -> dict:
        return {"rng": rng_state(self.rng), "time_rng": rng_state(self.time_rng), "t0_s": self.t0_s,
                "next_k": self.next_k, "err": self.err.as_vector(), "faults": self.fault_set.get_state()}

    def _restore_internal_state(self, st: dict) -> None:
        self.rng = rng_from_state(st["rng"])
        self.time_rng = rng_from_state(st["time_rng"])
        self.t0_s, self.next_k = st["t0_s"], st["next_k"]
        e = np.asarray(st["err"])
        self.err = TriadErrors(e[:3], e[3:6], e[6:])
        self._m = self.err.matrix()
        if "faults" in st:
            self.fault_set.set_state(st["faults"])
