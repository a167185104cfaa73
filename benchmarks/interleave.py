"""Timing several source trees and backends side by side, interleaved, under the same load."""

from __future__ import annotations

import os
from pathlib import Path


#: this checkout: the tree a benchmark times first
HERE = Path(__file__).resolve().parents[1]


def add_tree_options(ap, repeat: int, duration_s: bool = True) -> None:
    """The options of a benchmark that times source trees side by side: the scenario, its simulated
    duration (unless the benchmark fixes it), the interleaved rounds and another tree (``--baseline``)."""
    ap.add_argument("--scenario", default="mars_mimu")
    if duration_s:
        ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--repeat", type=int, default=repeat)
    ap.add_argument("--baseline", type=Path, help="another source tree to time alongside this one")


def trees_of(args) -> list[Path]:
    """This checkout, and the ``--baseline`` tree if given."""
    return [HERE] + ([args.baseline.resolve()] if args.baseline else [])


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
