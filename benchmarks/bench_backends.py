"""Both backends in one run: wall time, real-time factor, and the FMI cost per FMU per step.

    python benchmarks/bench_backends.py [--scenario mars_mimu] [--duration-s 1000] [--repeat 3]

The FMI cost of a component is the time the master spends in its adapter
(doStep, the value transfers) with the FMU backend minus the same with the
in-process backend, per communication step of the run.  FMUs are built
beforehand (the build is not timed).
"""

from __future__ import annotations

import argparse
import statistics
import time

from orchestrator.run import fmu_sources, make_adapters, run_scenario
from orchestrator.scenario import load_scenario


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


def timed_run(scn, backend: str) -> tuple[float, dict]:
    clock: dict = {}

    def factory(system):
        return {n: Timed(a, clock) for n, a in make_adapters(system, backend).items()}

    t0 = time.perf_counter()
    run_scenario(scn, None, backend=backend, write=False, plot=False, adapters_factory=factory)
    return time.perf_counter() - t0, clock


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="mars_mimu")
    ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    scn = load_scenario(a.scenario).with_overrides(duration_s=a.duration_s)
    fmu_sources(scn)  # build the FMUs first
    for b in ("inprocess", "fmu"):  # warm caches (catalogue, field files, FMU unzip)
        run_scenario(scn.with_overrides(duration_s=1.0), None, backend=b, write=False, plot=False)
    walls = {"inprocess": [], "fmu": []}
    clocks = {"inprocess": [], "fmu": []}
    for _ in range(a.repeat):  # interleaved, so that machine load affects both alike
        for b in ("inprocess", "fmu"):
            t0 = time.perf_counter()
            run_scenario(scn, None, backend=b, write=False, plot=False)
            walls[b].append(time.perf_counter() - t0)
    for b in ("inprocess", "fmu"):
        clocks[b] = timed_run(scn, b)[1]
    steps = round(a.duration_s / scn["scenario"]["step_size_s"])
    w_in, w_fmu = statistics.median(walls["inprocess"]), statistics.median(walls["fmu"])
    print(f"{a.scenario}, {a.duration_s:g} s simulated, {steps} steps of {scn['scenario']['step_size_s']:g} s "
          f"(median of {a.repeat} interleaved runs)")
    print(f"  inprocess: {w_in:6.2f} s wall, real-time factor {a.duration_s / w_in:5.0f}x")
    print(f"  fmu:       {w_fmu:6.2f} s wall, real-time factor {a.duration_s / w_fmu:5.0f}x")
    print(f"  fmu / inprocess wall time: {w_fmu / w_in:.2f}")
    print("  FMI cost per communication step (time in the adapter, fmu minus inprocess):")
    total = 0.0
    for name in clocks["fmu"]:
        d = (clocks["fmu"][name] - clocks["inprocess"].get(name, 0.0)) / steps * 1e6
        total += d
        print(f"    {name:12s} {d:7.1f} us   (fmu {clocks['fmu'][name] / steps * 1e6:7.1f} us, "
              f"inprocess {clocks['inprocess'].get(name, 0.0) / steps * 1e6:7.1f} us)")
    print(f"    {'all':12s} {total:7.1f} us")


if __name__ == "__main__":
    main()
