"""What an ensemble of random sites can show about the filter's "auto" deflection prior.

    python benchmarks/deflection_population.py [--sites 3000] [--ensemble 100] [--draws 4000]

For each body: the deflection of the vertical that the filter's degree-5 field omits from the
world's complete field (GMM-3 degree 120, LP165P degree 165), at ``--sites`` random sites drawn
as ``[site] random = "sphere"`` draws them (uniform over the area within +-80 deg), against the
"auto" prior the filter carries (the global RMS of the omitted degrees,
:func:`sains.gravity_spectrum.omitted_deflection_rms_rad`).  Printed: the population RMS per
axis and its kurtosis, then, for ``--draws`` ensembles of ``--ensemble`` sites drawn from that
population, how often the ensemble's RMS over the prior lies within [0.85, 1.15] on both axes,
which is what ``truth_ensemble.py``'s std/sigma check asks of the deflection part of the error.
The position error of a run is R times its site's omitted deflection plus the small rest, so
this bounds what a 100-run study can show, at no simulation cost.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from sains.bodies import get_body
from sains.constants import ARCSEC
from sains.gravity import GravityModel, load_field
from sains.gravity_spectrum import omitted_deflection_rms_rad

FIELDS = {"mars": ("gmm3", 120), "moon": ("lp165p", 165)}
FILTER_DEGREE = 5


def omitted(body_name: str, n_sites: int, seed: int) -> tuple[np.ndarray, float]:
    """(n_sites, 2) omitted deflection, north and east (arcsec), and the auto prior (arcsec)."""
    key, n_max = FIELDS[body_name]
    body = get_body(body_name)
    truth, filt = GravityModel(body, key, n_max), GravityModel(body, key, FILTER_DEGREE)
    rng = np.random.Generator(np.random.PCG64(seed))
    lo, hi = math.sin(math.radians(-80.0)), math.sin(math.radians(80.0))
    out = np.zeros((n_sites, 2))
    for k in range(n_sites):
        lat, lon = math.asin(rng.uniform(lo, hi)), rng.uniform(0.0, 2.0 * math.pi)
        xt, et = truth.deflection(lat, lon, 0.0)
        xf, ef = filt.deflection(lat, lon, 0.0)
        out[k] = (xt - xf, et - ef)
    prior = omitted_deflection_rms_rad(load_field(key, n_max), FILTER_DEGREE).north_rad / ARCSEC
    return out, prior


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sites", type=int, default=3000)
    ap.add_argument("--ensemble", type=int, default=100)
    ap.add_argument("--draws", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    for body in ("mars", "moon"):
        d, prior = omitted(body, a.sites, a.seed)
        rms = np.sqrt((d ** 2).mean(axis=0))
        kurt = (d ** 4).mean(axis=0) / (d ** 2).mean(axis=0) ** 2
        rng = np.random.Generator(np.random.PCG64(a.seed + 1))
        idx = rng.integers(0, len(d), size=(a.draws, a.ensemble))
        ratio = np.sqrt((d[idx] ** 2).mean(axis=1)) / prior  # (draws, 2)
        inside = np.all((ratio >= 0.85) & (ratio <= 1.15), axis=1).mean()
        q = np.percentile(ratio, [5, 50, 95], axis=0)
        print(f"{body}: {a.sites} sites within +-80 deg, omitted deflection (degree {FILTER_DEGREE} of "
              f"{FIELDS[body][0]} {FIELDS[body][1]}); auto prior {prior:.1f}\" per axis")
        print(f"  population RMS north {rms[0]:.1f}\", east {rms[1]:.1f}\" (over the prior {rms[0] / prior:.2f}, "
              f"{rms[1] / prior:.2f}); kurtosis {kurt[0]:.1f}, {kurt[1]:.1f} (Gaussian 3)")
        print(f"  ensembles of {a.ensemble} sites ({a.draws} draws): RMS over the prior, 5/50/95 %: "
              f"north {q[0, 0]:.2f}/{q[1, 0]:.2f}/{q[2, 0]:.2f}, east {q[0, 1]:.2f}/{q[1, 1]:.2f}/{q[2, 1]:.2f}; "
              f"both axes in [0.85, 1.15] in {100 * inside:.0f} % of them", flush=True)


if __name__ == "__main__":
    main()
