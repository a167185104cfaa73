"""The fault table: a Monte Carlo per fault kind on mars_ln100s, and how the filter survives it.

    python benchmarks/fault_table.py [--runs 20] [--duration-s 1000] [--workers 2] [--kinds saturation,stuck]

Each run is mars_ln100s (in-process backend) with one scheduled fault
(:data:`FAULTS`, applied inside the sensor blocks, :mod:`sains.faults`) and
seeds 1..N.  Per kind the table gives: the runs that survive (complete, and
``filter_ok = 1`` at the end), the mean and largest final position NEES, the
runs whose final NEES is below the chi-square(3) 99.9 % point (16.27), the mean
number of recoveries, and the median and largest time back inside 3 sigma
after the fault (``summary.json`` ``faults``; runs that never left count 0).
The issue's five must-survive faults are marked ``*``; the script exits with
status 1 when one of those runs ends inconsistent or unhealthy.
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.stats import chi2

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from orchestrator.scenario import SCENARIO_DIR, parse_scenario  # noqa: E402

#: chi-square(3) 99.9 % point: a final position NEES above it is inconsistent
NEES_999 = float(chi2.ppf(0.999, 3))

#: kind -> (the fault, must survive): the issue's five first
FAULTS = {
    "saturation": ({"component": "accelerometer", "kind": "saturation", "start_s": 300.0, "duration_s": 10.0,
                    "magnitude": 2.0}, True),
    "stuck": ({"component": "gyro", "kind": "stuck", "start_s": 300.0, "duration_s": 10.0, "magnitude": 0.0}, True),
    "outage": ({"component": "star_sensor", "kind": "outage", "start_s": 200.0, "duration_s": 600.0}, True),
    "misidentification": ({"component": "star_sensor", "kind": "misidentification", "start_s": 0.0,
                           "rate": 0.01}, True),
    "time_tag_jump": ({"component": "star_sensor", "kind": "time_tag_jump", "start_s": 300.0, "magnitude": 0.1},
                      True),
    "bias_step": ({"component": "accelerometer", "kind": "bias_step", "start_s": 300.0, "duration_s": 10.0,
                   "magnitude": 0.01}, False),
    "scale_step": ({"component": "gyro", "kind": "scale_step", "start_s": 300.0, "duration_s": 10.0,
                    "magnitude": 0.01}, False),
    "outliers": ({"component": "altimeter", "kind": "outliers", "start_s": 0.0, "rate": 0.05,
                  "magnitude": 100.0}, False),
    "nan": ({"component": "gyro", "kind": "nan", "start_s": 300.0, "duration_s": 1.0}, False),
}


def scenario(kind: str, seed: int, duration_s: float):
    data = tomllib.loads((SCENARIO_DIR / "mars_ln100s.toml").read_text())
    data["faults"] = [FAULTS[kind][0]]
    data["scenario"]["name"] = f"mars_ln100s_{kind}"
    return parse_scenario(data, data["scenario"]["name"], "benchmarks/fault_table.py").with_overrides(
        seed=seed, duration_s=duration_s)


def one(args) -> dict:
    kind, seed, duration_s = args
    from orchestrator.run import run_scenario

    res = run_scenario(scenario(kind, seed, duration_s), None, backend="inprocess", write=False, plot=False)
    s = res.summary
    f = s["final"]
    resp = s["faults"][0]
    return {"kind": kind, "seed": seed, "completed": s["completed"], "filter_ok": f.get("filter_ok", 0),
            "nees": f.get("nees_pos", float("nan")),
            "recoveries": sum(v or 0 for v in resp["recoveries"].values()),
            "back_s": resp["time_back_inside_3sigma_s"], "left": resp["left_3sigma"]}


def table(rows: list[dict], kinds, n: int) -> tuple[str, bool]:
    lines = ["| fault | component, schedule | survive | final NEES mean / max | NEES < 16.27 | recoveries (mean) "
             "| time back in 3σ median / max (s) |", "|---|---|---|---|---|---|---|"]
    ok_all = True
    for kind in kinds:
        rs = [r for r in rows if r["kind"] == kind]
        fault, must = FAULTS[kind]
        surv = sum(1 for r in rs if r["completed"] and r["filter_ok"])
        nees = np.array([r["nees"] for r in rs], dtype=float)
        cons = int(np.sum(nees < NEES_999))
        backs = [r["back_s"] for r in rs]
        never = sum(1 for b in backs if b is None)
        bk = np.array([b for b in backs if b is not None], dtype=float)
        sched = ", ".join(f"{k} {v:g}" for k, v in fault.items() if k not in ("component", "kind"))
        back = (f"{np.median(bk):.0f} / {bk.max():.0f}" if len(bk) else "-") + (f" ({never} never)" if never else "")
        lines.append(f"| {kind}{' *' if must else ''} | {fault['component']}: {sched} | {surv}/{len(rs)} | "
                     f"{np.nanmean(nees):.2f} / {np.nanmax(nees):.2f} | {cons}/{len(rs)} | "
                     f"{np.mean([r['recoveries'] for r in rs]):.1f} | {back} |")
        if must and (surv < len(rs) or cons < len(rs)):
            ok_all = False
    return "\n".join(lines), ok_all


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--kinds", default=",".join(FAULTS))
    a = ap.parse_args()
    kinds = [k for k in a.kinds.split(",") if k]
    for k in kinds:
        if k not in FAULTS:
            ap.error(f"--kinds: {k!r} is not one of " + ", ".join(FAULTS))
    jobs = [(k, seed, a.duration_s) for k in kinds for seed in range(1, a.runs + 1)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as ex:
        rows = list(ex.map(one, jobs))
    text, ok = table(rows, kinds, a.runs)
    print(f"mars_ln100s, {a.runs} runs per fault (seeds 1..{a.runs}), {a.duration_s:g} s, in-process; "
          f"{time.perf_counter() - t0:.0f} s wall with {a.workers} workers")
    print(text)
    print("* must survive (issue 12): every run complete with filter_ok = 1 and final NEES < "
          f"{NEES_999:.2f}: {'yes' if ok else 'NO'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
