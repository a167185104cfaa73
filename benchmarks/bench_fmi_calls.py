"""The cost of one FMI call, split into its layers: master adapter, C (shim + pythonfmu), Python slave, model.

    python benchmarks/bench_fmi_calls.py [--component altimeter] [--repeat 20000]

One FMU of the build (default the altimeter: its model step is the cheapest) is
instantiated and initialised through :class:`orchestrator.fmu_backend.FmuComponent`, and
side by side, interleaved, median per call:

* ``adapter``: ``FmuComponent.get``/``set``/``do_step`` (what the master calls);
* ``ctypes``: the FMU's exported ``fmi2GetReal``/``fmi2SetReal``/``fmi2DoStep`` called
  directly through ctypes with preallocated arrays (the shim, then pythonfmu's C++ wrapper,
  then the Python slave);
* ``slave``: the Python slave's own ``get_real``/``set_real``/``do_step`` methods (found in
  this process: the FMU runs in the host's interpreter);
* ``block``: the sains block itself (``block.r[slots]``, ``block.do_step``), as the
  in-process backend calls it.

``ctypes - slave`` is the C layers' cost per call (the shim forwards each call to
pythonfmu's binary, which converts the arguments to Python objects and back).
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import os
import statistics
import sys
import time

import numpy as np

from orchestrator.fmu_backend import FmuComponent
from orchestrator.run import fmu_sources
from orchestrator.scenario import load_scenario


def per_call_us(fn, n):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--component", default="altimeter")
    ap.add_argument("--repeat", type=int, default=20000)
    a = ap.parse_args()
    paths = fmu_sources(load_scenario("mars_mimu"))
    comp = FmuComponent(a.component, paths[a.component])
    comp.initialize(0.0)
    outs = [v for v in comp.md.modelVariables if v.causality == "output" and v.type == "Real"]
    ins = [v for v in comp.md.modelVariables if v.causality == "input" and v.type == "Real"]
    refs_out = np.array([v.valueReference for v in outs])
    refs_in = np.array([v.valueReference for v in ins])
    vals_in = comp.get("r", refs_in)
    vr, buf, n, getter, setter, _ = comp._arrays("r", refs_out)
    vr_in, buf_in, n_in, _, setter_in, _ = comp._arrays("r", refs_in)
    step = comp._raw["fmi2DoStep"]
    # the Python slave of this instance (same interpreter)
    slave_mod = [m for name, m in sys.modules.items() if name.startswith("sains_fmi_")]
    slaves = [o for o in gc.get_objects() if any(isinstance(o, m.SainsSlave) for m in slave_mod if hasattr(m, "SainsSlave"))
              and getattr(o, "instance_name", None) == a.component]
    slave = slaves[-1]
    block = slave.block
    slots_out = slave._slot[refs_out]
    vrs_out, vrs_in = refs_out.tolist(), refs_in.tolist()
    t = [0.0]
    dt = 0.1

    def adv():
        t[0] += dt
        return t[0] - dt

    rows = {
        "get": {"adapter": lambda: comp.get("r", refs_out), "ctypes": lambda: getter(comp.fmu.component, vr, n, buf),
                "slave": lambda: slave.get_real(vrs_out), "block": lambda: block.r[slots_out]},
        "set": {"adapter": lambda: comp.set("r", refs_in, vals_in),
                "ctypes": lambda: setter_in(comp.fmu.component, vr_in, n_in, buf_in),
                "slave": lambda: slave.set_real(vrs_in, vals_in.tolist()),
                "block": lambda: block.r.__setitem__(slave._slot[refs_in], vals_in)},
        "doStep": {"adapter": lambda: comp.do_step(adv(), dt), "ctypes": lambda: step(comp.fmu.component, adv(), dt, 1),
                   "slave": lambda: slave.do_step(adv(), dt), "block": lambda: block.do_step(adv(), dt)},
    }
    k = max(1, a.repeat // 10)
    res = {(c, l): [] for c in rows for l in rows[c]}
    load0 = os.getloadavg()[0]
    for _ in range(10):  # interleaved rounds
        for c, layers in rows.items():
            for l, fn in layers.items():
                res[(c, l)].append(per_call_us(fn, k))
    print(f"{a.component} FMU: {len(refs_out)} real outputs, {len(refs_in)} real inputs; median of 10 rounds of "
          f"{k} calls; {os.cpu_count()} cores, load average {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    print(f"  {'call':8s} {'adapter':>9s} {'ctypes':>9s} {'slave':>9s} {'block':>9s}   C layers (ctypes - slave)")
    for c, layers in rows.items():
        m = {l: statistics.median(res[(c, l)]) for l in layers}
        print(f"  {c:8s} {m['adapter']:7.2f}us {m['ctypes']:7.2f}us {m['slave']:7.2f}us {m['block']:7.2f}us"
              f"   {m['ctypes'] - m['slave']:6.2f} us")
    comp.terminate()


if __name__ == "__main__":
    main()
