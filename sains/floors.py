"""Position-error floors of a stationary SAINS: the errors it cannot tell from tilt.

A horizontal accelerometer bias ``b`` is indistinguishable from a tilt
``b/g``: both put a part of the specific force on the horizontal
accelerometers.  The star fix measures the case attitude relative to the
planet, so a tilt of the locally level frame is a position error of
``R b/g`` per horizontal axis, with ``R`` the radius of curvature of that
axis (``R_m + h`` north, ``R_p + h`` east; paper eq. 14), and ``sqrt(2)`` of
it horizontally.  The *generalised* floor adds the other tilt-like constants
of a stationary, zenith-pointing system: the accelerometer non-orthogonality
that couples g into the horizontal axes (``R nu``) and the star camera's
bias and non-orthogonality, which rotate the star field like a misalignment,

    tilt = sqrt((sigma_b/g)^2 + sigma_nu^2 + sigma_bs^2 + sigma_ns^2).

The functions take the resolved block parameters (``block name -> {port
name: SI value}``, as :func:`orchestrator.scenario.resolve` returns them):
the site and gravity field from the ``vehicle`` block, the sigmas from the
``imu`` and ``star_sensor`` blocks.  An instrument whose ``errors_enabled``
is false contributes no error term.
"""

from __future__ import annotations

import math

import numpy as np

from .bodies import Body, get_body
from .geodesy import radii_of_curvature
from .gravity import GravityModel
from .ins import specific_force_l_stationary

__all__ = ["IMU_SIGMA_PORTS", "STAR_SIGMA_PORTS", "site_gravity", "specific_force_at_site", "tilt_sigmas",
           "floor_from_tilts", "floors"]

#: the ports of the imu block that hold the tilt-like sigmas (term -> port name)
IMU_SIGMA_PORTS = {"accel_bias_mps2": "accel_bias_sigma_mps2", "accel_nonorth_rad": "accel_nonorth_sigma_rad"}
#: the ports of the star_sensor block that hold the tilt-like sigmas (term -> port name)
STAR_SIGMA_PORTS = {"star_bias_rad": "bias_sigma", "star_nonorth_rad": "nonorth_sigma_rad"}


def site_gravity(params: dict) -> GravityModel:
    """The truth gravity model of the vehicle block (its ``gravity_field``, ``gravity_degree``)."""
    veh = params["vehicle"]
    body = get_body(veh["body"], veh["pck"])
    key = body.default_gravity if veh["gravity_field"] == "default" else veh["gravity_field"]
    return GravityModel(body, key, veh["gravity_degree"])


def specific_force_at_site(body: Body, gravity, lat_rad: float, lon_rad: float, h_m: float) -> float:
    """Magnitude of the specific force holding a vehicle still at the site (m/s^2): gravity plus centrifugal."""
    g_l = gravity.gravitation_l(lat_rad, lon_rad, h_m)
    return float(np.linalg.norm(specific_force_l_stationary(body, g_l, lat_rad, h_m)))


def tilt_sigmas(params: dict) -> dict[str, float]:
    """The tilt-like sigmas of the IMU and star-sensor blocks; zero for an instrument with errors off."""
    out = {}
    for block, ports in (("imu", IMU_SIGMA_PORTS), ("star_sensor", STAR_SIGMA_PORTS)):
        p = params[block]
        on = bool(p["errors_enabled"])
        out.update({term: float(p[port]) if on else 0.0 for term, port in ports.items()})
    return out


def floor_from_tilts(body: Body, lat_rad: float, h_m: float, f_mps2: float, accel_bias_mps2: float,
                     accel_nonorth_rad: float = 0.0, star_bias_rad: float = 0.0,
                     star_nonorth_rad: float = 0.0) -> dict[str, float]:
    """The floor ``R sigma_b / f`` and the generalised floor per horizontal axis (m), and their RSS."""
    rm, rp = radii_of_curvature(body, lat_rad)
    radii = {"north": rm + h_m, "east": rp + h_m}
    tilt = accel_bias_mps2 / f_mps2
    tilt_gen = math.sqrt(tilt**2 + accel_nonorth_rad**2 + star_bias_rad**2 + star_nonorth_rad**2)
    out: dict[str, float] = {"specific_force_mps2": f_mps2}
    for axis, r in radii.items():
        out[f"{axis}_m"] = r * tilt
        out[f"generalised_{axis}_m"] = r * tilt_gen
    out["sigma_horizontal_m"] = math.hypot(out["north_m"], out["east_m"])
    out["generalised_sigma_horizontal_m"] = math.hypot(out["generalised_north_m"], out["generalised_east_m"])
    return out


def floors(params: dict, gravity: GravityModel | None = None) -> dict[str, float]:
    """The floors of the system described by the resolved block parameters ``params``.

    Returns ``specific_force_mps2``, ``north_m``, ``east_m``, ``sigma_horizontal_m`` (the bias
    floor) and ``generalised_north_m``, ``generalised_east_m``,
    ``generalised_sigma_horizontal_m``.  ``gravity`` defaults to :func:`site_gravity`.
    """
    veh = params["vehicle"]
    grav = site_gravity(params) if gravity is None else gravity
    body = grav.body
    lat, lon, h = veh["lat_rad"], veh["lon_rad"], veh["h_m"]
    f = specific_force_at_site(body, grav, lat, lon, h)
    return floor_from_tilts(body, lat, h, f, **tilt_sigmas(params))
