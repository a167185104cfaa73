"""Explicit unit conversions for instrument specifications.

Instrument tables (the paper's Tables 1 and 2) are written in the units the
manufacturers use.  These functions turn them into SI; each one is tested.
"""

from __future__ import annotations

import math

from dataclasses import dataclass

from .constants import ARCSEC, DEG, G0_MPS2, HOUR_S

__all__ = [
    "mg_to_mps2", "ug_to_mps2", "deg_per_h_to_radps", "ppm_to_ratio", "arcsec_to_rad",
    "ug_per_rthz_to_mps2_per_rthz", "deg_per_rth_to_radps_per_rthz", "rad_to_arcsec",
    "mps2_to_ug", "radps_to_deg_per_h", "USER_UNITS", "SI_SUFFIX", "UserUnit", "user_key", "si_name",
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


def deg_per_rth_to_radps_per_rthz(x: float) -> float:
    """Gyro angle random walk deg/sqrt(h) to rad/sqrt(s) (= rad/s/sqrt(Hz))."""
    return x * DEG / math.sqrt(HOUR_S)


def mgal_to_mps2(x_mgal: float) -> float:
    """Milligal to m/s^2 (1 Gal = 1 cm/s^2)."""
    return x_mgal * 1e-5


def deg_to_rad(x_deg: float) -> float:
    """Degrees to radians."""
    return x_deg * DEG


# -- the user units of scenario files ----------------------------------------------------------
#: The name suffix of each SI unit used by block ports (the naming rule of ``sains/__init__.py``).
SI_SUFFIX = {
    "m": "_m", "s": "_s", "Hz": "_hz", "rad": "_rad", "rad/s": "_radps", "m/s": "_mps", "m/s2": "_mps2",
    "m/(s2.Hz(1/2))": "_mps2_per_rthz", "rad/(s.Hz(1/2))": "_radps_per_rthz", "1": "", "1/s": "_per_s",
}


@dataclass(frozen=True)
class UserUnit:
    """A unit a user writes in a scenario file, and how it becomes SI."""

    suffix: str  # name suffix of the scenario key
    si_units: tuple[str, ...]  # SI units (of ports) it converts to
    to_si: object  # the conversion function above


#: The one table of user units: a port with ``user_unit = key`` appears in scenario files as
#: ``<port name without its SI suffix><suffix>`` in the user unit.
USER_UNITS = {
    "mg": UserUnit("_mg", ("m/s2",), mg_to_mps2),
    "ug/rtHz": UserUnit("_ug_per_rthz", ("m/(s2.Hz(1/2))",), ug_per_rthz_to_mps2_per_rthz),
    "deg/h": UserUnit("_deg_per_h", ("rad/s",), deg_per_h_to_radps),
    "deg/rth": UserUnit("_deg_per_rth", ("rad/(s.Hz(1/2))",), deg_per_rth_to_radps_per_rthz),
    "deg/s": UserUnit("_deg_s", ("rad/s",), deg_to_rad),
    "deg": UserUnit("_deg", ("rad",), deg_to_rad),
    "arcsec": UserUnit("_arcsec", ("rad", "1"), arcsec_to_rad),
    "ppm": UserUnit("_ppm", ("1",), ppm_to_ratio),
    "mGal": UserUnit("_mgal", ("m/s2",), mgal_to_mps2),
}


def si_name(name: str, unit: str) -> str:
    """A port name without its SI unit suffix (``accel_bias_sigma_mps2`` -> ``accel_bias_sigma``)."""
    suf = SI_SUFFIX.get(unit, "")
    if suf and not name.endswith(suf):
        raise ValueError(f"port {name}: unit {unit} needs the name suffix {suf}")
    return name[: len(name) - len(suf)] if suf else name


def user_key(name: str, unit: str, user_unit: str) -> str:
    """The scenario-file key of a port: its name with the user unit's suffix."""
    if not user_unit:
        return name
    uu = USER_UNITS[user_unit]
    if unit not in uu.si_units:
        raise ValueError(f"port {name}: user unit {user_unit} converts to {uu.si_units}, not {unit}")
    return si_name(name, unit) + uu.suffix
