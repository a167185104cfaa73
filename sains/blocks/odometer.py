"""Wheel odometer: scalar speed, the paper's equation (11).

``y_v = |v| + u_v`` at ``rate_hz``.  When the wheels do not turn (true speed
below ``still_threshold_mps``) the odometer also raises ``wheels_still``: the
filter then applies a zero-velocity update, the natural form of eq. (11) at
rest, where ``|v|`` has no derivative.
"""

from __future__ import annotations

import math

import numpy as np

from ..block import Block, rng_from_state, rng_state
from ..errors import SainsInputError
from ..faults import faults_port
from .common import boolean, integer, real, seed_port
from .periodic import PeriodicSensor

__all__ = ["Odometer"]


class Odometer(PeriodicSensor, Block):
    NAME = "odometer"
    DESCRIPTION = "Wheel odometer y_v = |v| + u_v (SAINS eq. 11) with a wheels-still flag and dropouts"
    fault_channel = "odometer"
    PORTS = (
        real("sigma_mps", "parameter", 0.01, "m/s", "white-noise 1-sigma of the speed", min=0.0, max=100.0,
             variability="tunable"),
        real("scale_sigma", "parameter", 0.0, "1", "wheel-radius scale-factor error 1-sigma (drawn once per run)",
             min=0.0, max=0.5, user_unit="ppm"),
        real("slip_sigma", "parameter", 0.0, "1", "wheel slip: each sample over-reads by |N(0, slip_sigma)| of "
             "the speed (the wheels turn more than the ground passes)", min=0.0, max=0.5),
        real("rate_hz", "parameter", 1.0, "Hz", "sample rate", min=1e-3, max=1e3),
        real("still_threshold_mps", "parameter", 1e-3, "m/s", "speed below which the wheels are still",
             min=0.0, max=10.0),
        real("dropout_probability", "parameter", 0.0, "1", "probability that a sample is lost", min=0.0, max=1.0,
             variability="tunable"),
        boolean("noise_enabled", "parameter", True, "add the white noise", variability="tunable"),
        seed_port("seed of the odometer's random generator"),
        faults_port(),
        real("v_true_l_mps", "input", 0.0, "m/s", "true ENU velocity", shape=(3,)),
        real("speed_mps", "output", 0.0, "m/s", "measured speed of the last sample", depends_on=("v_true_l_mps",)),
        boolean("speed_valid", "output", False, "the last sample is valid", depends_on=()),
        boolean("wheels_still", "output", False, "the wheels did not turn at the last sample",
                depends_on=("v_true_l_mps",)),
        integer("speed_count", "output", 0, "samples taken so far", depends_on=()),
        real("speed_time_s", "output", 0.0, "s", "simulation time of the last sample", depends_on=()),
    )

    def setup(self) -> None:
        super().setup()
        # the scale factor and the slips from their own stream: the noise draws stay the paper's
        self.slip_rng = np.random.Generator(np.random.PCG64([self.param("seed"), 5]))
        sig = self.param("scale_sigma")
        self.scale_error = float(sig * self.slip_rng.standard_normal()) if sig > 0.0 else 0.0

    def _internal_state(self) -> dict:
        st = super()._internal_state()
        st["slip_rng"] = rng_state(self.slip_rng)
        return st

    def _restore_internal_state(self, st: dict) -> None:
        super()._restore_internal_state(st)
        self.slip_rng = rng_from_state(st["slip_rng"])
        sig = self.param("scale_sigma")
        self.scale_error = float(sig * np.random.Generator(np.random.PCG64([self.param("seed"), 5])).standard_normal()) \
            if sig > 0.0 else 0.0

    def sample(self, t1: float) -> None:
        v = np.asarray(self.inp("v_true_l_mps"), dtype=float)
        if not all(map(math.isfinite, v.tolist())):
            raise SainsInputError(f"{self.instance_name}.v_true_l_mps", v.tolist(), "must be finite")
        speed = float(math.sqrt(v @ v))
        noise = self.rng.standard_normal() * self.param("sigma_mps")
        lost = self.rng.random() < self.param("dropout_probability")
        still = speed < self.param("still_threshold_mps")
        slip = self.param("slip_sigma")
        if slip > 0.0 or self.scale_error:
            speed *= 1.0 + self.scale_error + (abs(self.slip_rng.standard_normal()) * slip if slip > 0.0 else 0.0)
        self.out("speed_mps")[0] = speed + (noise if self.param("noise_enabled") else 0.0)
        self.out("speed_valid")[0] = 0 if lost else 1
        self.out("wheels_still")[0] = 1 if still else 0
        self.out("speed_count")[0] += 1
        self.out("speed_time_s")[0] = t1
        if self.fault_set:
            self._apply_faults(t1, "speed_mps", "speed_valid", "speed_time_s")
