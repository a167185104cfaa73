"""Monte Carlo throughput on a local Dask cluster: 1 worker against 2, and a full study.

    python benchmarks/bench_montecarlo.py [--runs 10] [--duration-s 500] [--full]

Each study's wall time includes the cluster start-up and the FMU build check (the FMUs
are built beforehand).  Printed per study: the wall time, runs per minute, the mean run-loop
time of a run and the mean set-up time per run on a worker (task time minus run loop: the
scenario, six FMU instantiations, initialisation, the summary), and the parallel efficiency
``T1 / (2 T2)`` from 1 to 2 workers.  ``--full`` also times the 100-run, 1000 s study of
mars_ln100s (the issue's goal: <= 120 s on 2 workers).  The load average is printed: on a
machine whose two cores are shared, the efficiency says more about the neighbours than the code.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from orchestrator.montecarlo import run_study
from orchestrator.run import fmu_sources
from orchestrator.scenario import load_scenario


def study(n: int, duration_s: float, workers: int, scenario: str = "mars_ln100s") -> tuple[float, dict, dict]:
    with tempfile.TemporaryDirectory(prefix="sains-mc-") as tmp:
        t0 = time.perf_counter()
        mc = run_study(scenario, n, Path(tmp) / "study", workers=workers, duration_s=duration_s)
        wall = time.perf_counter() - t0
        runs = [json.loads(p.read_text()) for p in sorted((Path(tmp) / "study" / "runs").glob("*.json"))]
    loop = statistics.mean(r["wall_s"] for r in runs)
    setup = statistics.mean(r["task_wall_s"] - r["wall_s"] for r in runs)
    first = max(r["task_wall_s"] - r["wall_s"] for r in runs)
    return wall, mc, {"loop": loop, "setup": setup, "first": first}


def line(label: str, n: int, w: float, per: dict) -> str:
    return (f"  {label}: {w:6.1f} s, {n / w * 60:5.1f} runs/min; per run: run loop {per['loop']:5.2f} s, "
            f"set-up {per['setup']:4.2f} s (largest {per['first']:4.2f} s: a worker's first run, its imports)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--duration-s", type=float, default=500.0)
    ap.add_argument("--full", action="store_true")
    a = ap.parse_args()
    fmu_sources(load_scenario("mars_ln100s"))  # build outside the timing
    load0 = os.getloadavg()[0]
    w1, _, p1 = study(a.runs, a.duration_s, 1)
    w2, _, p2 = study(a.runs, a.duration_s, 2)
    print(f"{a.runs} runs of mars_ln100s, {a.duration_s:g} s each, FMU backend; {os.cpu_count()} cores, "
          f"load average {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    print(line("1 worker ", a.runs, w1, p1))
    print(line("2 workers", a.runs, w2, p2))
    print(f"  speed-up 2 vs 1 workers: {w1 / w2:.2f}x, parallel efficiency {w1 / (2 * w2):.0%}")
    if a.full:
        load0 = os.getloadavg()[0]
        w, mc, p = study(100, 1000.0, 2)
        print(f"100 runs x 1000 s, 2 workers: {w:.0f} s ({w / 60:.1f} min); ANEES {mc['anees']:.3f} "
              f"in [{mc['anees_95_lower']:.3f}, {mc['anees_95_upper']:.3f}]; load average {load0:.2f} -> "
              f"{os.getloadavg()[0]:.2f}")
        print(line("2 workers", 100, w, p))


if __name__ == "__main__":
    main()
