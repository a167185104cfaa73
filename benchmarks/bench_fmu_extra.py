"""Where the FMU backend's extra time goes: both backends' whole process, phase by phase.

    python benchmarks/bench_fmu_extra.py [--scenario mars_mimu] [--duration-s 1000] [--repeat 9]
                                         [--baseline /path/to/other/checkout]

Each run is ``orchestrate SCENARIO --backend B --no-plot`` in a fresh interpreter (this script run with
``--child``), whose own clock times the phases of the run as it goes: importing the orchestrator; the
FMUs' build check; importing pythonfmu and fmpy (the first FMU's load does both); each FMU's load and
instantiation (the first of them imports the FMUs' own copy of sains); the initialisation; the run
loop; the outputs; and the whole process, from spawn to exit, timed by this script.  The two backends
(and the ``--baseline`` tree's, if given) run interleaved, after an untimed warm-up each (it builds and
unzips the FMUs).  Printed: the median of each phase per backend and the FMU backend's extra, phase by
phase, which adds up to the difference of the whole processes (the rest: what the phases leave out).

``--instructions`` instead counts the instructions each backend's whole process executes, once
each (valgrind's cachegrind without its cache model, about 25 s a run of 1000 s): a figure the
machine's load does not move, where the wall time of a shared machine swings by tens of per cent.
It leaves out the kernel's work (page faults, file reads, dlopen) and the cost of a cache miss.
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

from interleave import add_tree_options, interleaved, trees_of  # benchmarks/interleave.py, beside this script

PHASES = ("import orchestrator", "build check", "import pythonfmu", "import fmpy", "first FMU",
          "other FMUs", "initialisation", "run loop", "outputs")


def child(backend: str, scenario: str, duration_s: str, out: str) -> None:
    """One run in this interpreter, its phases timed (written as JSON to stderr at exit)."""
    t_start = time.perf_counter()
    ph: dict[str, float] = {}

    def timed(owner, name: str, label: str, first_only: str | None = None) -> None:
        fn = getattr(owner, name)
        n = [0]

        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                key = first_only if (first_only and n[0] == 0) else label
                n[0] += 1
                ph[key] = ph.get(key, 0.0) + time.perf_counter() - t0
        setattr(owner, name, wrapper)

    import orchestrator.cli as cli  # what both backends import (the run imports them: only earlier here)
    import orchestrator.master as master
    import orchestrator.run as run
    import orchestrator.system as system
    ph["import orchestrator"] = time.perf_counter() - t_start
    timed(master.Master, "initialize", "initialisation")
    timed(run.ScenarioRun, "advance", "run loop")
    timed(run.ScenarioRun, "finish", "outputs")
    if backend == "fmu":  # (the in-process run is not touched further)
        import orchestrator.fmu_backend as fb

        timed(system, "fmu_sources", "build check")
        init = fb.FmuComponent.__init__
        first = [True]

        def fmu_init(self, *args, **kwargs):
            if first[0]:  # what the first load imports, timed apart
                first[0] = False
                t0 = time.perf_counter()
                import pythonfmu  # noqa: F401
                t1 = time.perf_counter()
                import fmpy.fmi2  # noqa: F401
                ph["import pythonfmu"], ph["import fmpy"] = t1 - t0, time.perf_counter() - t1
            return init(self, *args, **kwargs)
        fb.FmuComponent.__init__ = fmu_init
        timed(fb.FmuComponent, "__init__", "other FMUs", first_only="first FMU")
    sys.argv = ["orchestrate", scenario, "--backend", backend, "--duration-s", duration_s, "--no-plot",
                "--out", out]
    import atexit

    def report() -> None:
        if "first FMU" in ph:  # without the imports
            ph["first FMU"] -= ph["import pythonfmu"] + ph["import fmpy"]
        print("SAINS-PHASES " + json.dumps(ph), file=sys.stderr)
    atexit.register(report)
    cli.entry()


def one_run(tree: Path, backend: str, scenario: str, duration_s: float, work: Path, k: int) -> dict:
    out = work / f"{backend}-{k}"
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{Path(__file__).resolve().parent}")
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", backend, "--scenario",
                          scenario, "--duration-s", str(duration_s), "--out", str(out)],
                         cwd=str(work), env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("SAINS-PHASES ")]
    if res.returncode or not lines:
        raise SystemExit(f"{tree} {backend}: run failed (rc {res.returncode}):\n{res.stderr[-2000:]}")
    ph = json.loads(lines[-1][len("SAINS-PHASES "):])
    ph["whole process"] = wall
    return ph


def instructions(tree: Path, backend: str, scenario: str, duration_s: float, work: Path) -> int:
    """The instructions the whole process executes (valgrind cachegrind, no cache simulation)."""
    import re

    out = work / f"{backend}-instructions"
    env = dict(os.environ, PYTHONPATH=str(tree))
    res = subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null",
                          sys.executable, "-m", "orchestrator.cli", scenario, "--duration-s", str(duration_s),
                          "--backend", backend, "--no-plot", "--out", str(out)],
                         cwd=str(work), env=env, capture_output=True, text=True)
    m = re.search(r"I\s+refs:\s+([\d,]+)", res.stderr)
    if res.returncode or m is None:
        raise SystemExit(f"{tree} {backend}: run under valgrind failed (rc {res.returncode}):\n{res.stderr[-2000:]}")
    return int(m.group(1).replace(",", ""))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    add_tree_options(ap, repeat=9)
    ap.add_argument("--instructions", action="store_true",
                    help="count each backend's instructions once (valgrind) instead of timing the phases")
    ap.add_argument("--child", choices=("inprocess", "fmu"), help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(a.child, a.scenario, str(a.duration_s), a.out)
        return
    trees = trees_of(a)
    backends = ("inprocess", "fmu")
    if a.instructions:
        with tempfile.TemporaryDirectory(prefix="sains-bench-") as tmp:
            res, _, _ = interleaved(
                trees, backends, 1, Path(tmp),
                lambda t, b, d, k: instructions(t, b, a.scenario, a.duration_s, d),
                warm=lambda t, b, d: one_run(t, b, a.scenario, 1.0, d, -1))
        print(f"{a.scenario}, {a.duration_s:g} s simulated, whole process (--no-plot): instructions executed "
              f"(valgrind cachegrind)")
        for t in trees:
            i, f = res[(t, "inprocess")][0], res[(t, "fmu")][0]
            print(f"  {t.name}: in-process {i / 1e9:.3f} G, FMU {f / 1e9:.3f} G, FMU extra {(f - i) / 1e9:.3f} G, "
                  f"FMU / in-process {f / i:.3f}")
        return
    with tempfile.TemporaryDirectory(prefix="sains-bench-") as tmp:
        res, load0, load1 = interleaved(
            trees, backends, a.repeat, Path(tmp),
            lambda t, b, d, k: one_run(t, b, a.scenario, a.duration_s, d, k),
            warm=lambda t, b, d: one_run(t, b, a.scenario, 1.0, d, -1))
    med = statistics.median
    print(f"{a.scenario}, {a.duration_s:g} s simulated, whole process (--no-plot); {a.repeat} interleaved "
          f"runs, ms: medians, and the fastest of each (less moved by the machine's slow minutes); "
          f"{os.cpu_count()} cores, load average {load0:.2f} -> {load1:.2f}")
    for t in trees:
        print(f"  {t.name}: {'phase':22s} {'in-process':>10s} {'FMU':>8s} {'FMU extra':>10s}   "
              f"{'fastest: in-process':>19s} {'FMU':>8s} {'FMU extra':>10s}")
        total = [0.0, 0.0]
        for p in PHASES + ("whole process",):
            i, f = ([r.get(p, 0.0) * 1e3 for r in res[(t, b)]] for b in backends)
            row = (med(i), med(f), min(i), min(f))
            if p != "whole process":
                total = [total[0] + row[1] - row[0], total[1] + row[3] - row[2]]
            else:
                print(f"  {t.name}: {'(the phases above)':22s} {'':>10s} {'':>8s} {total[0]:10.1f}   "
                      f"{'':>19s} {'':>8s} {total[1]:10.1f}")
            print(f"  {t.name}: {p:22s} {row[0]:10.1f} {row[1]:8.1f} {row[1] - row[0]:10.1f}   "
                  f"{row[2]:19.1f} {row[3]:8.1f} {row[3] - row[2]:10.1f}")
        ratios = sorted(f["whole process"] / i["whole process"]
                        for f, i in zip(res[(t, "fmu")], res[(t, "inprocess")]))
        print(f"  {t.name}: FMU / in-process of each round, whole process: median {med(ratios):.3f} "
              f"({ratios[0]:.3f}-{ratios[-1]:.3f})")


if __name__ == "__main__":
    main()
