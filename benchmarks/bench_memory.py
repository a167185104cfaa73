"""Resident memory of one run over its simulated time: the peak, and how it grows.

    python benchmarks/bench_memory.py [--scenario mars_mimu] [--duration-s 86400] [--backend inprocess]

Runs ``orchestrate SCENARIO --duration-s D --backend B --no-plot`` as a child process and
samples its resident set (``VmRSS`` of ``/proc/PID/status``, with its children for the FMU
backend: the FMUs run in the orchestrator's own process) every ``--every-s`` seconds of wall
time.  The simulated time at each sample is read from the progress of the run (the master's
step count is not visible from outside, so it is taken as proportional to wall time after
initialisation: the run loop has a steady rate).  Printed: the peak (``ru_maxrss`` of the
child), RSS at 10 %, 50 % and 100 % of the run loop, and the growth per simulated hour
between 10 % and 100 %.  The recorded time series is streamed to ``timeseries.csv`` in chunks
(``orchestrator.stream``); ``benchmarks/soak.py`` samples a 24 h run from inside, per simulated hour.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path


def rss_kb(pid: int) -> int | None:
    try:
        for ln in Path(f"/proc/{pid}/status").read_text().splitlines():
            if ln.startswith("VmRSS:"):
                return int(ln.split()[1])
    except OSError:
        return None
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="mars_mimu")
    ap.add_argument("--duration-s", type=float, default=86400.0)
    ap.add_argument("--backend", default="inprocess", choices=("inprocess", "fmu"))
    ap.add_argument("--every-s", type=float, default=1.0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="sains-mem-") as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "orchestrator.cli", a.scenario, "--duration-s", str(a.duration_s),
               "--backend", a.backend, "--no-plot", "--out", str(out)]
        t0 = time.perf_counter()
        pid = os.spawnv(os.P_NOWAIT, sys.executable, cmd)
        samples = []
        status = None
        while status is None:
            r = rss_kb(pid)
            if r is not None:
                samples.append((time.perf_counter() - t0, r))
            wpid, st, ru = os.wait4(pid, os.WNOHANG)
            if wpid:
                status = (st, ru)
                break
            time.sleep(a.every_s)
        wall = time.perf_counter() - t0
        st, ru = status
        summary = (out / "summary.json")
        import json
        s = json.loads(summary.read_text()) if summary.exists() else {}
    loop_s = s.get("wall_s") or wall
    start_s = wall - loop_s  # initialisation (and the writing at the end, counted here too)
    loop = [(t - start_s, r) for t, r in samples if t >= start_s]

    def at(frac):
        target = frac * loop_s
        return min(loop, key=lambda p: abs(p[0] - target))[1] if loop else float("nan")

    r10, r50, r100 = at(0.1), at(0.5), at(1.0)
    hours = 0.9 * a.duration_s / 3600.0
    print(f"{a.scenario}, {a.duration_s:g} s simulated, backend {a.backend}: exit status {st}, wall {wall:.0f} s "
          f"(run loop {loop_s:.0f} s); {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    print(f"  peak RSS {ru.ru_maxrss / 1024:6.1f} MB; RSS at 10 % / 50 % / 100 % of the run loop: "
          f"{r10 / 1024:6.1f} / {r50 / 1024:6.1f} / {r100 / 1024:6.1f} MB; "
          f"growth {(r100 - r10) / 1024 / hours:5.2f} MB per simulated hour")


if __name__ == "__main__":
    main()
