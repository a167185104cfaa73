"""Explicit unit conversions for instrument specifications.

Instrument tables (the paper's Tables 1 and 2) are written in the units the
manufacturers use.  These functions turn them into SI; each one is tested.
"""

from __future__ import annotations

import math

from .constants import ARCSEC, DEG, G0_MPS2, HOUR_S

__all__ = [
    "mg_to_mps2", "ug_to_mps2", "deg_per_h_to_radps", "ppm_to_ratio", "arcsec_to_rad",
    "ug_per_rthz_to_mps2_per_rthz", "deg_per_rth_to_rad_per_rts", "rad_to_arcsec",
    "mps2_to_ug", "radps_to_deg_per_h",
]


def mg_to_mps2(x_mg: float) -> float:
    """Milli-g to m/s^2, with g = 9.80665 m/s^2 (standard gravity)."""
    return x_mg * 1e-3 * G0_MPS2


def ug_to_mps2(x_ug: float) -> float:
    """Micro-g to m/s^2."""
    return x_ug * 1e-6 * G0_MPS2


def mps2_to_ug(x_mps2: float) -> float:
    """m/s^2 to micro-g."""
    return x_mps2 / (1e-6 * G0_MPS2)


def deg_per_h_to_radps(x_deg_per_h: float) -> float:
    """Degrees per hour to rad/s."""
    return x_deg_per_h * DEG / HOUR_S


def radps_to_deg_per_h(x_radps: float) -> float:
    """rad/s to degrees per hour."""
    return x_radps / DEG * HOUR_S


def ppm_to_ratio(x_ppm: float) -> float:
    """Parts per million to a dimensionless ratio."""
    return x_ppm * 1e-6


def arcsec_to_rad(x_arcsec: float) -> float:
    """Arcseconds to radians."""
    return x_arcsec * ARCSEC


def rad_to_arcsec(x_rad: float) -> float:
    """Radians to arcseconds."""
    return x_rad / ARCSEC


def ug_per_rthz_to_mps2_per_rthz(x: float) -> float:
    """Accelerometer noise density ug/sqrt(Hz) to (m/s^2)/sqrt(Hz).

    Numerically this is also the velocity random walk in m/s/sqrt(s).
    """
    return x * 1e-6 * G0_MPS2


def deg_per_rth_to_rad_per_rts(x: float) -> float:
    """Gyro angle random walk deg/sqrt(h) to rad/sqrt(s) (= rad/s/sqrt(Hz))."""
    return x * DEG / math.sqrt(HOUR_S)
