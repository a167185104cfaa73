"""Monte Carlo throughput on a local Dask cluster: 1 worker against 2, and a full study.

    python benchmarks/bench_montecarlo.py [--runs 10] [--duration-s 500] [--full]

Each study's wall time includes the cluster start-up and the FMU build check.
``--full`` also times the 100-run, 1000 s study of mars_ln100s (the issue's goal: 10 min).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from orchestrator.montecarlo import run_study
from orchestrator.run import fmu_sources
from orchestrator.scenario import load_scenario


def study(n: int, duration_s: float, workers: int, scenario: str = "mars_ln100s") -> tuple[float, dict]:
    with tempfile.TemporaryDirectory(prefix="sains-mc-") as tmp:
        t0 = time.perf_counter()
        mc = run_study(scenario, n, Path(tmp) / "study", workers=workers, duration_s=duration_s)
        return time.perf_counter() - t0, mc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--duration-s", type=float, default=500.0)
    ap.add_argument("--full", action="store_true")
    a = ap.parse_args()
    fmu_sources(load_scenario("mars_ln100s"))  # build outside the timing
    w1, _ = study(a.runs, a.duration_s, 1)
    w2, _ = study(a.runs, a.duration_s, 2)
    print(f"{a.runs} runs of mars_ln100s, {a.duration_s:g} s each, FMU backend")
    print(f"  1 worker : {w1:6.1f} s, {a.runs / w1 * 60:5.1f} runs/min")
    print(f"  2 workers: {w2:6.1f} s, {a.runs / w2 * 60:5.1f} runs/min")
    print(f"  speed-up 2 vs 1 workers: {w1 / w2:.2f}x")
    if a.full:
        w, mc = study(100, 1000.0, 2)
        print(f"100 runs x 1000 s, 2 workers: {w:.0f} s ({w / 60:.1f} min); ANEES {mc['anees']:.3f} "
              f"in [{mc['anees_95_lower']:.3f}, {mc['anees_95_upper']:.3f}]")


if __name__ == "__main__":
    main()
