"""Wall time of a full scenario run (default: mars_mimu, 1000 s, 100 Hz IMU, 10 Hz navigation).

    python benchmarks/bench_run.py [--scenario mars_mimu] [--repeat 3] [--backend inprocess]

Prints the median wall time, the real-time factor and the time per
communication step.  One process, one core.
"""

from __future__ import annotations

import argparse
import statistics
import time

from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="mars_mimu")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--backend", default="inprocess")
    a = ap.parse_args()
    scn = load_scenario(a.scenario).with_overrides(duration_s=a.duration_s)
    run_scenario(scn.with_overrides(duration_s=1.0), None, write=False, plot=False)  # warm caches
    walls = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        res = run_scenario(scn, None, backend=a.backend, write=False, plot=False)
        walls.append(time.perf_counter() - t0)
    w = statistics.median(walls)
    sub = res.summary["substeps"]
    steps = round(a.duration_s / res.summary["communication_step_s"])
    print(f"{a.scenario} {a.backend}: {a.duration_s:g} s simulated, {steps} communication steps of "
          f"{res.summary['communication_step_s']:g} s ({sub} x {scn['scenario']['step_size_s']:g} s), "
          f"IMU {scn['imu']['sample_rate_hz']:g} Hz")
    print(f"  wall time median {w:.2f} s over {a.repeat} runs (all: {', '.join(f'{x:.2f}' for x in walls)})")
    print(f"  real-time factor {a.duration_s / w:.0f}x, {1e6 * w / steps:.0f} us per communication step")
    print(f"  final sigma_horizontal_m {res.summary['final']['sigma_horizontal_m']:.1f}")


if __name__ == "__main__":
    main()
