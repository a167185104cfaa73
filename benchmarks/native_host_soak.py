"""Exit-status soak of the sains FMUs in a native C host and in a multi-FMU Python host.

    python benchmarks/native_host_soak.py [--runs 10] [--python-runs 20] [--host-python PY] [--out DIR]
                                          [--ssp SYSTEM.ssp] [--valgrind]

* Native: tests/native_host.c (compiled here with gcc) loads each standard FMU with dlopen(RTLD_LOCAL), no
  libpython preloaded, an environment of PATH only, where the one Python is a ``python3`` wrapper around
  this interpreter (the interpreter recorded at build time is removed from the unzipped copy, so the
  lookup's PATH step runs); instantiate, set up, initialise, 100 steps, terminate, free, dlclose.  ``--runs``
  processes per FMU.
* Python: benchmarks/fmpy_multi_host.py with the six FMUs at once (100 steps), and with
  ``fmpy.simulate_fmu`` on each in turn, ``--python-runs`` processes each, run by ``--host-python``
  (default this interpreter; a fresh venv with only fmpy and the FMUs' requirements is the harder case).
  With ``--ssp`` (from ``orchestrate export``), also the whole connected system, 300 steps.
* ``--valgrind``: one six-FMU fmpy run (10 steps) under valgrind; counts the invalid reads/writes and
  frees whose stack passes through an FMU's binaries (the exit-time use-after-free in pythonfmu's
  interpreter guard showed there as an invalid read in ``finalizePythonInterpreter``).

Prints, per case, the runs, the exit statuses seen and the mean wall time; exits 1 if any run exited
non-zero.
"""

from __future__ import annotations

import argparse
import collections
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fmus.build import STANDARD, build_fmu  # noqa: E402
from tests.test_native_host import compile_host, model_info, python_wrapper, run_native, unzip  # noqa: E402


def soak(label: str, fn, runs: int) -> bool:
    codes: collections.Counter = collections.Counter()
    walls = []
    bad = []
    for i in range(runs):
        t0 = time.perf_counter()
        r = fn()
        walls.append(time.perf_counter() - t0)
        codes[r.returncode] += 1
        if r.returncode:
            bad.append((i, (r.stdout + r.stderr)[-400:]))
    ok = codes.get(0, 0)
    print(f"{label:34s} {ok:3d}/{runs} exit 0  statuses {dict(sorted(codes.items()))}  "
          f"mean {statistics.mean(walls):5.2f} s", flush=True)
    for i, tail in bad[:2]:
        print(f"    run {i}: ...{tail!r}")
    return ok == runs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10, help="native-host processes per FMU (default 10)")
    ap.add_argument("--python-runs", type=int, default=20, help="Python-host processes per case (default 20)")
    ap.add_argument("--host-python", default=sys.executable, help="interpreter of the Python-host cases")
    ap.add_argument("--out", type=Path, default=REPO / "build" / "fmus", help="FMU build directory")
    ap.add_argument("--ssp", type=Path, help="also soak this exported system (fmpy_multi_host.py --ssp)")
    ap.add_argument("--valgrind", action="store_true", help="one six-FMU run under valgrind")
    a = ap.parse_args()
    fmus = {n: build_fmu(n, a.out).resolve() for n in STANDARD}
    ok = True
    with tempfile.TemporaryDirectory(prefix="sains_soak_") as tmp:
        tmp = Path(tmp)
        host = compile_host(tmp)
        bindir = tmp / "bin"
        python_wrapper(bindir, sys.executable)
        env = {"PATH": f"{bindir}:/usr/bin:/bin"}
        print(f"native host, {a.runs} runs per FMU, 100 steps, PATH={env['PATH']}")
        for n, p in fmus.items():
            d = unzip(p, tmp / "u" / n)
            info = model_info(p)
            ok &= soak(f"native {n}", lambda d=d, info=info: run_native(host, d, info, env), a.runs)
        multi = REPO / "benchmarks" / "fmpy_multi_host.py"
        paths = [str(p) for p in fmus.values()]
        print(f"Python host {a.host_python}, {a.python_runs} runs per case")
        for label, extra in (("fmpy: 6 FMUs at once, 100 steps", ["--steps", "100"]),
                             ("fmpy: simulate_fmu each in turn", ["--simulate", "--steps", "100"])):
            ok &= soak(label, lambda extra=extra: subprocess.run([a.host_python, str(multi), *paths, *extra],
                                                                 capture_output=True, text=True, cwd=tmp,
                                                                 timeout=600), a.python_runs)
        if a.ssp:
            ok &= soak("fmpy: connected system, 300 steps",
                       lambda: subprocess.run([a.host_python, str(multi), "--ssp", str(a.ssp), "--steps", "300"],
                                              capture_output=True, text=True, cwd=tmp, timeout=600), a.python_runs)
        if a.valgrind:
            import os
            r = subprocess.run(["valgrind", "--error-limit=no", "--num-callers=30", a.host_python, str(multi),
                                *paths, "--steps", "10"], capture_output=True, text=True, cwd=tmp, timeout=3000,
                               env=dict(os.environ, PYTHONMALLOC="malloc"))
            import re
            blocks = re.split(r"(?m)^==\d+==\s*$", r.stderr)
            bad = [b for b in blocks if ("Invalid" in b or "free'd" in b) and "binaries/linux64" in b]
            print(f"valgrind: exit {r.returncode}, {len(bad)} invalid accesses through an FMU's binaries")
            for b in bad[:3]:
                print("   ", "\n    ".join(b.strip().splitlines()[:4]))
            ok &= r.returncode == 0 and not bad
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
