"""Sub-steps alone: the same scenario with one step of ``step_size_s`` per communication step and with
``substeps`` of them, in one process, interleaved; the run-loop times and the largest difference of
any recorded value (zero: the results are those of single steps, bit for bit).

    python benchmarks/bench_substeps.py [--scenario mars_mimu] [--duration-s 1000] [--repeat 3]
                                        [--backend inprocess|fmu]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from orchestrator.run import ScenarioRun, fmu_sources
from orchestrator.scenario import load_scenario, run_substeps


def _run(scn, backend: str, substeps: int) -> tuple[float, dict]:
    run = ScenarioRun(scn, None, backend=backend, write=False, plot=False, substeps=substeps).start()
    t0 = time.perf_counter()
    run.advance()
    wall = time.perf_counter() - t0
    return wall, run.finish().table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="mars_mimu")
    ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--backend", default="inprocess", choices=("inprocess", "fmu"))
    a = ap.parse_args()
    scn = load_scenario(a.scenario).with_overrides(duration_s=a.duration_s)
    n = run_substeps(scn)
    if a.backend == "fmu":
        fmu_sources(scn)  # built before the clock starts
    load0 = os.getloadavg()[0]
    walls: dict[int, list[float]] = {1: [], n: []}
    tables: dict[int, dict] = {}
    for _ in range(a.repeat):
        for k in (1, n):
            w, tables[k] = _run(scn, a.backend, k)
            walls[k].append(w)
    worst = 0.0
    for col, x in tables[1].items():
        x, y = np.asarray(x, dtype=float), np.asarray(tables[n][col], dtype=float)
        d = np.abs(x - y)
        worst = max(worst, float(np.nanmax(d)) if d.size else 0.0)
    dt = scn["scenario"]["step_size_s"]
    print(f"{a.scenario}, {a.duration_s:g} s, backend {a.backend}; median of {a.repeat} interleaved runs; "
          f"{os.cpu_count()} cores, load average {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    for k in (1, n):
        m = statistics.median(walls[k])
        print(f"  substeps {k:2d} (communication step {k * dt:g} s): run loop {m:6.2f} s "
              f"(real-time factor {a.duration_s / m:5.0f}x)")
    print(f"  speed-up {statistics.median(walls[1]) / statistics.median(walls[n]):.2f}x; largest difference of any "
          f"recorded value: {worst:g}")


if __name__ == "__main__":
    main()
