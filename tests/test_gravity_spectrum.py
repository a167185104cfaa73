"""Omitted-field deflection, the fitted degree-variance law and the synthetic tail (issue 9).

* The closed-form RMS omitted deflection against a direct Gauss-Legendre
  average (exact for band-limited products) of the deflection differences that
  :class:`sains.gravity.GravityModel` computes at two degrees, on the sphere
  r = R_ref, for GMM-3, LP165P and GRGM1200L.
* The degree variance against pyshtools' ``SHCoeffs.spectrum`` (per degree,
  4-pi normalization).
* The synthetic tail: each degree's sum of squares over law(n)/(2n+1) is
  chi-square with 2n+1 degrees of freedom (two-sided, Bonferroni over the
  degrees), the pooled statistic too, and the same seed gives the same tail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from sains import gravity_spectrum as gs
from sains.bodies import get_body
from sains.constants import ARCSEC
from sains.errors import SainsInputError
from sains.gravity import GravityModel, load_field

MARS = get_body("mars")
MOON = get_body("moon")


@pytest.mark.parametrize("body, key, lf, lt", [(MARS, "gmm3", 5, 40), (MOON, "lp165p", 5, 40),
                                               (MOON, "grgm1200l", 5, 20), (MARS, "gmm3", 20, 40)])
def test_closed_form_matches_grid_average_of_gravity_model(body, key, lf, lt):
    n_as, e_as = gs.quadrature_omitted_deflection_rms_arcsec(body, key, lf, lt)
    o = gs.omitted_deflection_rms_rad(key, lf, lt)
    total_as = math.hypot(n_as, e_as)
    # measured: agreement to 0.1 %; allowed 2 % (centrifugal term in g, geodetic vs radial normal)
    assert abs(total_as / (o.total_rad / ARCSEC) - 1.0) < 0.02
    # each component carries about half (one realization: allowed 5 %)
    assert abs(n_as / (o.north_rad / ARCSEC) - 1.0) < 0.05
    assert abs(e_as / (o.east_rad / ARCSEC) - 1.0) < 0.05
    assert math.isclose(o.total_rad**2, o.north_rad**2 + o.east_rad**2, rel_tol=1e-12)


def test_degree_variance_matches_pyshtools():
    pysh = pytest.importorskip("pyshtools")
    fld = load_field("gmm3")
    cilm = np.array([fld.C, fld.S])
    spec = pysh.SHCoeffs.from_array(cilm, normalization="4pi", csphase=1).spectrum(unit="per_l")
    np.testing.assert_allclose(gs.degree_variance(fld), spec, rtol=1e-12, atol=0.0)


def test_omitted_deflection_mars_5_vs_120_and_zero_cases():
    o = gs.omitted_deflection_rms_rad("gmm3", 5, 120)
    # Measured 43.4" per component (61.3" total): between the 15" at 0N 0E and the 80" at Gale of the issue.
    assert 40.0 < o.north_rad / ARCSEC < 47.0
    assert gs.auto_deflection_sigma_rad("gmm3", 5) == o.north_rad
    assert gs.omitted_deflection_rms_rad("gmm3", 120, 120).total_rad == 0.0
    # higher radius attenuates: (R/r)^n
    assert gs.omitted_deflection_rms_rad("gmm3", 5, 120, r_m=3496.0e3).total_rad < o.total_rad
    with pytest.raises(SainsInputError):
        gs.omitted_deflection_rms_rad("gmm3", 50, 40)


def test_error_spectrum_and_fit_window():
    err = gs.error_degree_variance("gmm3")
    sig = gs.degree_variance("gmm3")
    assert err is not None and len(err) == 121
    law = gs.fit_degree_variance_law("gmm3")
    # window: the last 40 degrees with signal >= 10x error power; degree 85 is the last one (measured)
    assert law.n_fit_max == 85 and law.n_fit_min == 46
    assert sig[85] >= 10 * err[85] and np.all(sig[86:] < 10 * err[86:])
    n = np.arange(46, 86)
    resid = np.log(sig[n] / law(n))
    assert abs(resid.mean()) < 1e-10  # least squares in log space
    assert np.std(resid) < 0.3  # the law describes the window to ~30 % in power
    assert 3.0 < law.beta < 5.0
    assert gs.error_degree_variance("lp165p") is None
    with pytest.raises(SainsInputError):
        gs.fit_degree_variance_law("lp165p")
    gs.fit_degree_variance_law("lp165p", 60, 100)


def test_tail_follows_law_chi_square_and_is_reproducible():
    fld = load_field("gmm3")
    law = gs.fit_degree_variance_law(fld)
    tail = gs.make_tail(fld, 200, seed=7)
    again = gs.make_tail(fld, 200, seed=7)
    other = gs.make_tail(fld, 200, seed=8)
    assert np.array_equal(tail.C, again.C) and np.array_equal(tail.S, again.S)
    assert not np.array_equal(tail.C, other.C)
    assert np.all(tail.C[:121] == 0.0) and np.all(tail.S[:, 0] == 0.0)
    degrees = np.arange(121, 201)
    dof = 2 * degrees + 1
    chi2 = np.array([np.sum(tail.C[n, : n + 1] ** 2 + tail.S[n, : n + 1] ** 2) / (law(n) / (2 * n + 1))
                     for n in degrees])
    alpha = 0.01 / len(degrees)  # Bonferroni: 1 % false-failure rate over all degrees
    assert np.all(chi2 > stats.chi2.ppf(alpha / 2, dof)) and np.all(chi2 < stats.chi2.ppf(1 - alpha / 2, dof))
    pooled = chi2.sum()
    assert stats.chi2.ppf(0.005, dof.sum()) < pooled < stats.chi2.ppf(0.995, dof.sum())


def test_field_with_tail_evaluates_and_keeps_the_file():
    fld = load_field("gmm3")
    tail = gs.make_tail(fld, 150, seed=1)
    ext = gs.field_with_tail(fld, tail)
    assert ext.n_max == 150 and np.array_equal(ext.C[:121, :121], fld.C)
    assert "seed 1" in ext.source
    lat, lon = -4.5 * math.pi / 180, 137.4 * math.pi / 180
    g_file = GravityModel(MARS, fld).gravitation_l(lat, lon, 0.0)
    g_ext = GravityModel(MARS, ext).gravitation_l(lat, lon, 0.0)
    g_trunc = GravityModel(MARS, ext, 120).gravitation_l(lat, lon, 0.0)
    np.testing.assert_allclose(g_trunc, g_file, rtol=0, atol=1e-13)
    d = np.abs(g_ext - g_file)
    assert 1e-7 < d.max() < 1e-3  # the tail changes gravity at Gale by 1.3e-4 m/s^2 (measured)
    # expected tail deflection (law) vs the realized tail's closed-form RMS: chi-square scatter only
    realized = gs.omitted_deflection_rms_rad(ext, 120).total_rad
    expected = gs.law_deflection_rms_rad(tail.law, 121, 150)
    assert abs(realized / expected - 1.0) < 0.05


def test_tail_degree_for_fraction_consistent_with_sum():
    law = gs.fit_degree_variance_law("gmm3")
    total = gs.law_deflection_rms_rad(law, 121) ** 2
    L = gs.tail_degree_for_fraction(law, 121, 0.6)
    share = gs.law_deflection_rms_rad(law, 121, L) ** 2 / total
    assert abs(share - 0.6) < 0.02
