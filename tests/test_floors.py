"""The floors of sains.floors against closed forms computed here, independently of sains.geodesy.

* the bias floor is ``R sigma_b / g`` per axis, with ``R`` the meridian (north) and prime-vertical (east)
  radius of curvature of the ellipsoid of semi-axes ``a``, ``b`` at the site, written out below from
  ``a`` and ``b`` (not from ``e2``), within 1 mm;
* ``g`` (the specific force holding the vehicle still) is within 0.3 % of the closed form
  ``GM/a^2 (1 + 3/2 J2) - omega^2 a`` at the equator (the field's other terms, C22 above all, are
  smaller than that on Mars and the Moon);
* the generalised floor is ``R sqrt((sigma_b/g)^2 + nu^2 + sigma_bs^2 + sigma_ns^2)``;
* an instrument with ``errors_enabled = false`` contributes nothing, bias and non-orthogonality alike.
"""

from __future__ import annotations

import copy
import math

import pytest

from orchestrator.scenario import load_scenario, resolve
from sains.bodies import get_body
from sains.floors import IMU_SIGMA_PORTS, STAR_SIGMA_PORTS, floors

MM = 1e-3
#: unnormalised J2 of the default truth fields (Mars GMM-3, Moon GRGM1200 series), to 4 digits
J2 = {"mars": 1.9566e-3, "moon": 2.0330e-4}


def _radii(a: float, b: float, lat: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature of the ellipsoid (a, b) at geodetic latitude ``lat``."""
    c, s = math.cos(lat), math.sin(lat)
    w = a * a * c * c + b * b * s * s
    return (a * b) ** 2 / w ** 1.5, a * a / math.sqrt(w)


def _params(name: str) -> dict:
    return resolve(load_scenario(name))


@pytest.mark.parametrize("name", ["mars_mimu", "moon_ln100s", "mars_ln100s_bias_div10"])
def test_bias_floor_is_r_sigma_over_g(name):
    p = _params(name)
    veh = p["vehicle"]
    body = get_body(veh["body"], veh["pck"])
    fl = floors(p)
    g = fl["specific_force_mps2"]
    rn, re = _radii(body.a_m, body.b_m, veh["lat_rad"])
    sb = p["imu"][IMU_SIGMA_PORTS["accel_bias_mps2"]]
    assert abs(fl["north_m"] - (rn + veh["h_m"]) * sb / g) < MM
    assert abs(fl["east_m"] - (re + veh["h_m"]) * sb / g) < MM
    assert abs(fl["sigma_horizontal_m"] - math.hypot(fl["north_m"], fl["east_m"])) < MM
    # g itself, against the equatorial closed form (the paper's sites are at 0 N 0 E, h = 0)
    assert veh["lat_rad"] == 0.0 and veh["h_m"] == 0.0
    a, gm, w = body.a_m, body.gm_m3ps2, body.omega_radps
    g_closed = gm / a**2 * (1.0 + 1.5 * J2[veh["body"]]) - w * w * a
    assert abs(g - g_closed) < 3e-3 * g_closed


def test_generalised_floor_closed_form():
    p = _params("mars_ln100s")
    veh = p["vehicle"]
    body = get_body(veh["body"], veh["pck"])
    fl = floors(p)
    g = fl["specific_force_mps2"]
    rn, _ = _radii(body.a_m, body.b_m, veh["lat_rad"])
    imu, st = p["imu"], p["star_sensor"]
    tilt = math.sqrt((imu[IMU_SIGMA_PORTS["accel_bias_mps2"]] / g) ** 2
                     + imu[IMU_SIGMA_PORTS["accel_nonorth_rad"]] ** 2
                     + st[STAR_SIGMA_PORTS["star_bias_rad"]] ** 2 + st[STAR_SIGMA_PORTS["star_nonorth_rad"]] ** 2)
    assert abs(fl["generalised_north_m"] - rn * tilt) < MM
    assert fl["generalised_north_m"] > fl["north_m"]


def test_errors_disabled_contribute_nothing():
    p = _params("mars_ln100s")
    veh = p["vehicle"]
    body = get_body(veh["body"], veh["pck"])
    rn, _ = _radii(body.a_m, body.b_m, veh["lat_rad"])
    st = p["star_sensor"]
    imu_off = copy.deepcopy(p)
    imu_off["imu"]["errors_enabled"] = False
    fl = floors(imu_off)
    assert fl["north_m"] == 0.0 and fl["east_m"] == 0.0 and fl["sigma_horizontal_m"] == 0.0
    star_only = rn * math.hypot(st[STAR_SIGMA_PORTS["star_bias_rad"]], st[STAR_SIGMA_PORTS["star_nonorth_rad"]])
    assert abs(fl["generalised_north_m"] - star_only) < MM
    both_off = copy.deepcopy(imu_off)
    both_off["star_sensor"]["errors_enabled"] = False
    fl = floors(both_off)
    assert fl["generalised_north_m"] == 0.0 and fl["generalised_sigma_horizontal_m"] == 0.0
    # the specific force does not depend on the instruments
    assert fl["specific_force_mps2"] == floors(p)["specific_force_mps2"]
