"""Timing several source trees and backends side by side, interleaved, under the same load."""

from __future__ import annotations

import os
from pathlib import Path


def interleaved(trees: list[Path], backends: tuple[str, ...], repeat: int, work: Path, run, warm=None):
    """``{(tree, backend): [run(tree, backend, work/tree.name, k) for k in range(repeat)]}``, the
    rounds interleaved across trees and backends, after one untimed ``warm(tree, backend, dir)``
    each (default: ``run`` with k = -1: it builds and unzips that tree's FMUs, warms the caches).
    Returns the results and the 1-minute load average before and after the timed rounds."""
    warm = warm or (lambda t, b, d: run(t, b, d, -1))
    res = {(t, b): [] for t in trees for b in backends}
    for t in trees:
        (work / t.name).mkdir(exist_ok=True)
        for b in backends:
            warm(t, b, work / t.name)
    load0 = os.getloadavg()[0]
    for k in range(repeat):
        for t in trees:
            for b in backends:
                res[(t, b)].append(run(t, b, work / t.name, k))
    return res, load0, os.getloadavg()[0]
