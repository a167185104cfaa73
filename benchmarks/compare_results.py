"""How far the results of this source tree are from another's: the bound on a reordering of arithmetic.

    python benchmarks/compare_results.py --baseline /path/to/other/checkout [--backend inprocess]

Each scenario below is run in both trees (a fresh interpreter each, ``orchestrate ... --no-plot``) and
the two ``timeseries.csv`` compared row by row:

* ``sigma``: the largest relative change of the 1-sigma position (north, east, up) at any time;
* ``position``: the largest change of the estimated position (latitude, longitude, height turned into
  metres on the body), in metres and relative to the body's radius (the position is measured from its
  centre);
* ``error``: the largest change of the position error (north, east, up), in metres and relative to the
  error's own largest size in the run;
* whether the files are byte-identical.

A reordering of sums (a batched matrix product in place of one product per star, a closed form in
place of a product of matrices) moves the last bits; the filter carries them on, so the changes
grow to what the table shows and then stay there.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]

#: (scenario, extra arguments): the stationary paper cases of both bodies, an indexed case with
#: the realistic truth, a traverse with its stops and legs
CASES = (("mars_mimu", ()), ("mars_ln100s", ()), ("moon_mimu", ()), ("moon_ln100s", ()),
         ("mars_mimu_indexed_gmm3", ("--duration-s", "1200")),
         ("mars_traverse_ln100s", ("--duration-s", "3000")))


def _run(tree: Path, scenario: str, extra, backend: str, out: Path) -> Path:
    env = dict(os.environ, PYTHONPATH=str(tree))
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", scenario, *extra, "--backend", backend,
                          "--no-plot", "--out", str(out)], cwd=str(out.parent), env=env, capture_output=True,
                         text=True)
    if res.returncode:
        raise SystemExit(f"{tree} {scenario}: run failed (rc {res.returncode}):\n{res.stderr[-2000:]}")
    return out / "timeseries.csv"


def _table(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], np.array([[float(x) if x else math.nan for x in r] for r in rows[1:]])
    return {h: body[:, j] for j, h in enumerate(head)}


def compare(a: dict, b: dict, radius_m: float) -> dict:
    sig = max(float(np.nanmax(np.abs(a[c] - b[c]) / np.abs(a[c]))) for c in
              ("sigma_north_m", "sigma_east_m", "sigma_up_m"))
    dn = (a["lat_rad"] - b["lat_rad"]) * radius_m
    de = (a["lon_rad"] - b["lon_rad"]) * radius_m * np.cos(a["lat_rad"])
    dpos = float(np.nanmax(np.sqrt(dn ** 2 + de ** 2 + (a["h_m"] - b["h_m"]) ** 2)))
    derr = max(float(np.nanmax(np.abs(a[c] - b[c]))) for c in ("error_north_m", "error_east_m", "error_up_m"))
    scale = max(float(np.nanmax(np.abs(a[c]))) for c in ("error_north_m", "error_east_m", "error_up_m"))
    return {"sigma": sig, "position_m": dpos, "position_rel": dpos / radius_m, "error_m": derr,
            "error_rel": derr / scale}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--baseline", type=Path, required=True, help="the other source tree")
    ap.add_argument("--backend", default="inprocess", choices=("inprocess", "fmu"))
    a = ap.parse_args()
    from sains.bodies import get_body

    print(f"this tree against {a.baseline} ({a.backend}); largest change at any time of the run")
    print(f"  {'scenario':24s} {'sigma (rel)':>11s} {'position m':>11s} {'(of radius)':>11s} "
          f"{'error m':>9s} {'(of error)':>10s}  identical")
    worst = {"sigma": 0.0, "position_rel": 0.0, "error_rel": 0.0}
    with tempfile.TemporaryDirectory(prefix="sains-compare-") as tmp:
        for scenario, extra in CASES:
            paths = []
            for k, tree in enumerate((HERE, a.baseline.resolve())):
                work = Path(tmp) / f"{scenario}-{k}"
                work.mkdir()
                paths.append(_run(tree, scenario, extra, a.backend, work / "out"))
            same = paths[0].read_bytes() == paths[1].read_bytes()
            ta, tb = _table(paths[1]), _table(paths[0])
            body = get_body("moon" if scenario.startswith("moon") else "mars")
            c = compare(ta, tb, body.a_m)
            for key in worst:
                worst[key] = max(worst[key], c[key])
            print(f"  {scenario:24s} {c['sigma']:11.1e} {c['position_m']:11.1e} {c['position_rel']:11.1e} "
                  f"{c['error_m']:9.1e} {c['error_rel']:10.1e}  {'yes' if same else 'no'}")
    print(f"  worst: sigma {worst['sigma']:.1e} relative, position {worst['position_rel']:.1e} of the radius, "
          f"position error {worst['error_rel']:.1e} of its size")


if __name__ == "__main__":
    main()
