"""The cost of one FMI call, split into its layers: master adapter, the FMU's binary, pythonfmu, Python slave, model.

    python benchmarks/bench_fmi_calls.py [--component altimeter] [--repeat 20000]

One FMU of the build (default the altimeter: its model step is the cheapest; ``--component ekf``
moves 26 outputs and 37 inputs per call) is instantiated and initialised through
:class:`orchestrator.fmu_backend.FmuComponent`, and side by side, interleaved, median per call:

* ``adapter``: ``FmuComponent.get``/``set``/``do_step`` (what the master calls);
* ``FMU``: the FMU's exported ``fmi2GetReal``/``fmi2SetReal``/``fmi2DoStep`` called directly
  through ctypes with preallocated arrays: for gets and sets the shim's direct copy from and to
  the block's stores ("Direct access" in ``fmus/shim``), for doStep the shim, pythonfmu's C++
  wrapper and the Python slave;
* ``pythonfmu``: pythonfmu's own entry points under the shim, with its component: the path
  every call took before the direct access (arguments converted to Python objects and back,
  then the Python slave);
* ``slave``: the Python slave's own ``get_real``/``set_real``/``do_step`` methods (found in
  this process: the FMU runs in the host's interpreter);
* ``block``: the sains block itself (``block.r[slots]``, ``block.do_step``), as the
  in-process backend calls it.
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
    refs_out = np.array([v.valueReference for v in outs], dtype=np.int64)
    refs_in = np.array([v.valueReference for v in ins], dtype=np.int64)  # typed: a block may have none
    vals_in = comp.get("r", refs_in)
    vr, buf, n, getter, setter, _ = comp._arrays("r", refs_out)
    vr_in, buf_in, n_in, _, setter_in, _ = comp._arrays("r", refs_in)
    step = comp._raw["fmi2DoStep"]
    # pythonfmu's library under the shim, and its component (the first field of the shim's instance)
    ident = comp.md.coSimulation.modelIdentifier
    inner = ctypes.CDLL(os.path.join(comp.fmu.unzipDirectory, "binaries", "linux64", f"{ident}_pythonfmu.so"))
    py = ctypes.cast(comp.fmu.component, ctypes.POINTER(ctypes.c_void_p))[0]
    pf = {}
    for name in ("fmi2GetReal", "fmi2SetReal"):
        pf[name] = getattr(inner, name)
        pf[name].argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                             ctypes.POINTER(ctypes.c_double)]
        pf[name].restype = ctypes.c_int
    pf["fmi2DoStep"] = inner.fmi2DoStep
    pf["fmi2DoStep"].argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    pf["fmi2DoStep"].restype = ctypes.c_int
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
        "get": {"adapter": lambda: comp.get("r", refs_out), "FMU": lambda: getter(comp.fmu.component, vr, n, buf),
                "pythonfmu": lambda: pf["fmi2GetReal"](py, vr, n, buf),
                "slave": lambda: slave.get_real(vrs_out), "block": lambda: block.r[slots_out]},
        "set": {"adapter": lambda: comp.set("r", refs_in, vals_in),
                "FMU": lambda: setter_in(comp.fmu.component, vr_in, n_in, buf_in),
                "pythonfmu": lambda: pf["fmi2SetReal"](py, vr_in, n_in, buf_in),
                "slave": lambda: slave.set_real(vrs_in, vals_in.tolist()),
                "block": lambda: block.r.__setitem__(slave._slot[refs_in], vals_in)},
        "doStep": {"adapter": lambda: comp.do_step(adv(), dt), "FMU": lambda: step(comp.fmu.component, adv(), dt, 1),
                   "pythonfmu": lambda: pf["fmi2DoStep"](py, adv(), dt, 1),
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
    cols = ("adapter", "FMU", "pythonfmu", "slave", "block")
    print("  " + f"{'call':8s}" + "".join(f"{c:>11s}" for c in cols))
    for c, layers in rows.items():
        m = {l: statistics.median(res[(c, l)]) for l in layers}
        print("  " + f"{c:8s}" + "".join(f"{m[l]:9.2f}us" for l in cols))
    comp.terminate()


if __name__ == "__main__":
    main()
