"""The paper's five cases at 1000 s against the analytic floor.

The floor is what a stationary filter cannot tell from tilt: the horizontal
accelerometer bias b, equivalent to a tilt b/g, which the star fix turns into
a position error R b / g per horizontal axis.  The goal is +-15% of it.

For the LN-100S with its bias divided by 10 (Figure 6) the bias floor is no
longer the largest tilt-like error: the LN-100S accelerometer
non-orthogonality (1", coupling g into the horizontal axes) and the star
camera's bias and non-orthogonality (1" each) are of the same size, so that
case is held to the generalised floor R sqrt((b/g)^2 + nu_a^2 + b_s^2 + nu_s^2)
instead, and the test records that the bias-only floor is exceeded.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import pytest

from orchestrator.cases import paper_cases
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario

CASES = [c.name for c in paper_cases()]
#: the case held to the generalised floor (see the module docstring)
BIAS_DIV10 = "mars_ln100s_bias_div10"


def _summary(name: str) -> dict:
    return run_scenario(load_scenario(name), None, write=False, plot=False).summary


@pytest.fixture(scope="module")
def summaries():
    with ProcessPoolExecutor(2) as ex:
        return dict(zip(CASES, ex.map(_summary, CASES)))


def test_the_five_figures():
    assert [(c.figure_number, c.sigma_horizontal_m) for c in paper_cases()] == [
        (2, 1400.0), (3, 400.0), (4, 1200.0), (5, 300.0), (6, 50.0)]
    assert BIAS_DIV10 in CASES


@pytest.mark.parametrize("name", [n for n in CASES if n != BIAS_DIV10])
def test_horizontal_sigma_within_15_percent_of_floor(summaries, name):
    s = summaries[name]
    sigma = s["final"]["sigma_horizontal_m"]
    floor = s["analytic_floor"]["sigma_horizontal_m"]
    assert s["final"]["time_s"] == pytest.approx(1000.0)
    assert abs(sigma / floor - 1.0) <= 0.15, (sigma, floor)


def test_bias_div10_against_generalised_floor(summaries):
    s = summaries[BIAS_DIV10]
    sigma = s["final"]["sigma_horizontal_m"]
    fl = s["analytic_floor"]
    assert abs(sigma / fl["generalised_sigma_horizontal_m"] - 1.0) <= 0.15, (sigma, fl)
    assert sigma > 1.15 * fl["sigma_horizontal_m"]  # the bias-only floor does not explain this case


def test_ordering_matches_the_paper(summaries):
    """LN-100S beats the MIMU on both bodies; the Moon is worse than Mars for each IMU."""
    h = {k: v["final"]["sigma_horizontal_m"] for k, v in summaries.items()}
    assert h["mars_ln100s"] < h["mars_mimu"] and h["moon_ln100s"] < h["moon_mimu"]
    assert h["mars_mimu"] < h["moon_mimu"] and h["mars_ln100s"] < h["moon_ln100s"]
    assert h["mars_ln100s_bias_div10"] < h["mars_ln100s"] / 4
