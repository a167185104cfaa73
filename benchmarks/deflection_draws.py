"""How much of a Monte Carlo's final position error is the world's deflection draw (issue 10).

    python benchmarks/deflection_draws.py STUDY_DIR

For a study of a scenario whose world adds a random deflection error (``[truth]
deflection_error_sigma_arcsec``), recompute each run's draw from its seed (the vehicle block's
generator, ``PCG64([vehicle seed, 1])``, in units of its sigma) and print, per axis (north = xi,
east = eta): the draws' RMS, the final error over the filter's sigma (RMS), their correlation, and
the RMS of what is left after the draw.  A filter whose only unestimated error is the deflection
consider state shows a correlation near 1 and a small residual: the ensemble's std/sigma is then the
sample RMS of the draws, not a filter inconsistency.
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path

import numpy as np

from orchestrator.scenario import component_seeds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", type=Path)
    a = ap.parse_args()
    rows = []
    for js in sorted(glob.glob(str(a.study / "runs" / "*.json"))):
        s = json.loads(Path(js).read_text())
        f = s["final"]
        draw = np.random.Generator(np.random.PCG64([component_seeds(int(s["seed"]))["vehicle"], 1])).standard_normal(2)
        rows.append((*draw, f["error_north_m"] / f["sigma_north_m"], f["error_east_m"] / f["sigma_east_m"]))
    x = np.array(rows)
    print(f"{a.study}: {len(x)} runs")
    for k, axis in enumerate(("north (xi)", "east (eta)")):
        d, z = x[:, k], x[:, 2 + k]
        c = float(np.corrcoef(d, z)[0, 1])
        resid = z - np.sign(c) * d
        print(f"  {axis}: draws RMS {np.sqrt(np.mean(d**2)):.2f}, error/sigma RMS {np.sqrt(np.mean(z**2)):.2f}, "
              f"correlation {c:+.3f}, residual RMS {np.sqrt(np.mean(resid**2)):.2f}")


if __name__ == "__main__":
    main()
