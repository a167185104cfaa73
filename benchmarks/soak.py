"""Soak: 24 h of simulated time, resident memory sampled every simulated hour (issues 12 and 13).

    python benchmarks/soak.py [--scenario mars_ln100s] [--hours 24] [--backend inprocess|fmu] [--plot]
                              [--budget]

One written run (``ScenarioRun`` with an output directory in a temporary directory, as
``orchestrate SCENARIO --out DIR`` runs it: the time series streamed to ``timeseries.csv``), in this
process.  At the first record of each simulated hour the resident set of this process is read
(``VmRSS`` of ``/proc/self/status``; with the FMU backend the FMUs run in this process too), with the
rows the recorder holds and the size of the CSV written so far.  After the run (and its figure, with
``--plot``) one more sample, and the peak (``ru_maxrss``).

Verdict: *flat* when every sample from hour 1 to the end lies within 10 % of the sample at hour 1;
the peak is compared with the 300 MB goal of issue 13.  ``--budget`` runs the error-budget recorder
(``orchestrator.budget.record_run``) over the same time instead, sampled the same way.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

GOAL_MB = 300.0  #: issue 13: resident memory per run
FLAT = 0.10  #: issue 12: within 10 % after the first hour


def rss_mb() -> float:
    for ln in Path("/proc/self/status").read_text().splitlines():
        if ln.startswith("VmRSS:"):
            return int(ln.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="mars_ln100s")
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--backend", default="inprocess", choices=("inprocess", "fmu"))
    ap.add_argument("--plot", action="store_true", help="draw position_errors.png at the end (sampled after)")
    ap.add_argument("--budget", action="store_true", help="soak the error-budget recorder instead")
    a = ap.parse_args()

    from orchestrator.master import terminating
    from orchestrator.results import Recorder
    from orchestrator.run import ScenarioRun
    from orchestrator.scenario import load_scenario

    duration = a.hours * 3600.0
    scn = load_scenario(a.scenario).with_overrides(duration_s=duration)
    samples: list[tuple] = []  # (t_s, wall_s, rss_mb, peak_mb so far, most rows held since the last, csv bytes)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="sains-soak-") as tmp:
        out = Path(tmp) / "run"
        out.mkdir()
        next_t, held = [0.0], [0]
        record = Recorder.record

        def record_and_sample(rec, t: float) -> None:  # the run's recorder, at each record time
            held[0] = max(held[0], len(rec.rows))  # before this record (which may hand a chunk over)
            record(rec, t)
            if t >= next_t[0] - 1e-9:
                size = rec.sink.bytes_written if rec.sink is not None else 0
                samples.append((t, time.perf_counter() - t0, rss_mb(), peak_mb(), held[0], size))
                next_t[0] += 3600.0
                held[0] = 0

        Recorder.record = record_and_sample
        if a.budget:
            from orchestrator.budget import analyse, record_run

            an = analyse(record_run(scn))
            note = f"budget: {an['n_prop']} propagations, {an['n_update']} updates applied as recorded"
        else:
            run = ScenarioRun(scn, out, backend=a.backend, plot=a.plot, write=True)
            with terminating(run.adapters):
                run.start().advance()
            res = run.finish()
            size = (out / "timeseries.csv").stat().st_size
            note = (f"run: {res.summary['duration_s']:g} s simulated, completed {res.summary['completed']}, "
                    f"timeseries.csv {size / 1e6:.0f} MB, {res.status.wall_s:.0f} s run loop")
        samples.append((float("nan"), time.perf_counter() - t0, rss_mb(), peak_mb(), 0, 0))
    wall = time.perf_counter() - t0
    peak = peak_mb()

    print(f"{a.scenario}, {a.hours:g} h simulated, backend {a.backend}{', budget recorder' if a.budget else ''}; "
          f"wall {wall:.0f} s; {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f}; python {platform.python_version()}")
    print(note)
    print("| simulated h | wall s | RSS MB | peak so far MB | most rows held in the hour | CSV written MB |")
    print("|---:|---:|---:|---:|---:|---:|")
    for t, w, r, pk, n_held, size in samples:
        if math.isnan(t):
            print(f"| after the run (and its figure) | {w:.0f} | {r:.1f} | {pk:.1f} | | |")
        else:
            print(f"| {t / 3600:.0f} | {w:.0f} | {r:.1f} | {pk:.1f} | {n_held} | {size / 1e6:.1f} |")
    hourly = [s for s in samples if not math.isnan(s[0])]
    after1 = [s[2] for s in hourly if s[0] >= 3600.0 - 1e-6]
    if len(after1) >= 2:
        ref = after1[0]
        lo, hi = min(after1), max(after1)
        flat = all(abs(r - ref) <= FLAT * ref for r in after1)
        print(f"after the first hour: RSS {lo:.1f}-{hi:.1f} MB, {100 * (hi - ref) / ref:+.1f} % / "
              f"{100 * (lo - ref) / ref:+.1f} % of hour 1 ({ref:.1f} MB): "
              f"{'FLAT' if flat else 'NOT flat'} within {100 * FLAT:.0f} %")
    else:
        flat = False
        print("fewer than two samples after the first hour: no flatness verdict")
    print(f"peak RSS {peak:.1f} MB (ru_maxrss): {'within' if peak <= GOAL_MB else 'ABOVE'} the {GOAL_MB:.0f} MB goal")
    return 0 if flat and peak <= GOAL_MB else 1


if __name__ == "__main__":
    raise SystemExit(main())
