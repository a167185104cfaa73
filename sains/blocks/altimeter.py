"""Altimeter: the paper's equation (10), ``y_h = h + u_h``.

A barometric altimeter on Mars; on the airless Moon the same measurement
stands for any height source (laser ranging to a known surface, a terrain
model).  Samples at ``rate_hz`` with white noise ``sigma_m``; each sample is
lost with probability ``dropout_probability`` (then ``h_valid`` is False but
the sample still counts, as a real sensor's status word would).
"""

from __future__ import annotations

import math


from ..block import Block
from ..errors import SainsInputError
from ..faults import faults_port
from .common import boolean, integer, real, seed_port
from .periodic import PeriodicSensor

__all__ = ["Altimeter"]


class Altimeter(PeriodicSensor, Block):
    NAME = "altimeter"
    DESCRIPTION = "Altimeter y_h = h + u_h (SAINS eq. 10) with dropouts"
    fault_channel = "altimeter"
    PORTS = (
        real("sigma_m", "parameter", 1.0, "m", "white-noise 1-sigma", min=0.0, max=1e4, variability="tunable"),
        real("bias_m", "parameter", 0.0, "m", "constant bias (not estimated by the filter)", min=-1e4, max=1e4),
        real("rate_hz", "parameter", 1.0, "Hz", "sample rate", min=1e-3, max=1e3),
        real("dropout_probability", "parameter", 0.0, "1", "probability that a sample is lost", min=0.0, max=1.0,
             variability="tunable"),
        boolean("noise_enabled", "parameter", True, "add the white noise", variability="tunable"),
        seed_port("seed of the altimeter's random generator"),
        faults_port(),
        real("h_true_m", "input", 0.0, "m", "true height above the ellipsoid"),
        real("h_meas_m", "output", 0.0, "m", "measured height of the last sample", depends_on=("h_true_m",)),
        boolean("h_valid", "output", False, "the last sample is valid", depends_on=()),
        integer("h_count", "output", 0, "samples taken so far", depends_on=()),
        real("h_time_s", "output", 0.0, "s", "simulation time of the last sample", depends_on=()),
    )

    def sample(self, t1: float) -> None:
        h = self.value("h_true_m")
        if not math.isfinite(h):
            raise SainsInputError(f"{self.instance_name}.h_true_m", h, "must be finite")
        noise = self.rng.standard_normal() * self.param("sigma_m")
        lost = self.rng.random() < self.param("dropout_probability")
        self.out("h_meas_m")[0] = h + self.param("bias_m") + (noise if self.param("noise_enabled") else 0.0)
        self.out("h_valid")[0] = 0 if lost else 1
        self.out("h_count")[0] += 1
        self.out("h_time_s")[0] = t1
        if self.fault_set:
            self._apply_faults(t1, "h_meas_m", "h_valid", "h_time_s")
