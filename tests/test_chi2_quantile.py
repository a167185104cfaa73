"""The ensemble's chi-square quantile (scipy.special, no scipy.stats at start-up) against scipy.stats."""

from __future__ import annotations

import pytest
from scipy.stats import chi2

from orchestrator.ensemble import anees_band, chi2_quantile


@pytest.mark.parametrize("k", [1, 3, 6, 30, 300, 3000])
@pytest.mark.parametrize("p", [0.001, 0.025, 0.5, 0.975, 0.999])
def test_quantile_equals_scipy_stats(k, p):
    assert chi2_quantile(p, k) == pytest.approx(chi2.ppf(p, k), rel=1e-12)


def test_anees_band_is_the_chi_square_band_over_n():
    lo, hi = anees_band(100, dof=3, probability=0.95)
    assert lo == pytest.approx(chi2.ppf(0.025, 300) / 100, rel=1e-12)
    assert hi == pytest.approx(chi2.ppf(0.975, 300) / 100, rel=1e-12)



@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 17, 60, 199, 200, 201, 2.5])
@pytest.mark.parametrize("p", [1e-12, 1e-6, 0.3, 0.5, 0.9999, 1.0 - 1e-12])
def test_closed_form_over_its_range(k, p):
    """The integer-k closed form (the filter's gates: k = 1, 3 at p = 0.9999) in both tails,
    and the scipy.special path beyond it (k = 201, 2.5)."""
    assert chi2_quantile(p, k) == pytest.approx(chi2.ppf(p, k), rel=1e-13)
