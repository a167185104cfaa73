"""Start-up: ``orchestrate SCENARIO --duration-s 1`` as a whole process, ``position_errors.png`` written.

    python benchmarks/bench_startup.py [--scenario mars_mimu] [--repeat 7] [--baseline /path/to/other/checkout]

Each run is a fresh interpreter (``python -m orchestrator.cli``) with a fresh output
directory; the wall time is the process's, from spawn to exit.  Both backends are run,
interleaved, and with ``--baseline`` the same runs of another source tree (e.g. the main
branch) are interleaved with this one's, so that machine load affects all alike.  The FMUs
are built and unzipped beforehand (one untimed warm-up run per tree and backend).  The
load average is printed with the figures.

``PYTHONDONTWRITEBYTECODE`` is passed on as found (the figures say which); with it set, a
tree's own sources are compiled at every start unless their ``__pycache__`` exists.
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

from interleave import add_tree_options, interleaved, trees_of  # benchmarks/interleave.py, beside this script


def one_run(tree: Path, backend: str, scenario: str, work: Path, k: int) -> float:
    out = work / f"{tree.name}-{backend}-{k}"
    env = dict(os.environ, PYTHONPATH=str(tree))
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", scenario, "--duration-s", "1", "--backend",
                          backend, "--out", str(out)], cwd=str(work), env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode or not (out / "position_errors.png").is_file():
        raise SystemExit(f"{tree} {backend}: run failed (rc {res.returncode}):\n{res.stderr[-2000:]}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    add_tree_options(ap, repeat=7, duration_s=False)
    a = ap.parse_args()
    trees = trees_of(a)
    backends = ("inprocess", "fmu")
    with tempfile.TemporaryDirectory(prefix="sains-startup-") as tmp:
        # each tree builds and unzips its FMUs in its own working directory (the untimed first run)
        walls, load0, load1 = interleaved(trees, backends, a.repeat, Path(tmp),
                                          lambda t, b, d, k: one_run(t, b, a.scenario, d, k))
    print(f"{a.scenario} --duration-s 1, whole process, position_errors.png written; median of {a.repeat} "
          f"interleaved runs; {os.cpu_count()} cores, load average {load0:.2f} -> {load1:.2f}; "
          f"PYTHONDONTWRITEBYTECODE={os.environ.get('PYTHONDONTWRITEBYTECODE', '(unset)')}")
    for t in trees:
        for b in backends:
            w = walls[(t, b)]
            print(f"  {t.name:14s} {b:9s}: median {statistics.median(w):5.2f} s  (min {min(w):5.2f}, "
                  f"max {max(w):5.2f})")


if __name__ == "__main__":
    main()
