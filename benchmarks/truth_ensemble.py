"""Consistency over an ensemble of random sites: the filter's "auto" deflection prior is honest.

    python benchmarks/truth_ensemble.py [--runs 100] [--duration-s 1000] [--workers 2] [--bodies mars moon]

Runs ``mars_sites_ln100s_div10`` (truth GMM-3 degree 120, filter degree 5) and
``moon_sites_ln100s_div10`` (truth LP165P degree 165, filter degree 5) as Monte Carlo studies:
LN-100S with the accelerometer bias divided by 10, so that the omitted deflection dominates,
each run at its own site drawn from its seed (|lat| <= 80 deg).  Prints ANEES against its 95 %
band and the sample std over the mean filter sigma per axis (goal: [0.85, 1.15]).  The in-process
backend (bit-identical to the FMUs) keeps the study to a few minutes per body on 2 workers.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from orchestrator.montecarlo import run_study


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--bodies", nargs="+", default=["mars", "moon"])
    a = ap.parse_args()
    print(f"{'scenario':26s} {'runs':>4s} {'ANEES':>6s} {'95% band':>14s} {'std/sigma N':>11s} "
          f"{'E':>6s} {'U':>6s}  wall")
    for body in a.bodies:
        name = f"{body}_sites_ln100s_div10"
        with tempfile.TemporaryDirectory(prefix="sains-truth-") as tmp:
            t0 = time.perf_counter()
            mc = run_study(name, a.runs, Path(tmp) / "study", workers=a.workers, duration_s=a.duration_s,
                           backend="inprocess")
            wall = time.perf_counter() - t0
        r = {ax: mc["final"][ax]["sample_std_over_mean_sigma"] for ax in ("north", "east", "up")}
        print(f"{name:26s} {a.runs:4d} {mc['anees']:6.2f} [{mc['anees_95_lower']:5.2f}, {mc['anees_95_upper']:5.2f}] "
              f"{r['north']:11.2f} {r['east']:6.2f} {r['up']:6.2f}  {wall:.0f} s", flush=True)


if __name__ == "__main__":
    main()
