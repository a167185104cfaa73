"""The realistic site table: what a stationary LN-100S SAINS achieves where gravity is real.

    python benchmarks/truth_sites.py [--duration-s 1000] [--degrees 5 20 60 120]

For each site and each filter degree: the world is the body's complete field (GMM-3 degree 120,
LP165P degree 165), IAU 2015 / DE421 rotation, catalogue and time-tag errors; the filter uses
the same field truncated at the given degree and carries its omitted deflection ("auto").
Printed per row: the final horizontal 1-sigma, the horizontal error and the position NEES of
the geodetic solution, then the same for the astronomic solution (stars plus the sensed
vertical, which the deflection does not enter).  One seeded run per row (seed 1).
"""

from __future__ import annotations

import argparse
import math

from orchestrator.run import run_scenario
from orchestrator.scenario import parse_scenario

SITES = {
    "mars": [("0N 0E", 0.0, 0.0), ("Gale", -4.5, 137.4), ("Jezero", 18.4, 77.5),
             ("Olympus Mons", 18.65, 226.2), ("Hellas", -42.4, 70.5)],
    "moon": [("0N 0E", 0.0, 0.0), ("Apollo 11", 0.67, 23.47), ("85S", -85.0, 0.0)],
}
FIELD = {"mars": ("gmm3", 120), "moon": ("lp165p", 165)}


def row(body: str, lat: float, lon: float, degree: int, duration_s: float) -> dict:
    field, n_max = FIELD[body]
    d = {"scenario": {"name": f"{body}_site", "body": body, "imu_grade": "ln100s", "duration_s": duration_s},
         "site": {"lat_deg": lat, "lon_deg": lon},
         "truth": {"gravity_field": field, "gravity_degree": n_max},
         "ekf": {"gravity_field": field, "gravity_degree": degree}}
    f = run_scenario(parse_scenario(d, "site", "benchmark"), None, backend="inprocess", plot=False,
                     write=False).summary["final"]
    f["astro_sigma_h_m"] = math.hypot(f["sigma_astro_north_m"], f["sigma_astro_east_m"])
    f["astro_error_h_m"] = math.hypot(f["astro_error_north_m"], f["astro_error_east_m"])
    f["astro_nees_h"] = (f["astro_error_north_m"] / f["sigma_astro_north_m"]) ** 2 + (
        f["astro_error_east_m"] / f["sigma_astro_east_m"]) ** 2
    return f


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--degrees", type=int, nargs="+", default=[5, 20, 60, 120])
    a = ap.parse_args()
    print("| body | site | filter degree | sigma_H | error_H | NEES (3 dof) | astro sigma_H | astro error_H | "
          "astro NEES (2 dof) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for body, sites in SITES.items():
        for name, lat, lon in sites:
            for deg in a.degrees:
                deg = FIELD[body][1] if deg >= 120 else deg  # "120 or the field's maximum"
                f = row(body, lat, lon, deg, a.duration_s)
                print(f"| {body} | {name} | {deg} | {f['sigma_horizontal_m']:.0f} m | "
                      f"{f['error_horizontal_m']:.0f} m | {f['nees_pos']:.2f} | {f['astro_sigma_h_m']:.0f} m | "
                      f"{f['astro_error_h_m']:.0f} m | {f['astro_nees_h']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
