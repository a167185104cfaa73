"""Filter health: runs of gate rejections, recovery by covariance inflation, and why a filter is lost.

A filter whose error has outgrown its covariance (a stuck gyro turned the
attitude by 150" against a 1" sigma; a clipped accelerometer drove the height
20 km off against 4 m) rejects every measurement of the sensor that sees the
error, and the chi-square gate that protects it against outliers keeps it lost
for good.  :class:`HealthMonitor` counts, per sensor, the rejected updates
since the last accepted one.  When a run reaches the sensor's threshold (the
EKF block's ``recovery_*_rejections`` ports), it inflates the covariance of the
states that sensor observes directly until they cover the innovation:

    sigma_i' = max(sigma_i, INFLATION_FACTOR * |innovation|),   P' = P + diag(sigma_i'^2 - sigma_i^2)

The added variance is independent of every other state (``P`` stays positive
semi-definite).  Scaling instead (``P' = D P D``, every correlation kept) made
the filter unstable: the old height-velocity correlation, scaled by an
inflated velocity sigma, turned each altimeter update into a velocity kick four
times the last (measured: a 10 s accelerometer saturation at 2 m/s2 on Mars
diverged to 1e8 m in 50 s).  The affected states are the attitude for the
stars (an innovation of a unit vector is an angle), the height for the
altimeter and the velocity for the odometer (its innovation is the velocity
itself at rest, the speed error when moving).  A recovery that is followed by
another full run of rejections, with no accepted update in between, has
failed; after ``recovery_attempts`` failures in a row the sensor is *lost* and
the filter is no longer healthy (``filter_ok = 0``, with the reason in
``health_code``; :func:`describe_health` spells it out).

Measurements that cannot be processed at all (NaN, an unknown star) are
counted as invalid by the filter and never enter a run.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["HealthMonitor", "SENSORS", "AFFECTED", "INFLATION_FACTOR", "describe_health", "HEALTH_BITS"]

#: the sensors whose rejection runs are watched, in the order of the health-code bits
SENSORS = ("star", "alt", "odometer")
#: error-state indices each sensor observes directly (see sains.ekf.IDX): attitude, height, velocity
AFFECTED = {"star": np.arange(6, 9), "alt": np.array([2]), "odometer": np.arange(3, 6)}
#: the inflated sigma covers this many times the innovation of the run's last rejected update, so
#: that the next update (whose error kept growing while it was rejected) passes the gate; a design
#: value: 2 keeps the next NIS below ~1/4 of the 3-dof gate of 21 (P = 0.9999)
INFLATION_FACTOR = 2.0
#: health_code bits: 1 the covariance or state is not finite (or a variance negative); then one bit
#: per lost sensor
HEALTH_BITS = {1: "covariance or state not finite, or a negative variance",
               2: "lost on the stars (a run of rejected stars that recovery did not end, or recovery off)",
               4: "lost on the altimeter (a run of rejected heights that recovery did not end, or recovery off)",
               8: "lost on the odometer (a run of rejected speed / zero-velocity updates that recovery did not "
                  "end, or recovery off)"}


def describe_health(code: int) -> str:
    """One phrase per set bit of an EKF's ``health_code``."""
    parts = [text for bit, text in HEALTH_BITS.items() if int(code) & bit]
    return "; ".join(parts) if parts else "healthy"


