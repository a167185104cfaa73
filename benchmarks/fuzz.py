"""The project's own fuzzing: every generated bad input through ``orchestrate``, classified.

    python benchmarks/fuzz.py [--only CLASS[,CLASS]] [--show-failures]

The cases come from ``tests/fuzzgen.py`` (also used by ``tests/test_fuzz.py`` for a fast
subset); each runs the CLI's ``main()`` in this process, in a fresh working directory
beside an ``outside/`` directory with a victim file and earlier results.  The table gives,
per class, how many cases ended clean (the right exit status, one line for status 2), with
a traceback, hung (over 30 s), succeeded silently on bad input, lost an earlier result, or
wrote outside the output directory.  Exit status 1 if any case is not clean.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from fuzzgen import all_cases, run_case, table  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default="", help="comma-separated classes")
    ap.add_argument("--show-failures", action="store_true")
    a = ap.parse_args()
    os.environ.setdefault("SAINS_BUILD_DIR", str((REPO / "build" / "fmus").resolve()))
    from orchestrator.run import fmu_sources
    from orchestrator.scenario import load_scenario
    fmu_sources(load_scenario("mars_ln100s"))  # build the FMUs first: a build is not a hang
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="sains-fuzz-") as tmp:
        root = Path(tmp)
        cases = all_cases(root)
        if a.only:
            keep = set(a.only.split(","))
            cases = [c for c in cases if c.cls in keep]
        results = []
        for k, c in enumerate(cases):
            outcome, detail = run_case(c, root, k)
            results.append((c, outcome, detail))
            if outcome != "clean" and a.show_failures:
                print(f"{outcome:10s} {c.cls}/{c.name}: {detail}", flush=True)
    print(f"{len(results)} cases in {time.perf_counter() - t0:.0f} s (python benchmarks/fuzz.py)")
    print(table(results))
    bad = [r for r in results if r[1] != "clean"]
    for c, o, d in bad:
        print(f"  {o}: {c.cls}/{c.name}: {d}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
