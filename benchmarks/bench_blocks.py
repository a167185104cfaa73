"""Where the run loop's time goes, block by block, and what the fastest possible block would give.

    python benchmarks/bench_blocks.py [--scenario mars_mimu] [--duration-s 1000] [--repeat 5]

In-process backend, one process.  Each repeat runs the scenario with every component's adapter
timed (``bench_backends.timed_run``: its ``do_step`` and value transfers); the figures are the
medians over the repeats.  Per component: its time per run, its share of the run loop, and the
real-time factor the run loop would have if that component took no time at all (the bound that
compiling it, or any other speed-up of it, cannot pass).  The last rows bound the same for the
filter and the star camera together, and give the master's own time (the loop less its
components).  Timing each call adds about a microsecond to it (the ``Timed`` wrapper).

The sensor blocks do not depend on the filter's outputs (the vehicle's path is scheduled, not
steered by the estimate), so a faster filter leaves the other blocks' work unchanged: the bound
is the loop time without it.

``--skip ekf`` (or any blocks) also runs the loop with those blocks' ``step`` a no-op (their
outputs frozen at their initial values) and without the timing wrapper: the same bound measured
directly.  Only for blocks no other block reads, as the filter: a skipped sensor would change what
the filter does.
"""

from __future__ import annotations

import argparse
import os
import statistics

from bench_backends import timed_run  # benchmarks/bench_backends.py, beside this script

from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario
from sains import native
from sains.blocks import BLOCKS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="mars_mimu")
    ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip", nargs="+", default=[], metavar="BLOCK",
                    help="also time the loop with these blocks' step a no-op (e.g. ekf)")
    a = ap.parse_args()
    unknown = sorted(set(a.skip) - set(BLOCKS))
    if unknown:
        ap.error(f"--skip {unknown[0]}: not a block; the blocks are {', '.join(BLOCKS)}")
    scn = load_scenario(a.scenario).with_overrides(duration_s=a.duration_s)
    timed_run(scn.with_overrides(duration_s=1.0), "inprocess")  # warm caches
    load0 = os.getloadavg()[0]
    runs = [timed_run(scn, "inprocess") for _ in range(a.repeat)]
    med = statistics.median
    loop = med(r[2] for r in runs)
    names = list(runs[0][1])
    t = {n: med(r[1][n] for r in runs) for n in names}
    dur = a.duration_s
    print(f"{a.scenario}, {dur:g} s simulated, in-process; median of {a.repeat} runs; {os.cpu_count()} cores, "
          f"load average {load0:.2f} -> {os.getloadavg()[0]:.2f}; kernels: {native.describe()}")
    print(f"  run loop {loop:.3f} s, real-time factor {dur / loop:.0f}x")
    print(f"  {'component':14s} {'time':>8s} {'share':>7s}   real-time factor were it free")
    for n in sorted(names, key=lambda n: -t[n]):
        print(f"  {n:14s} {t[n]:7.3f}s {100 * t[n] / loop:6.1f}%   {dur / (loop - t[n]):7.0f}x")
    pair = [n for n in ("ekf", "star_sensor") if n in t]
    if len(pair) == 2:
        rest = loop - t["ekf"] - t["star_sensor"]
        print(f"  {'ekf+star_sensor':14s} {loop - rest:7.3f}s {100 * (loop - rest) / loop:6.1f}%   {dur / rest:7.0f}x")
    master = loop - sum(t.values())
    print(f"  {'master':14s} {master:7.3f}s {100 * master / loop:6.1f}%   (the loop less its components)")
    if a.skip:
        saved = {n: BLOCKS[n].step for n in a.skip}
        try:
            for n in a.skip:
                BLOCKS[n].step = lambda self, t_s, dt_s: None
            walls = [run_scenario(scn, None, write=False, plot=False).summary["wall_s"] for _ in range(a.repeat)]
        finally:
            for n, step in saved.items():
                BLOCKS[n].step = step
        w = med(walls)
        print(f"  run loop with {', '.join(a.skip)}'s step a no-op, untimed: {w:.3f} s, real-time factor {dur / w:.0f}x")


if __name__ == "__main__":
    main()