class HealthMonitor:
    """Rejection runs and recoveries of one filter (plain state, for checkpoints)."""

    def __init__(self, thresholds: dict[str, int], enabled: bool, attempts: int):
        self.threshold = {s: int(thresholds[s]) for s in SENSORS}
        self.enabled = bool(enabled)
        self.attempts = int(attempts)
        self.run = {s: 0 for s in SENSORS}  # rejected updates since the last accepted one
        self.recoveries = {s: 0 for s in SENSORS}
        self.failed = {s: 0 for s in SENSORS}  # recoveries in a row with no accepted update since
        self.pending = {s: False for s in SENSORS}  # a recovery awaits its first accepted update
        self.lost = {s: False for s in SENSORS}
        self.since = {s: 0.0 for s in SENSORS}  # filter time of the first rejection of the current run

    def observe(self, filt, sensor: str, accepted: int, rejected: int, innovation: float) -> bool:
        """Record one sensor's updates (``innovation``: the magnitude of the last rejected one, in
        the affected states' unit).  Returns True when a recovery was made."""
        if accepted:
            self.run[sensor] = 0
            self.pending[sensor] = False
            self.failed[sensor] = 0
            self.lost[sensor] = False
            return False
        if not rejected:
            return False
        if self.run[sensor] == 0:
            self.since[sensor] = float(filt.t_nav_s)
        self.run[sensor] += rejected
        if self.run[sensor] < self.threshold[sensor]:
            return False
        self.run[sensor] = 0
        if self.pending[sensor]:
            self.failed[sensor] += 1
        if not self.enabled or self.failed[sensor] >= self.attempts:
            self.lost[sensor] = True
            if not self.enabled:
                return False
        recover(filt, sensor, INFLATION_FACTOR * innovation, max(float(filt.t_nav_s) - self.since[sensor], 1.0))
        self.recoveries[sensor] += 1
        self.pending[sensor] = True
        return True

    def code(self, filt, healthy: bool | None = None) -> int:
        """The health code: 0 when healthy (see :data:`HEALTH_BITS`); ``healthy``: ``filt.healthy()`` when
        the caller has it."""
        c = 0 if (filt.healthy() if healthy is None else healthy) else 1
        for k, s in enumerate(SENSORS):
            if self.lost[s]:
                c |= 2 << k
        return c

    def get_state(self) -> dict:
        return {"run": dict(self.run), "recoveries": dict(self.recoveries), "failed": dict(self.failed),
                "pending": dict(self.pending), "lost": dict(self.lost), "since": dict(self.since)}

    def set_state(self, st: dict) -> None:
        for key in ("run", "recoveries", "failed", "pending", "lost", "since"):
            setattr(self, key, dict(st[key]))


def recover(filt, sensor: str, sigma: float, run_s: float) -> None:
    """Inflate the states ``sensor`` observes to ``sigma``, and the states their error drove during
    the ``run_s`` seconds of rejections (kinematics: a velocity error ``dv`` moves the position by
    ``dv T``; a height error ``dh`` that grew over ``T`` needs a vertical velocity error ``dh / T``; a
    tilt ``da`` mis-resolves gravity into ``g da T`` of velocity and ``g da T^2 / 2`` of position).
    Without the position, an altimeter update after a velocity recovery read the height error that
    built up before the recovery as a velocity error of that size per second, and the filter
    diverged (measured: 4 of 20 runs of a 10 s accelerometer saturation on Mars)."""
    if not (math.isfinite(sigma) and sigma > 0.0):
        return
    r = filt.body.a_m + filt.nav.h_m
    horizontal = np.array([1.0 / r, 1.0 / (r * max(math.cos(filt.nav.lat_rad), 1e-6))])  # m -> rad
    if sensor == "odometer":
        inflate(filt, AFFECTED["odometer"], sigma)
        pos = sigma * run_s
    elif sensor == "alt":
        inflate(filt, AFFECTED["alt"], sigma)
        inflate(filt, np.array([5]), sigma / run_s)
        return
    else:  # stars: the attitude, and what a tilt did through gravity
        g = filt.body.gm_m3ps2 / r ** 2
        inflate(filt, AFFECTED["star"], sigma)
        inflate(filt, AFFECTED["odometer"], g * sigma * run_s)
        pos = 0.5 * g * sigma * run_s ** 2
    for k, scale in enumerate(horizontal):
        inflate(filt, np.array([k]), pos * scale)
    inflate(filt, np.array([2]), pos)


def inflate(filt, idx: np.ndarray, sigma_min: float) -> None:
    """Raise the sigma of the states ``idx`` to at least ``sigma_min`` by adding variance on the
    diagonal, ``P' = P + diag(max(0, sigma_min^2 - P_ii))`` (positive semi-definite; the added
    uncertainty is independent of every other state)."""
    if not (math.isfinite(sigma_min) and sigma_min > 0.0):
        return
    P = filt.P.copy()
    var = np.diag(P)[idx]
    P[idx, idx] = np.maximum(var, sigma_min ** 2)
    filt.P = P
    filt.p_version += 1
