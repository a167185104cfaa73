"""CachedGravity against direct evaluation of the same GravityModel (issue 9).

Interpolation error in m/s^2 and in arcsec of deflection along a 15 km
traverse (with height changes) for GMM-3 at 120 and LP165P at 165; the
stationary case evaluates the model once; the wrapper offers the GravityModel
interface the blocks call.  Measured (this file's traverse; see also
benchmarks/bench_truth_gravity.py): GMM-3 120, 500 m grid: 2.1e-8 m/s^2,
0.0012"; LP165P 165, 500 m: 3.3e-7 m/s^2, 0.019"; 100 m: 1.2e-8 m/s^2, 0.0007".
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sains.bodies import get_body
from sains.constants import DEG
from sains.errors import SainsInputError
from sains.geodesy import geodetic_to_pf
from sains.gravity import GravityModel
from sains.gravity_cache import CachedGravity

MARS = get_body("mars")
MOON = get_body("moon")


def _traverse(body, lat0_deg, lon0_deg, n=150, step_m=100.0):
    R = body.a_m
    for k in range(n):
        d = k * step_m
        lat = lat0_deg * DEG + 0.7 * d / R
        yield lat, lon0_deg * DEG + 0.7 * d / (R * math.cos(lat0_deg * DEG)), -50.0 + 10.0 * math.sin(k / 7.0)


@pytest.mark.parametrize("body, key, lat0, lon0, spacing, tol_mps2, tol_arcsec", [
    (MARS, "gmm3", -4.5, 137.4, 500.0, 1e-7, 5e-3),  # measured 2.1e-8, 1.2e-3
    (MOON, "lp165p", 10.0, -20.0, 500.0, 1e-6, 5e-2),  # measured 3.3e-7, 1.9e-2
    (MOON, "lp165p", 10.0, -20.0, 100.0, 5e-8, 3e-3),  # measured 1.2e-8, 7e-4
])
def test_interpolation_error_along_a_traverse(body, key, lat0, lon0, spacing, tol_mps2, tol_arcsec):
    model = GravityModel(body, key)
    cached = CachedGravity(model, max_move_m=spacing)
    err_g = err_d = 0.0
    for lat, lon, h in _traverse(body, lat0, lon0):
        err_g = max(err_g, float(np.abs(cached.gravitation_l(lat, lon, h) - model.gravitation_l(lat, lon, h)).max()))
        a, b = cached.deflection(lat, lon, h), model.deflection(lat, lon, h)
        err_d = max(err_d, abs(a[0] - b[0]), abs(a[1] - b[1]))
    assert err_g < tol_mps2
    assert err_d < tol_arcsec
    assert err_g > 0.0  # it did interpolate
    if spacing > 100.0:  # a grid coarser than the 100 m step saves evaluations (measured 150-180 of 300)
        assert cached.n_model_calls < 150 * 2


def test_error_shrinks_as_spacing_squared():
    model = GravityModel(MARS, "gmm3")
    errs = []
    for s in (2000.0, 1000.0):
        c = CachedGravity(model, max_move_m=s)
        errs.append(max(float(np.abs(c.gravitation_l(*p) - model.gravitation_l(*p)).max())
                        for p in _traverse(MARS, -4.5, 137.4, n=60, step_m=137.0)))
    assert 2.0 < errs[0] / errs[1] < 8.0  # trilinear: ~4x per halving


def test_stationary_vehicle_evaluates_once_and_exactly():
    model = GravityModel(MARS, "gmm3")
    cached = CachedGravity(model)
    lat, lon, h = -4.5 * DEG, 137.4 * DEG, -4400.0
    for _ in range(100):
        g = cached.gravitation_l(lat, lon, h)
    assert cached.n_model_calls == 1
    np.testing.assert_allclose(g, model.gravitation_l(lat, lon, h), rtol=0, atol=1e-14)  # rounding of the ENU rotation
    np.testing.assert_allclose(cached.gravity_l(lat, lon, h), model.gravity_l(lat, lon, h), rtol=0, atol=1e-13)
    assert cached.deflection(lat, lon, h) == pytest.approx(model.deflection(lat, lon, h), abs=1e-9)
    r = geodetic_to_pf(MARS, lat, lon, h)
    np.testing.assert_allclose(cached.gravity_pf(r), model.gravity_pf(r), rtol=0, atol=1e-12)
    assert cached.n_model_calls == 1
    assert cached.describe()["max_move_m"] == 500.0 and cached.describe()["degree"] == 120


def test_passthrough_and_validation():
    low = GravityModel(MARS, "gmm3", 2)
    c = CachedGravity(low)
    assert c.reference is None
    np.testing.assert_array_equal(c.gravitation_l(0.1, 0.2, 0.0), low.gravitation_l(0.1, 0.2, 0.0))
    normal = CachedGravity(GravityModel(MARS, "normal"))
    assert normal.deflection(0.1, 0.2, 0.0) == (0.0, 0.0)
    with pytest.raises(SainsInputError):
        CachedGravity("gmm3")
    with pytest.raises(SainsInputError):
        CachedGravity(GravityModel(MARS, "gmm3"), max_move_m=0.0)


def test_near_pole_is_direct():
    model = GravityModel(MARS, "gmm3", 40)
    c = CachedGravity(model)
    c.gravitation_l(89.9 * DEG, 0.0, 0.0)
    g = c.gravitation_l(89.95 * DEG, 1.0, 0.0)
    np.testing.assert_allclose(g, model.gravitation_l(89.95 * DEG, 1.0, 0.0), rtol=0, atol=1e-13)
