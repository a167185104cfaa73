"""What an independent world costs: each paper case against its realistic twin, in one run.

    python benchmarks/bench_truth_cost.py [--duration-s 1000] [--repeats 3]

The twin evaluates GMM-3 at degree 120 (LP165P at 165) for the vehicle, draws the catalogue
errors and builds a perturbed almanac for the star camera, and works out the filter's "auto"
sigmas.  Goal: a twin costs at most 1.2x its paper-mode case (whole run, in-process backend,
median of the repeats, the set-up included).
"""

from __future__ import annotations

import argparse
import statistics
import time

from orchestrator.cases import paper_cases
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario


def wall(name: str, duration_s: float) -> float:
    t0 = time.perf_counter()
    run_scenario(load_scenario(name).with_overrides(duration_s=duration_s), None, backend="inprocess",
                 plot=False, write=False)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    wall("mars_ln100s", 10.0)  # warm the caches (catalogue, fields) outside the timing
    print(f"{'case':26s} {'paper mode':>10s} {'realistic':>10s} {'ratio':>6s}")
    for case in paper_cases():
        p = statistics.median(wall(case.name, a.duration_s) for _ in range(a.repeats))
        r = statistics.median(wall(case.name + "_realistic", a.duration_s) for _ in range(a.repeats))
        print(f"{case.name:26s} {p:9.2f}s {r:9.2f}s {r / p:6.2f}", flush=True)


if __name__ == "__main__":
    main()
