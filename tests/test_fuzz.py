"""A fast subset of the project's fuzzing (``benchmarks/fuzz.py`` runs every case).

Every case must end clean: the right exit status with one line for a refusal, no
traceback, no hang, no silent success on bad input, no earlier result changed and
nothing written outside the output directory (see ``tests/fuzzgen.py``).
"""

from __future__ import annotations

import os
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fuzzgen import all_cases, run_case, table  # noqa: E402


def fast_cases(root: Path):
    cases = [c for c in all_cases(root) if not c.slow]
    values = [c for c in cases if c.cls == "scenario_values"]
    return [c for c in cases if c.cls != "scenario_values"] + values[::8]


def test_fuzz_fast_subset_is_clean(tmp_path, monkeypatch):
    monkeypatch.setenv("SAINS_BUILD_DIR", str((Path(__file__).resolve().parents[1] / "build" / "fmus").resolve()))
    cases = fast_cases(tmp_path)
    assert len(cases) >= 100
    assert len({c.cls for c in cases}) >= 10
    results = [(c, *run_case(c, tmp_path, k)) for k, c in enumerate(cases)]
    bad = [f"{o}: {c.cls}/{c.name}: {d}" for c, o, d in results if o != "clean"]
    assert not bad, table(results) + "\n" + "\n".join(bad)
    assert Counter(o for _, o, _ in results) == Counter({"clean": len(cases)})
    assert os.getcwd() != str(tmp_path)
