"""Strapdown IMU: the paper's equations (1)-(6) with Tables 1 and 2.

True specific force and inertial rate (case frame) come in; like a real IMU,
the block outputs the measured velocity and angle increments accumulated over
each communication step.  Internally the triads are sampled at
``sample_rate_hz`` (default 100 Hz); each sample is

    a_m = (I + Y_a + Xi_a)(a + b_a + eps_a),   eps_a ~ N(0, V_a / dt_sample)

(eqs. 1 and 4, the paper's "intensity covariance V/dt"), and the increments
are the sums of the samples times the sample interval.  The errors are drawn
once, at initialisation, from the block's own seeded generator, and published
beside the measurements as truth outputs.
"""

from __future__ import annotations

import math

import numpy as np

from .. import native
from ..block import Block, rng_from_state, rng_state
from ..errors import SainsInputError
from ..faults import FaultSet, faults_port
from ..geodesy import mat3_rows
from ..instruments import IMU_GRADES, TriadErrors
from .common import (SUB_MAX, boolean, checked_sub_count, integer, real, seed_port, sub_interval_bounds,
                     triad_truth_ports)
from .periodic import samples_until

#: no normals (a step without a sample draws none)
_NO_DRAWS = np.zeros((0, 3))

__all__ = ["Imu"]

_MIMU = IMU_GRADES["mimu"]

#: The IMU's error specification (defaults: the MIMU, Table 1).  The filter's model of the
#: IMU mirrors these ports (:func:`sains.blocks.common.mirror_ports`), so they are declared once.
ERROR_PORTS = (
    real("accel_bias_sigma_mps2", "parameter", _MIMU.accel_bias_sigma_mps2, "m/s2", "accelerometer bias 1-sigma",
         min=0.0, max=1.0, user_unit="mg"),
    real("accel_scale_sigma", "parameter", _MIMU.accel_scale_sigma, "1", "accelerometer scale-factor 1-sigma",
         min=0.0, max=0.1, user_unit="ppm"),
    real("accel_nonorth_sigma_rad", "parameter", _MIMU.accel_nonorth_sigma_rad, "rad",
         "accelerometer non-orthogonality 1-sigma", min=0.0, max=0.1, user_unit="arcsec"),
    real("accel_noise_mps2_per_rthz", "parameter", _MIMU.accel_noise_mps2_per_rthz, "m/(s2.Hz(1/2))",
         "accelerometer white-noise root PSD (velocity random walk)", min=0.0, max=1.0, user_unit="ug/rtHz",
         variability="tunable"),
    real("gyro_bias_sigma_radps", "parameter", _MIMU.gyro_bias_sigma_radps, "rad/s", "gyro bias 1-sigma",
         min=0.0, max=0.1, user_unit="deg/h"),
    real("gyro_scale_sigma", "parameter", _MIMU.gyro_scale_sigma, "1", "gyro scale-factor 1-sigma",
         min=0.0, max=0.1, user_unit="ppm"),
    real("gyro_nonorth_sigma_rad", "parameter", _MIMU.gyro_nonorth_sigma_rad, "rad", "gyro non-orthogonality 1-sigma",
         min=0.0, max=0.1, user_unit="arcsec"),
    real("gyro_noise_radps_per_rthz", "parameter", _MIMU.gyro_noise_radps_per_rthz, "rad/(s.Hz(1/2))",
         "gyro white-noise root PSD (angle random walk)", min=0.0, max=0.1, user_unit="deg/rth", variability="tunable"),
)


