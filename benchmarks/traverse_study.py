"""A traverse with star fixes against dead reckoning alone (issue 10).

    python benchmarks/traverse_study.py [--scenario mars_traverse_ln100s] [--duration-s S]
        [--out DIR] [--every-m 250] [--speed-only]

Runs the scenario twice, in-process: as it is (IMU, odometer, altimeter and stars) and as a
dead-reckoning baseline (``[ekf] use_stars = false``; the start position known to 1 m, as after a
fix, so that the baseline's error is what it accumulates).  With ``--speed-only``, a third run: the
baseline with the odometer as the scalar speed of eq. 11 (``odometer_body_update = false``: no
non-holonomic constraints).  Prints, every ``--every-m`` metres driven, the horizontal error and
1-sigma of each and the baselines' errors as a percentage of the distance; then each run's
update counts.  Each run's directory (timeseries.csv, summary.json, error_vs_distance.png) is kept
under ``--out`` (default results/traverse-<scenario>), with error_vs_distance.png of all the runs.
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np

from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario, parse_scenario
from orchestrator.traverse import distance_table, plot_study


def dead_reckoning(scn, speed_only: bool = False):
    """The scenario without stars, its start position known to 1 m (and, ``speed_only``, the
    odometer as the scalar speed of eq. 11)."""
    data = scn.as_dict()
    data["scenario"]["name"] = scn.name + ("_dead_reckoning_speed" if speed_only else "_dead_reckoning")
    data["ekf"] = {**data.get("ekf", {}), "use_stars": False, "init_sigma_north_m": 1.0, "init_sigma_east_m": 1.0}
    if speed_only:
        data["ekf"]["odometer_body_update"] = False
    data = {k: v for k, v in data.items() if v or k in ("scenario",)}
    return parse_scenario(copy.deepcopy(data), data["scenario"]["name"], scn.source)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="mars_traverse_ln100s")
    ap.add_argument("--duration-s", type=float, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--every-m", type=float, default=250.0)
    ap.add_argument("--speed-only", action="store_true", help="also the eq. 11 dead-reckoning baseline")
    a = ap.parse_args()
    out = a.out or Path("results") / f"traverse-{a.scenario}"
    scn = load_scenario(a.scenario).with_overrides(duration_s=a.duration_s)
    runs = {"stars": run_scenario(scn, out / "stars", backend="inprocess"),
            "dead reckoning": run_scenario(dead_reckoning(scn), out / "dead_reckoning", backend="inprocess")}
    if a.speed_only:
        runs["DR eq. 11"] = run_scenario(dead_reckoning(scn, True), out / "dead_reckoning_speed", backend="inprocess")
    dist = runs["stars"].table["distance_true_m"]
    marks = np.arange(a.every_m, float(dist[-1]) + 1e-6, a.every_m)
    rows = {k: distance_table(r.table, marks) for k, r in runs.items()}
    print(f"{scn.name}: {float(dist[-1]):.0f} m in {float(runs['stars'].table['time_s'][-1]):.0f} s, seed {scn.seed}")
    head = f"{'distance m':>10} {'stars err m':>11} {'stars 1s m':>10} {'DR err m':>9} {'DR 1s m':>8} {'DR % dist':>9}"
    if a.speed_only:
        head += f" {'eq11 err m':>10} {'eq11 1s m':>9} {'eq11 %':>7}"
    print(head)
    for k, (s, d) in enumerate(zip(rows["stars"], rows["dead reckoning"])):
        line = (f"{s['distance_m']:10.0f} {s['error_horizontal_m']:11.1f} {s['sigma_horizontal_m']:10.1f} "
                f"{d['error_horizontal_m']:9.2f} {d['sigma_horizontal_m']:8.2f} "
                f"{100 * d['error_horizontal_m'] / d['distance_m']:9.3f}")
        if a.speed_only and k < len(rows["DR eq. 11"]):
            e = rows["DR eq. 11"][k]
            line += (f" {e['error_horizontal_m']:10.1f} {e['sigma_horizontal_m']:9.1f} "
                     f"{100 * e['error_horizontal_m'] / e['distance_m']:7.2f}")
        print(line)
    for k, r in runs.items():
        f = r.summary["final"]
        print(f"  {k}: final error {f['error_horizontal_m']:.1f} m, 1-sigma {f['sigma_horizontal_m']:.1f} m "
              f"(N {f['error_north_m']:+.1f}/{f['sigma_north_m']:.1f}, E {f['error_east_m']:+.1f}/"
              f"{f['sigma_east_m']:.1f}, NEES {f['nees_pos']:.2f}); odometer updates {f.get('n_speed_accepted')} "
              f"accepted, {f.get('n_speed_rejected')} rejected; zupt {f.get('n_zupt_accepted')} accepted, "
              f"{f.get('n_zupt_rejected')} rejected; stars "
              f"{f.get('n_star_accepted')} accepted; frames blurred {f.get('n_frames_blurred')}")
    plot_study(out / "error_vs_distance.png", {k: r.table for k, r in runs.items()},
               f"{scn.name}, seed {scn.seed}: stars against dead reckoning")
    print(f"  runs: {out} (error_vs_distance.png: all runs)")


if __name__ == "__main__":
    main()
