"""Monte Carlo throughput on a local Dask cluster: 1 worker against 2, and a full study.

    python benchmarks/bench_montecarlo.py [--runs 10] [--duration-s 500] [--pairs 1] [--whole-process] [--full]
    python benchmarks/bench_montecarlo.py --idle

Each study's wall time includes the cluster start-up and the FMU build check (the FMUs
are built beforehand).  Printed per study: the wall time, runs per minute, the mean run-loop
time of a run and the mean set-up time per run on a worker (task time minus run loop: the
scenario, six FMU instantiations, initialisation, the summary), and the parallel efficiency
``T1 / (2 T2)`` from 1 to 2 workers.  ``--full`` also times the 100-run, 1000 s study of
mars_ln100s (the issue's goal: <= 120 s on 2 workers).  The load average is printed: on a
machine whose two cores are shared, the efficiency says more about the neighbours than the code.

``--pairs K`` times K pairs of studies, 1 worker and 2 in turn (the order alternating from pair to
pair), and prints each pair's efficiency, their median and the efficiency of the median wall times;
the run loop's growth from 1 to 2 workers (both vCPUs busy) bounds the efficiency at 1 / (1 + growth)
whatever the code does.  ``--whole-process`` times the command itself,
``orchestrate mars_ln100s --monte-carlo N --workers W --duration-s D`` (the interpreter's start, the
imports, the summary and its figures included), as the issue states its goal.

``--idle`` measures what a local cluster of two workers costs while it waits: the CPU time of this
process and its children over 10 s, for the cluster the studies use (``orchestrator.dask_cluster``:
its housekeeping intervals) and for one with distributed's defaults (the profiler off in both).
On two vCPUs that time is taken from the runs when both workers work.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fmus.build import build_dir
from orchestrator.fmu_backend import _unzip_root
from orchestrator.montecarlo import run_study
from orchestrator.run import fmu_sources
from orchestrator.scenario import load_scenario


def per_run(runs: list[dict]) -> dict:
    """From a study's run records: the mean run loop, the mean set-up on a worker (task time minus run
    loop) and the largest set-up (a worker's first run, its imports)."""
    setups = [r["task_wall_s"] - r["wall_s"] for r in runs]
    return {"loop": statistics.mean(r["wall_s"] for r in runs), "setup": statistics.mean(setups),
            "first": max(setups)}


def study(n: int, duration_s: float, workers: int, scenario: str = "mars_ln100s") -> tuple[float, dict, dict]:
    with tempfile.TemporaryDirectory(prefix="sains-mc-") as tmp:
        t0 = time.perf_counter()
        mc = run_study(scenario, n, Path(tmp) / "study", workers=workers, duration_s=duration_s)
        wall = time.perf_counter() - t0
        runs = [json.loads(p.read_text()) for p in sorted((Path(tmp) / "study" / "runs").glob("*.json"))]
    return wall, mc, per_run(runs)


def whole_process(n: int, duration_s: float, workers: int, scenario: str = "mars_ln100s") -> tuple[float, dict, dict]:
    """The study as the command runs it, timed from outside; the per-run figures from its runs' records."""
    with tempfile.TemporaryDirectory(prefix="sains-mc-") as tmp:
        out = Path(tmp) / "study"
        t0 = time.perf_counter()
        # the FMUs this process built (build_dir and the unzip root are relative to the working directory)
        env = {**os.environ, "SAINS_BUILD_DIR": str(build_dir().resolve()), "SAINS_UNZIP_DIR": str(_unzip_root().resolve())}
        subprocess.run([sys.executable, "-m", "orchestrator.cli", scenario, "--monte-carlo", str(n), "--workers",
                        str(workers), "--duration-s", f"{duration_s:g}", "--out", str(out)], check=True,
                       stdout=subprocess.DEVNULL, cwd=tmp, env=env)
        wall = time.perf_counter() - t0
        mc = json.loads((out / "montecarlo.json").read_text())
        runs = [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))]
    return wall, mc, per_run(runs)


