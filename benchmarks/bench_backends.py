"""Both backends side by side: run-loop and whole-process wall time, real-time factors, peak memory,
and the FMI cost per FMU per step.

    python benchmarks/bench_backends.py [--scenario mars_mimu] [--duration-s 1000] [--repeat 3]
                                        [--baseline /path/to/other/checkout]

Per repeat, interleaved (so that machine load affects all alike), for each backend and each
source tree (this one, and ``--baseline``'s if given): the whole process,
``orchestrate SCENARIO --backend B --no-plot --out DIR`` in a fresh interpreter, its wall
time and peak resident memory (``ru_maxrss`` from ``wait4``), and from its ``summary.json``
the run loop's wall time (the master stepping the components: the real-time factor the
issue asks >= 1000 for FMUs and >= 2000 in-process).  Each tree runs in its own working
directory with its own FMU build, built and unzipped by an untimed warm-up run.  Besides the ratio
of the medians, the FMU / in-process ratio of each round (the two backends run one after the other)
is printed, median and range, and that of the fastest runs: the machine's slow minutes move them less.

The FMI cost of a component (this tree only) is the time the master spends in its adapter
(doStep, the value transfers) with the FMU backend minus the same with the in-process
backend, per communication step of the run.  The load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from orchestrator.master import reader as master_reader, writer as master_writer
from orchestrator.run import fmu_sources, make_adapters, run_scenario
from orchestrator.scenario import load_scenario, run_substeps

from interleave import HERE, add_tree_options, interleaved, trees_of  # benchmarks/interleave.py, beside this script


class Timed:
    """Wraps an adapter and accumulates the time spent in its calls."""

    def __init__(self, inner, clock: dict):
        self._inner = inner
        self._clock = clock
        self._clock.setdefault(inner.name, 0.0)

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def _timed(self, fn, *args):
        t0 = time.perf_counter()
        try:
            return fn(*args)
        finally:
            self._clock[self._inner.name] += time.perf_counter() - t0

    def get(self, kind, refs):
        return self._timed(self._inner.get, kind, refs)

    def set(self, kind, refs, values):
        return self._timed(self._inner.set, kind, refs, values)

    def do_step(self, t, dt):
        return self._timed(self._inner.do_step, t, dt)

    def reader(self, kind, refs):  # the master's per-step fetch (orchestrator.master.reader), timed
        read = master_reader(self._inner, kind, refs)
        return lambda: self._timed(read)

    def writer(self, kind, refs):
        write = master_writer(self._inner, kind, refs)
        return lambda values: self._timed(write, values)


def timed_run(scn, backend: str) -> tuple[float, dict, float]:
    """One run with every adapter timed: the run's wall time (s), the time in each component's
    adapter (s, by name) and the run loop's wall time (s, the summary's ``wall_s``)."""
    clock: dict = {}

    def factory(system):
        return {n: Timed(a, clock) for n, a in make_adapters(system, backend).items()}

    t0 = time.perf_counter()
    res = run_scenario(scn, None, backend=backend, write=False, plot=False, adapters_factory=factory)
    return time.perf_counter() - t0, clock, res.summary["wall_s"]


def whole_process(tree: Path, scenario: str, duration_s: float, backend: str, work: Path,
                  k: int) -> tuple[float, float, float]:
    """Wall time (s), run-loop wall time (s) and peak RSS (MB) of ``orchestrate`` in a fresh interpreter."""
    import json

    out = work / f"{backend}-{k}"
    cmd = [sys.executable, "-m", "orchestrator.cli", scenario, "--duration-s", str(duration_s), "--backend",
           backend, "--no-plot", "--out", str(out)]
    env = dict(os.environ, PYTHONPATH=str(tree))
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=str(work), env=env)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status):
        raise SystemExit(f"{tree}: {' '.join(cmd)} failed: {p.stderr.read().decode()[-2000:]}")
    p.stderr.close()
    loop = json.loads((out / "summary.json").read_text())["wall_s"]
    return wall, loop, ru.ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    add_tree_options(ap, repeat=3)
    ap.add_argument("--no-fmi-cost", action="store_true", help="skip the per-component FMI cost")
    a = ap.parse_args()
    trees = trees_of(a)
    backends = ("inprocess", "fmu")
    with tempfile.TemporaryDirectory(prefix="sains-bench-") as tmp:
        res, load0, load1 = interleaved(
            trees, backends, a.repeat, Path(tmp),
            lambda t, b, d, k: whole_process(t, a.scenario, a.duration_s, b, d, k),
            warm=lambda t, b, d: whole_process(t, a.scenario, 1.0, b, d, -1))
    med = statistics.median
    scn = load_scenario(a.scenario).with_overrides(duration_s=a.duration_s)
    sub = run_substeps(scn)
    comm_s = scn["scenario"]["step_size_s"] * sub
    steps = round(a.duration_s / comm_s)
    print(f"{a.scenario}, {a.duration_s:g} s simulated, {steps} communication steps of {comm_s:g} s "
          f"({sub} x {scn['scenario']['step_size_s']:g} s), "
          f"whole process (--no-plot); median of {a.repeat} interleaved runs; {os.cpu_count()} cores, "
          f"load average {load0:.2f} -> {load1:.2f}")
    for t in trees:
        for b in backends:
            r = res[(t, b)]
            w, lp, m = med(x[0] for x in r), med(x[1] for x in r), max(x[2] for x in r)
            print(f"  {t.name:10s} {b:9s}: whole process {w:6.2f} s (real-time factor {a.duration_s / w:5.0f}x); "
                  f"run loop {lp:6.2f} s ({a.duration_s / lp:5.0f}x); peak RSS {m:5.0f} MB")
        print(f"  {t.name:10s} fmu / inprocess: whole process "
              f"{med(x[0] for x in res[(t, 'fmu')]) / med(x[0] for x in res[(t, 'inprocess')]):.2f}, run loop "
              f"{med(x[1] for x in res[(t, 'fmu')]) / med(x[1] for x in res[(t, 'inprocess')]):.2f}")
        # each round runs the two backends one after the other: the ratio within a round is the least
        # touched by the machine's slow minutes, which span both or neither more often than not
        pairs = sorted(f[0] / i[0] for f, i in zip(res[(t, "fmu")], res[(t, "inprocess")]))
        fast = {b: min(x[0] for x in res[(t, b)]) for b in backends}
        print(f"  {t.name:10s} fmu / inprocess of each round, whole process: median {med(pairs):.2f} "
              f"({pairs[0]:.2f}-{pairs[-1]:.2f}); the fastest runs {fast['inprocess']:.2f} / {fast['fmu']:.2f} s "
              f"({fast['fmu'] / fast['inprocess']:.2f})")
    if a.no_fmi_cost:
        return
    fmu_sources(scn)
    clocks = {b: timed_run(scn, b)[1] for b in backends}
    print(f"  FMI cost per communication step ({HERE.name}; time in the adapter, fmu minus inprocess):")
    total = 0.0
    for name in clocks["fmu"]:
        d = (clocks["fmu"][name] - clocks["inprocess"].get(name, 0.0)) / steps * 1e6
        total += d
        print(f"    {name:12s} {d:7.1f} us   (fmu {clocks['fmu'][name] / steps * 1e6:7.1f} us, "
              f"inprocess {clocks['inprocess'].get(name, 0.0) / steps * 1e6:7.1f} us)")
    print(f"    {'all':12s} {total:7.1f} us")


if __name__ == "__main__":
    main()
