"""Astronomic latitude/longitude against the direction of the gravity vector itself (issue 9).

Closed form: the astronomic latitude is the angle of the plumb line
``-g/|g|`` to the equatorial plane, ``asin(up . z_m)``; the astronomic
longitude the angle of its meridian, ``atan2(up_y, up_x)``.  Gravity from
:class:`sains.gravity.GravityModel` (GMM-3 120, LP165P 165), its deflection
from ``GravityModel.deflection``; the conversion must reproduce the plumb
line to 1e-12 rad.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sains import astronomic as A
from sains.bodies import get_body
from sains.constants import ARCSEC, DEG
from sains.errors import SainsInputError
from sains.geodesy import mat_lm
from sains.gravity import GravityModel

SITES_DEG = [(-4.5, 137.4, -4400.0), (18.65, 226.2, 21000.0), (0.0, 0.0, 0.0), (-42.4, 70.5, -7000.0),
             (75.0, 95.0, 500.0), (-89.0, 10.0, 0.0)]


@pytest.mark.parametrize("body_name, key", [("mars", "gmm3"), ("moon", "lp165p")])
def test_astronomic_matches_plumb_line_of_gravity_model(body_name, key):
    body = get_body(body_name)
    model = GravityModel(body, key)
    for lat_d, lon_d, h in SITES_DEG:
        lat, lon = lat_d * DEG, lon_d * DEG
        g_m = mat_lm(lat, lon).T @ model.gravity_l(lat, lon, h)
        up = -g_m / np.linalg.norm(g_m)
        phi_plumb = math.asin(up[2])  # angle of the plumb line to the equator
        lam_plumb = math.atan2(up[1], up[0])
        xi_as, eta_as = model.deflection(lat, lon, h)
        Phi, Lam = A.astronomic_lat_lon(lat, lon, xi_as * ARCSEC, eta_as * ARCSEC)
        assert abs(Phi - phi_plumb) < 1e-12
        assert abs(math.remainder(Lam - lam_plumb, 2 * math.pi)) * math.cos(lat) < 1e-12
        # and the other way round, straight from the gravity vector
        xi, eta = A.deflection_from_gravity_m(lat, lon, g_m)
        assert abs(xi / ARCSEC - xi_as) < 1e-6 and abs(eta / ARCSEC - eta_as) < 1e-6
        # the exact zenith in ENU is the plumb line; to first order (eta, xi, 1)
        z = A.zenith_l(lat, lon, xi, eta)
        np.testing.assert_allclose(z, mat_lm(lat, lon) @ up, rtol=0, atol=1e-12)
        second = 2.0 * (abs(xi * eta) * abs(math.tan(lat)) + xi * xi + eta * eta)  # e.g. z_E = eta (1 - xi tan phi)
        assert abs(z[0] - eta) <= second + 1e-15 and abs(z[1] - xi) <= second + 1e-15


def test_sign_convention_with_a_known_tilt():
    lat, lon = 30.0 * DEG, 200.0 * DEG
    xi, eta = 20.0 * ARCSEC, -35.0 * ARCSEC
    # a plumb line tilted north by xi and east by eta (exact construction in ENU)
    up_l = np.array([math.sin(eta), math.sin(xi), 1.0])
    up_l /= np.linalg.norm(up_l)
    Phi, Lam = A.astronomic_from_gravity_m(-9.0 * (mat_lm(lat, lon).T @ up_l))
    xi2, eta2 = A.deflection_from_astronomic(lat, lon, Phi, Lam)
    # equal to first order; the second-order terms are ~ xi eta tan(phi) = 9.5e-9 rad (1.7 mas) here
    second = 2.0 * (abs(xi * eta) * math.tan(lat) + xi * xi + eta * eta)
    assert abs(xi2 - xi) < second and abs(eta2 - eta) < second
    assert xi2 > 0 and eta2 < 0
    Phi3, Lam3 = A.astronomic_lat_lon(lat, lon, xi2, eta2)
    assert abs(Phi3 - Phi) < 1e-15 and abs(math.remainder(Lam3 - Lam, 2 * math.pi)) < 1e-14


def test_vectorised_and_poles():
    lat = np.array([0.1, -0.5])
    Phi, Lam = A.astronomic_lat_lon(lat, np.array([1.0, 2.0]), np.array([1e-5, -1e-5]), np.array([2e-5, 0.0]))
    assert Phi.shape == (2,) and abs(Lam[0] - (1.0 + 2e-5 / math.cos(0.1))) < 1e-15
    with pytest.raises(SainsInputError):
        A.astronomic_lat_lon(math.pi / 2, 0.0, 0.0, 1e-5)
    with pytest.raises(SainsInputError):
        A.astronomic_from_gravity_m([0.0, 0.0, 0.0])