def idle_share(quiet: bool, seconds: float = 10.0) -> float:
    """Percent of a core a waiting two-worker LocalCluster takes (this process and its children)."""
    import psutil

    import orchestrator.dask_cluster as dc

    saved = dc.LOCAL_QUIET, dc.LOCAL_NO_DASHBOARD
    if not quiet:  # the studies' cluster with distributed's intervals, the profiler off as in both
        dc.LOCAL_QUIET, dc.LOCAL_NO_DASHBOARD = {}, {"distributed.worker.profile.enabled": False}
    try:
        client, cluster = dc.connect(None, 2)
    finally:
        dc.LOCAL_QUIET, dc.LOCAL_NO_DASHBOARD = saved
    try:
        time.sleep(2.0)  # past the start
        me = psutil.Process()

        def cpu() -> float:
            total = 0.0
            for p in [me, *me.children(recursive=True)]:
                try:
                    t = p.cpu_times()
                    total += t.user + t.system
                except psutil.Error:
                    pass
            return total

        c0 = cpu()
        time.sleep(seconds)
        return 100.0 * (cpu() - c0) / seconds
    finally:
        client.close()
        cluster.close()


def line(label: str, n: int, w: float, per: dict) -> str:
    return (f"  {label}: {w:6.1f} s, {n / w * 60:5.1f} runs/min; per run: run loop {per['loop']:5.2f} s, "
            f"set-up {per['setup']:4.2f} s (largest {per['first']:4.2f} s: a worker's first run, its imports)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--duration-s", type=float, default=500.0)
    ap.add_argument("--pairs", type=int, default=1)
    ap.add_argument("--whole-process", action="store_true")
    ap.add_argument("--full", action="store_true")
    ap.add_argument("--idle", action="store_true")
    a = ap.parse_args()
    if a.idle:
        for _ in range(2):
            for quiet in (False, True):
                label = "this project's intervals" if quiet else "distributed's defaults  "
                print(f"idle local cluster, 2 workers, {label}: {idle_share(quiet):4.1f} % of a core")
        return
    fmu_sources(load_scenario("mars_ln100s"))  # build outside the timing
    timed = whole_process if a.whole_process else study
    load0 = os.getloadavg()[0]
    pairs = []
    for k in range(a.pairs):
        got = {}
        for w in ((1, 2) if k % 2 == 0 else (2, 1)):
            got[w] = timed(a.runs, a.duration_s, w)
        pairs.append(got)
    how = "whole process (the command)" if a.whole_process else "run_study in this process"
    print(f"{a.runs} runs of mars_ln100s, {a.duration_s:g} s each, FMU backend, {how}; {os.cpu_count()} cores, "
          f"load average {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    for k, got in enumerate(pairs):
        (w1, _, p1), (w2, _, p2) = got[1], got[2]
        if a.pairs > 1:
            print(f" pair {k + 1} ({'1 then 2' if k % 2 == 0 else '2 then 1'} workers):")
        print(line("1 worker ", a.runs, w1, p1))
        print(line("2 workers", a.runs, w2, p2))
        print(f"  speed-up 2 vs 1 workers: {w1 / w2:.2f}x, parallel efficiency {w1 / (2 * w2):.0%}; run loop "
              f"{p2['loop'] / p1['loop'] - 1:+.0%} with two workers (cap 1 / (1 + growth) = "
              f"{min(1.0, p1['loop'] / p2['loop']):.0%})")
    if a.pairs > 1:
        eff = [got[1][0] / (2 * got[2][0]) for got in pairs]
        m1, m2 = (statistics.median(got[w][0] for got in pairs) for w in (1, 2))
        print(f" {a.pairs} pairs: efficiency median {statistics.median(eff):.0%} ({min(eff):.0%}-{max(eff):.0%}); "
              f"median wall times {m1:.2f} / {m2:.2f} s, efficiency {m1 / (2 * m2):.0%}")
    if a.full:
        load0 = os.getloadavg()[0]
        w, mc, p = study(100, 1000.0, 2)
        print(f"100 runs x 1000 s, 2 workers: {w:.0f} s ({w / 60:.1f} min); ANEES {mc['anees']:.3f} "
              f"in [{mc['anees_95_lower']:.3f}, {mc['anees_95_upper']:.3f}]; load average {load0:.2f} -> "
              f"{os.getloadavg()[0]:.2f}")
        print(line("2 workers", 100, w, p))


if __name__ == "__main__":
    main()
