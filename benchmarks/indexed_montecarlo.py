"""Monte Carlo consistency of the indexed and traverse scenarios (issue 10).

    python benchmarks/indexed_montecarlo.py [--scenario mars_ln100s_indexed] [--runs 50]
        [--duration-s 3600] [--workers 2] [--out DIR]

Prints, at the end of the runs, the final ANEES of the position (3 dof) with its 95% chi-square
band, the fraction of the time it sits inside the band, and per axis the sample standard
deviation of the error over the mean filter sigma.  The study directory (every run's time
series, montecarlo.json, anees.png) is kept in ``--out`` (default results/mc-<scenario>-<runs>);
an interrupted study started again with the same --out resumes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from orchestrator.montecarlo import run_study


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="mars_ln100s_indexed")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--duration-s", type=float, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backend", default="inprocess", choices=("inprocess", "fmu"))
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    out = a.out or Path("results") / f"mc-{a.scenario}-{a.runs}"
    mc = run_study(a.scenario, a.runs, out, workers=a.workers, duration_s=a.duration_s, backend=a.backend)
    print(f"{a.scenario}: {mc['runs']} runs of {mc['duration_s']:g} s, seed {mc['seed']}, "
          f"wall {mc['wall_s']:.0f} s on {a.workers} workers ({a.backend})")
    print(f"  final ANEES (position, 3 dof) {mc['anees']:.2f}, 95% band [{mc['anees_95_lower']:.2f}, "
          f"{mc['anees_95_upper']:.2f}], inside the band {100 * mc['anees_inside_band_fraction_of_time']:.0f}% "
          f"of the time")
    for axis, f in mc["final"].items():
        print(f"  {axis}: mean error {f['mean_error_m']:+.2f} m, sample std {f['sample_std_m']:.2f} m, "
              f"mean sigma {f['mean_sigma_m']:.2f} m, std/sigma {f['sample_std_over_mean_sigma']:.2f}")
    print(f"  study: {out}")


if __name__ == "__main__":
    main()
