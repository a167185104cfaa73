"""Filter consistency over seeded runs of mars_ln100s (the paper's Monte Carlo check).

24 runs of 1000 s, seeds from ``SeedSequence(1).spawn(24)``:

* the per-axis RMS of error/sigma at the final time lies in [0.7, 1.3];
* the mean error at the final time lies within +-3 sigma/sqrt(N);
* the average position NEES lies inside its 95% chi-square band for at least
  90% of the record times.
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from orchestrator.ensemble import AXES, anees_band, consistency, ensemble_seeds, run_one

N_RUNS = 24


@pytest.fixture(scope="module")
def ensemble():
    seeds = ensemble_seeds(1, N_RUNS)
    with ProcessPoolExecutor(2) as ex:
        runs = list(ex.map(run_one, ["mars_ln100s"] * N_RUNS, seeds))
    return consistency(runs)


def test_seeds_come_from_seed_sequence():
    s = ensemble_seeds(1, 5)
    assert s == ensemble_seeds(1, 5) and len(set(s)) == 5
    assert s[:3] == ensemble_seeds(1, 3)  # run k does not depend on N


@pytest.mark.parametrize("axis", AXES)
def test_rms_error_over_sigma_near_one(ensemble, axis):
    rms = ensemble[f"rms_error_over_sigma_{axis}"][-1]
    assert 0.7 <= rms <= 1.3, rms


@pytest.mark.parametrize("axis", AXES)
def test_mean_error_near_zero(ensemble, axis):
    mean = ensemble[f"mean_error_{axis}_m"][-1]
    sigma = ensemble[f"mean_sigma_{axis}_m"][-1]
    assert abs(mean) <= 3.0 * sigma / math.sqrt(N_RUNS), (mean, sigma)


def test_anees_inside_band_most_of_the_time(ensemble):
    lo, hi = anees_band(N_RUNS)
    assert (lo, hi) == (ensemble["anees_95_lower"], ensemble["anees_95_upper"])
    a = ensemble["anees"]
    inside = np.mean((a >= lo) & (a <= hi))
    assert inside >= 0.9, inside