class Imu(Block):
    NAME = "imu"
    DESCRIPTION = "Strapdown IMU with bias, scale-factor, non-orthogonality and white-noise errors (SAINS eqs. 1-6)"
    PORTS = (
        *ERROR_PORTS,
        real("sample_rate_hz", "parameter", 100.0, "Hz", "internal sampling rate of the triads",
             min=1.0, max=10000.0),
        boolean("errors_enabled", "parameter", True, "draw the systematic errors (bias, scale, non-orthogonality)"),
        boolean("noise_enabled", "parameter", True, "add white noise to every sample", variability="tunable"),
        seed_port("seed of the IMU's random generator"),
        faults_port(),
        real("f_ic_c_mps2", "input", 0.0, "m/s2", "true specific force, case frame", shape=(3,)),
        real("omega_ic_c_radps", "input", 0.0, "rad/s", "true inertial angular rate, case frame", shape=(3,)),
        real("f_sub_ic_c_mps2", "input", 0.0, "m/s2", "true specific force over each sub-interval of the step, "
             "case frame", shape=(SUB_MAX, 3)),
        real("omega_sub_ic_c_radps", "input", 0.0, "rad/s", "true inertial angular rate over each sub-interval "
             "of the step, case frame", shape=(SUB_MAX, 3)),
        integer("sub_count", "input", 0, "sub-intervals of the step in the *_sub_* inputs (0: not connected; "
                "f_ic_c_mps2 and omega_ic_c_radps hold over the whole step)"),
        real("dv_c_mps", "output", 0.0, "m/s", "measured velocity increment over the last step, case frame",
             shape=(3,), depends_on=("f_ic_c_mps2", "f_sub_ic_c_mps2", "sub_count")),
        real("dtheta_c_rad", "output", 0.0, "rad", "measured angle increment over the last step, case frame",
             shape=(3,), depends_on=("omega_ic_c_radps", "omega_sub_ic_c_radps", "sub_count")),
        real("dt_imu_s", "output", 0.0, "s", "interval covered by the increments (samples / rate)", depends_on=()),
        integer("imu_sample_count", "output", 0, "number of samples in the last increments", depends_on=()),
        real("dv_sub_c_mps", "output", 0.0, "m/s", "measured velocity increment over each sub-interval of the "
             "last step, case frame (their sum is dv_c_mps)", shape=(SUB_MAX, 3),
             depends_on=("f_ic_c_mps2", "f_sub_ic_c_mps2", "sub_count")),
        real("dtheta_sub_c_rad", "output", 0.0, "rad", "measured angle increment over each sub-interval of the "
             "last step, case frame", shape=(SUB_MAX, 3),
             depends_on=("omega_ic_c_radps", "omega_sub_ic_c_radps", "sub_count")),
        real("dt_sub_s", "output", 0.0, "s", "interval covered by each sub-interval's increments",
             shape=(SUB_MAX,), depends_on=()),
        integer("imu_sub_count", "output", 0, "sub-intervals in the *_sub_* outputs", depends_on=("sub_count",)),
        *triad_truth_ports("accel", "accelerometer", "m/s2", "_mps2"),
        *triad_truth_ports("gyro", "gyro", "rad/s", "_radps"),
    )

    def spec(self) -> dict:
        """The error specification in use (SI): the values of :data:`ERROR_PORTS`."""
        return {p.name: self.param(p.name) for p in ERROR_PORTS}

    def setup(self) -> None:
        sp = self.spec()
        rng = np.random.Generator(np.random.PCG64(self.param("seed")))
        if self._errors_on():
            self.acc_err = TriadErrors.draw(rng, sp["accel_bias_sigma_mps2"], sp["accel_scale_sigma"],
                                            sp["accel_nonorth_sigma_rad"])
            self.gyr_err = TriadErrors.draw(rng, sp["gyro_bias_sigma_radps"], sp["gyro_scale_sigma"],
                                            sp["gyro_nonorth_sigma_rad"])
        else:
            self.acc_err, self.gyr_err = TriadErrors.zero(), TriadErrors.zero()
        self.rng = rng
        self.rate = self.param("sample_rate_hz")
        self._set_noise()
        self._m_acc = self.acc_err.matrix()
        self._m_gyr = self.gyr_err.matrix()
        self.samples_done = samples_until(self.time_s, self.rate)
        self.fault_set = FaultSet.for_block(self)
        self._dv_sub, self._dth_sub = self.out("dv_sub_c_mps"), self.out("dtheta_sub_c_rad")
        self._dt_sub = self.out("dt_sub_s")
        # the compiled increments' buffers (sains/native/imu.c): the samples per sub-interval, the totals
        self._counts = np.zeros(len(self._dt_sub), dtype=np.int64)
        self._totals = np.zeros(6)
        # their addresses and those of the outputs it writes (the stores are never reallocated)
        self._addresses = tuple(a.ctypes.data for a in (self._counts, self._dv_sub, self._dth_sub, self._dt_sub,
                                                        self._totals))
        self._imu_prm = None
        for pre, err, suf in (("accel", self.acc_err, "_mps2"), ("gyro", self.gyr_err, "_radps")):
            self.out(f"{pre}_bias_true{suf}")[:] = err.bias
            self.out(f"{pre}_scale_true")[:] = err.scale
            self.out(f"{pre}_nonorth_true_rad")[:] = err.nonorth

    def step(self, t_s: float, dt_s: float) -> None:
        n_sub = checked_sub_count(self.instance_name, "sub_count", self.v["sub_count"][0])
        if n_sub == 0:  # the sub-interval arrays are not connected: the step is one interval
            n_sub, f_sub, w_sub = 1, self.v["f_ic_c_mps2"][None], self.v["omega_ic_c_radps"][None]
        else:
            f_sub, w_sub = self.v["f_sub_ic_c_mps2"][:n_sub], self.v["omega_sub_ic_c_radps"][:n_sub]
        if not math.isfinite(float(f_sub.sum()) + float(w_sub.sum())):
            raise SainsInputError(f"{self.instance_name} input", "NaN", "true specific force and rate must be finite")
        dv, dth, dt = self._dv_sub, self._dth_sub, self._dt_sub
        bounds = sub_interval_bounds(t_s, dt_s, n_sub)  # the vehicle's sub-intervals
        ts = 1.0 / self.rate
        noise_a = self.acc_noise * math.sqrt(self.rate) * ts
        noise_g = self.gyr_noise * math.sqrt(self.rate) * ts
        ends = [samples_until(t, self.rate) for t in bounds[1:]]
        if native.IMU_INCREMENTS is not None and not self.fault_set:
            self._increments_compiled(ends, f_sub, w_sub, ts, noise_a, noise_g)
            return
        counts = np.diff([self.samples_done] + ends)  # samples in each sub-interval
        self.samples_done = ends[-1]
        live = np.flatnonzero(counts > 0)
        dv[:] = 0.0  # the unused slots and the sub-intervals without a sample stay zero
        dth[:] = 0.0
        dt[:] = 0.0
        if len(live):
            # sum over each sub-interval's n samples of (a + b + eps) * ts, then the misalignment/scale matrix
            sums = self._noise_sums(counts[live])
            span = counts[live] * ts
            dv[live] = mat3_rows(self._m_acc, (f_sub[live] + self.acc_err.bias) * span[:, None] + sums[:, 0] * noise_a)
            dth[live] = mat3_rows(self._m_gyr, (w_sub[live] + self.gyr_err.bias) * span[:, None] + sums[:, 1] * noise_g)
            dt[live] = span
        total = int(counts[live].sum())
        if self.fault_set:
            for j in live.tolist():
                if not self._apply_faults(bounds[j + 1], float(dt[j]), dv[j], dth[j]):
                    dv[j] = 0.0  # the triads share one interval: either one lost loses the IMU's output
                    dth[j] = 0.0
                    dt[j] = 0.0
                    total -= int(counts[j])
        self._write_step(n_sub, dv[0] if n_sub == 1 else dv[:n_sub].sum(axis=0),
                         dth[0] if n_sub == 1 else dth[:n_sub].sum(axis=0), total, ts)

    def _write_step(self, n_sub: int, dv, dth, total: int, ts: float) -> None:
        """The step's outputs: its sub-interval count, its increments (the sums over the sub-intervals)
        and the span and number of its samples."""
        self.out("imu_sub_count")[0] = n_sub
        self.out("dv_c_mps")[:] = dv
        self.out("dtheta_c_rad")[:] = dth
        self.out("dt_imu_s")[0] = total * ts
        self.out("imu_sample_count")[0] = total

    def _increments_compiled(self, ends: list, f_sub: np.ndarray, w_sub: np.ndarray, ts: float, noise_a: float,
                             noise_g: float) -> None:
        """The rest of :meth:`step` without faults, its arithmetic in C (sains/native/imu.c: the same
        draws and bits)."""
        n_sub = len(ends)
        prev = self.samples_done
        each = []
        for e in ends:
            each.append(e - prev)
            prev = e
        self._counts[:n_sub] = each
        self.samples_done = ends[-1]
        total = sum(c for c in each if c > 0)  # the sub-intervals with samples
        z = self.rng.standard_normal((2 * total, 3)) if total > 0 else _NO_DRAWS
        if self._imu_prm is None:  # the constant errors, packed for the kernel (after setup or a restore)
            self._imu_prm = np.concatenate([self.acc_err.bias, self.gyr_err.bias, np.ravel(self._m_acc),
                                            np.ravel(self._m_gyr)]).astype(float)
            self._imu_prm_at = self._imu_prm.ctypes.data
        f_sub = np.ascontiguousarray(f_sub, dtype=float)
        w_sub = np.ascontiguousarray(w_sub, dtype=float)
        tot = self._totals
        at = self._addresses
        native.IMU_INCREMENTS(n_sub, len(self._dt_sub), at[0], z.ctypes.data, f_sub.ctypes.data, w_sub.ctypes.data,
                              self._imu_prm_at, ts, noise_a, noise_g, at[1], at[2], at[3], at[4])
        self._write_step(n_sub, tot[:3], tot[3:], total, ts)

    def _noise_sums(self, counts: np.ndarray) -> np.ndarray:
        """The sums of the unit normals of each sub-interval's samples (len(counts) x 2 x 3: accelerometer,
        gyro), drawn at once in the order of one sub-interval at a time, accelerometer then gyro: the
        numbers and sums of drawing them one sub-interval after the other."""
        z = self.rng.standard_normal((2 * int(counts.sum()), 3))
        n = int(counts[0])
        if (counts == n).all():
            return z.reshape(len(counts), 2, n, 3).sum(axis=2)
        out = np.empty((len(counts), 2, 3))
        k = 0
        for j, n in enumerate(counts.tolist()):
            out[j, 0] = z[k:k + n].sum(axis=0)
            out[j, 1] = z[k + n:k + 2 * n].sum(axis=0)
            k += 2 * n
        return out

    def _apply_faults(self, t1: float, interval_s: float, dv: np.ndarray, dth: np.ndarray) -> bool:
        """The scheduled faults (:mod:`sains.faults`), on the rates of one interval's increments, in place;
        False when the IMU's output is lost over the interval."""
        outage = False
        for channel, inc in (("accelerometer", dv), ("gyro", dth)):
            rate, lost = self.fault_set.apply_values(t1, channel, inc / interval_s)
            inc[:] = rate * interval_s
            outage = outage or lost
        return not outage

    def _internal_state(self) -> dict:
        return {"rng": rng_state(self.rng), "samples_done": self.samples_done,
                "acc": self.acc_err.as_vector(), "gyr": self.gyr_err.as_vector(),
                "faults": self.fault_set.get_state()}

    def _restore_internal_state(self, st: dict) -> None:
        self.rng = rng_from_state(st["rng"])
        self.samples_done = st["samples_done"]
        a, g = np.asarray(st["acc"]), np.asarray(st["gyr"])
        self.acc_err = TriadErrors(a[:3], a[3:6], a[6:])
        self.gyr_err = TriadErrors(g[:3], g[3:6], g[6:])
        self._m_acc, self._m_gyr = self.acc_err.matrix(), self.gyr_err.matrix()
        self._imu_prm = None
        self.rate = self.param("sample_rate_hz")
        self._set_noise()
        if "faults" in st:
            self.fault_set.set_state(st["faults"])

    def retune(self) -> None:  # the noise switch and root PSDs are tunable: set mid-run, used from the next step
        self._set_noise()

    # -- hooks for variants (the perfect IMU) --------------------------------------------------
    def _errors_on(self) -> bool:
        return bool(self.param("errors_enabled"))

    def _noise_on(self) -> bool:
        return bool(self.param("noise_enabled"))

    def _set_noise(self) -> None:
        sp = self.spec()
        self.acc_noise = sp["accel_noise_mps2_per_rthz"] if self._noise_on() else 0.0
        self.gyr_noise = sp["gyro_noise_radps_per_rthz"] if self._noise_on() else 0.0
