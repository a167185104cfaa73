"""Catalogue errors drawn from each star's Hipparcos 2 standard errors (issue 9).

* The error columns are those of the I/311 ReadMe (bytes 70-103): HIP 1's
  values read straight off its hip2.dat line.
* Normalised draws ``d/sigma`` are N(0, 1): sum of squares within the
  chi-square 0.1 % / 99.9 % quantiles of its degrees of freedom, mean within
  4 sigma; reproducible from the seed.
* Propagation: the apparent-place kernel of sains.almanac (space motion only)
  applied to the published and the perturbed catalogue at 2030 gives
  direction errors whose east/north components normalised by
  ``sqrt(sigma_pos^2 + (dt sigma_pm)^2)`` are N(0, 1) (chi-square with 2N dof),
  while normalising by sigma_pos alone fails that bound.
* A systematic frame rotation moves every direction by ``eps x u`` (to 2e-14 rad).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from sains.almanac import _default_hip2_path, apparent_directions_j, load_catalogue, load_catalogue_errors, star_vectors
from sains.catalogue_errors import (draw_catalogue_errors, perturb_catalogue, propagated_position_sigma_mas,
                                    years_from_catalogue_epoch)
from sains.constants import JULIAN_YEAR_S, MAS
from sains.errors import SainsInputError

FIELDS = ("ra_star_mas", "dec_mas", "parallax_mas", "pmra_mas_per_yr", "pmdec_mas_per_yr")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("sains_cache")


@pytest.fixture(scope="module")
def full(cache):
    return load_catalogue(cache_dir=cache), load_catalogue_errors(cache_dir=cache)


def test_error_columns_match_the_catalogue_line(full, cache):
    cat, err = full
    line = _default_hip2_path().open().readline()
    fields = line.split()
    # HIP Sn So Nc RArad DErad Plx pmRA pmDE e_RArad e_DErad e_Plx e_pmRA e_pmDE (I/311 ReadMe)
    assert int(fields[0]) == err.hip[0] == 1
    expected = [float(x) for x in fields[9:14]]
    got = [err.sigma_ra_star_mas[0], err.sigma_dec_mas[0], err.sigma_parallax_mas[0],
           err.sigma_pmra_mas_per_yr[0], err.sigma_pmdec_mas_per_yr[0]]
    assert got == expected
    assert len(err) == len(cat) and np.array_equal(err.hip, cat.hip)
    for f in ("sigma_ra_star_mas", "sigma_dec_mas", "sigma_parallax_mas", "sigma_pmra_mas_per_yr",
              "sigma_pmdec_mas_per_yr"):
        assert np.all(getattr(err, f) > 0.0)
    again = load_catalogue_errors(cache_dir=cache)  # from the cache
    assert np.array_equal(again.sigma_pmdec_mas_per_yr, err.sigma_pmdec_mas_per_yr)


def test_draws_are_standard_normal_and_reproducible(full):
    cat, err = full
    d = draw_catalogue_errors(cat, err, seed=11)
    n = len(cat)
    for f in FIELDS:
        z = getattr(d, "d_" + f) / getattr(err, "sigma_" + f)
        s2 = float(np.sum(z * z))
        assert stats.chi2.ppf(0.001, n) < s2 < stats.chi2.ppf(0.999, n), f
        assert abs(z.mean()) < 4.0 / np.sqrt(n), f
    d2 = draw_catalogue_errors(cat, err, seed=11)
    assert all(np.array_equal(getattr(d, "d_" + f), getattr(d2, "d_" + f)) for f in FIELDS)
    assert not np.array_equal(d.d_dec_mas, draw_catalogue_errors(cat, err, seed=12).d_dec_mas)


def _directions(cat, dt_s):
    u0, dist, vel = star_vectors(cat)
    z = np.zeros(3)
    return apparent_directions_j(u0, dist, vel, dt_s, z, z, None, proper_motion=True, parallax=False,
                                 aberration=False)


def test_propagated_sigma_grows_with_time(full):
    cat, err = full
    bright = cat.subset(cat.hp_mag <= 6.0)
    e6 = err.for_catalogue(bright)
    t2030_s = (2462502.5 - 2451545.0) * 86400.0  # 2030-01-01 00:00 TDB
    dt_yr = years_from_catalogue_epoch(t2030_s)
    assert abs(dt_yr - 38.75) < 0.01
    draw = draw_catalogue_errors(bright, err, seed=3)
    pert = perturb_catalogue(bright, draw)
    dt_s = dt_yr * JULIAN_YEAR_S
    du = _directions(pert, dt_s) - _directions(bright, dt_s)
    ra, dec = np.asarray(bright.ra_rad), np.asarray(bright.dec_rad)
    east = np.stack([-np.sin(ra), np.cos(ra), 0 * ra], axis=-1)
    north = np.stack([-np.sin(dec) * np.cos(ra), -np.sin(dec) * np.sin(ra), np.cos(dec)], axis=-1)
    dE = np.einsum("ij,ij->i", du, east) / MAS
    dN = np.einsum("ij,ij->i", du, north) / MAS
    # first order: the error moves with the star: d_pos + dt d_pm
    np.testing.assert_allclose(dE, draw.d_ra_star_mas + dt_yr * draw.d_pmra_mas_per_yr, rtol=0, atol=0.05)
    sE, sN = propagated_position_sigma_mas(e6, dt_yr)
    dof = 2 * len(bright)
    s2 = float(np.sum((dE / sE) ** 2 + (dN / sN) ** 2))
    assert stats.chi2.ppf(0.001, dof) < s2 < stats.chi2.ppf(0.999, dof)
    # without the proper-motion term the same errors are far too large for their sigma
    s2_pos = float(np.sum((dE / e6.sigma_ra_star_mas) ** 2 + (dN / e6.sigma_dec_mas) ** 2))
    assert s2_pos > 10 * stats.chi2.ppf(0.999, dof)
    s0 = propagated_position_sigma_mas(e6, 0.0)
    assert np.array_equal(s0[0], e6.sigma_ra_star_mas)
    assert np.all(sE > s0[0])


def test_systematic_rotation_only(full):
    cat, err = full
    bright = cat.subset(cat.hp_mag <= 4.0)
    eps = np.array([3.0, -2.0, 5.0]) * MAS
    draw = draw_catalogue_errors(bright, err, seed=0, star_errors=False, frame_rotation_rad=eps)
    pert = perturb_catalogue(bright, draw)
    u0 = _directions(bright, 0.0)
    u1 = _directions(pert, 0.0)
    # first order in eps: the second-order terms are ~ |eps|^2 = 1e-15 rad (0.2 micro-arcsec)
    np.testing.assert_allclose(u1 - u0, np.cross(eps, u0), rtol=0, atol=2e-14)
    drawn = draw_catalogue_errors(bright, err, seed=0, star_errors=False, frame_rotation_sigma_mas=0.6,
                                  frame_spin_sigma_mas_per_yr=0.25)
    assert 0.0 < np.linalg.norm(drawn.frame_rotation_rad) < 5 * 0.6 * MAS
    with pytest.raises(SainsInputError):
        perturb_catalogue(cat.subset(cat.hp_mag <= 3.0), draw)
