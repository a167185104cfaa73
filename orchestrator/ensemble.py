"""Ensembles of seeded runs and their consistency statistics.

The seeds of an ensemble are ``numpy.random.SeedSequence(scenario_seed).spawn(N)``
(each child's first 63-bit word), so run ``k`` of a study is reproducible on its
own.  :func:`consistency` computes what the paper checks by Monte Carlo: the
mean error (zero), the sample standard deviation against the filter's
sigma, and the average NEES against its chi-square band.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sains.chi2 import chi2_quantile

__all__ = ["ensemble_seeds", "chi2_quantile", "anees_band", "consistency", "AXES", "run_one"]

AXES = ("north", "east", "up")


def ensemble_seeds(scenario_seed: int, n: int) -> list[int]:
    """Seeds of ``n`` runs from ``SeedSequence(scenario_seed).spawn(n)``."""
    return [int(c.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
            for c in np.random.SeedSequence(scenario_seed).spawn(n)]


def anees_band(n_runs: int, dof: int = 3, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the average NEES of ``n_runs`` consistent runs."""
    a = (1.0 - probability) / 2.0
    k = dof * n_runs
    return chi2_quantile(a, k) / n_runs, chi2_quantile(1.0 - a, k) / n_runs


def run_one(scenario: str, seed: int, duration_s: float | None = None, backend: str = "inprocess",
            columns: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """One run, in memory; returns the derived time series (selected columns)."""
    from .run import run_scenario
    from .scenario import load_scenario

    scn = load_scenario(scenario).with_overrides(seed=seed, duration_s=duration_s)
    res = run_scenario(scn, None, backend=backend, write=False, plot=False)
    t = res.table
    cols = columns or ["time_s", "nees_pos"] + [f"error_{a}_m" for a in AXES] + [f"sigma_{a}_m" for a in AXES]
    return {c: np.asarray(t[c]) for c in cols}


def consistency(runs: Sequence[dict[str, np.ndarray]]) -> dict:
    """Ensemble statistics: per axis and time, and at the final time."""
    n = len(runs)
    t = runs[0]["time_s"]
    out: dict = {"runs": n, "time_s": t}
    for a in AXES:
        e = np.stack([r[f"error_{a}_m"] for r in runs])
        s = np.stack([r[f"sigma_{a}_m"] for r in runs])
        out[f"mean_error_{a}_m"] = e.mean(axis=0)
        out[f"sample_std_{a}_m"] = e.std(axis=0, ddof=1) if n > 1 else np.full(len(t), math.nan)
        out[f"mean_sigma_{a}_m"] = s.mean(axis=0)
        out[f"rms_error_over_sigma_{a}"] = np.sqrt(np.mean((e / s) ** 2, axis=0))
    nees = np.stack([r["nees_pos"] for r in runs])
    out["anees"] = nees.mean(axis=0)
    lo, hi = anees_band(n)
    out["anees_95_lower"], out["anees_95_upper"] = lo, hi
    return out
