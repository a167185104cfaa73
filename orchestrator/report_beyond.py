"""The report's "beyond the paper" part (issue 10): indexing and roving beside the paper's cases.

:func:`beyond_blocks` sets each scenario of :func:`orchestrator.cases.beyond_cases` beside the
paper case it goes beyond (both run in the same report), gives a traverse's error and 1-sigma
against the distance driven, and compares the error budget of the indexed scenario with the
paper's: which terms dominate once indexing has made the accelerometer bias observable.
"""

from __future__ import annotations

import math
from pathlib import Path

from .budget_doc import budget_blocks
from .cases import beyond_cases
from .document import fmt_m

__all__ = ["beyond_blocks", "budget_comparison_rows", "BEYOND_BUDGET_SCENARIO", "DISTANCE_MARKS_M"]

#: the scenario whose error budget the report gives beside the paper's (Tables 3 and 4)
BEYOND_BUDGET_SCENARIO = "mars_ln100s_indexed"
#: a traverse's error and 1-sigma are tabulated at each multiple of this distance driven
DISTANCE_MARKS_M = 250.0


def _horizontal_m(row: dict) -> float:
    return math.hypot(row["sigma_north_m"], row["sigma_east_m"])


def budget_comparison_rows(paper: dict, beyond: dict, n: int = 6) -> list[list[str]]:
    """The largest horizontal rows of either budget, each with its 1-sigma in both (metres)."""
    pr = {r["key"]: r for r in paper["rows"]}
    br = {r["key"]: r for r in beyond["rows"]}
    keys = sorted(set(pr) | set(br), key=lambda k: -max(_horizontal_m(pr[k]) if k in pr else 0.0,
                                                         _horizontal_m(br[k]) if k in br else 0.0))
    rows = []
    for k in keys[:n]:
        a, b = pr.get(k), br.get(k)
        label = (b or a)["source"]
        rows.append([label, fmt_m(_horizontal_m(a)) if a else "—", fmt_m(_horizontal_m(b)) if b else "—"])
    tot = []
    for bud in (paper, beyond):
        fs = bud["final_sigma_m"]
        tot.append(fmt_m(math.hypot(fs["north"], fs["east"])))
    rows.append(["**Total** (the filter's σ_H)"] + tot)
    return rows


def _traverse_rows(table: dict) -> list[list[str]]:
    import numpy as np

    from .traverse import distance_table

    d = table["distance_true_m"]
    marks = np.arange(DISTANCE_MARKS_M, float(d[-1]) + 1e-6, DISTANCE_MARKS_M) if len(d) else []
    out = []
    for r in distance_table(table, marks):
        e, s = r["error_horizontal_m"], r["sigma_horizontal_m"]
        out.append([f"{r['distance_m']:.0f}", f"{r['time_s']:.0f}", fmt_m(e), fmt_m(s),
                    f"{e / s:.2f}" if s > 0 else "—"])
    return out


def beyond_blocks(out: Path, summaries: dict, paper_budget: dict | None, beyond_budget: dict | None) -> list:
    """Document blocks: the indexed and traverse scenarios beside their paper cases."""
    from .results import read_timeseries

    cases = [c for c in beyond_cases() if c.name in summaries]
    if not cases:
        return []
    B: list = [("h", 2, "Beyond the paper: indexing and roving")]
    B.append(("p", "The paper's conclusions name the next steps: remove the accelerometer bias, and rove with "
                   "periodic stops. Indexing turns the IMU (on a turntable, with the star camera) about the "
                   "vertical through a list of headings at each stop, which separates the horizontal "
                   "accelerometer bias from a tilt; a traverse drives scripted legs with the odometer's speed "
                   "updates and stops with zero-velocity updates and star fixes. The `_indexed` scenarios and the "
                   "traverses state their gravity knowledge: the world is the filter's field plus a random 1″ "
                   "deflection, which the filter carries as a consider state, so their floor is √2·R·1″ "
                   "horizontally. The `_gmm3` twins give the world its own field (GMM-3 degree 120 / LP165P "
                   "degree 165) against the filter's degree 5: the ~40″ of deflection the filter's field omits "
                   "is then the floor."))
    rows = []
    for c in cases:
        s, p = summaries[c.name], summaries.get(c.paper_case)
        f = s["final"]
        fp = p["final"] if p else {}
        dist = f.get("distance_m")
        rows.append([f"`{c.name}`", f"`{c.paper_case}`", c.world, fmt_m(fp.get("sigma_horizontal_m")),
                     fmt_m(f.get("sigma_horizontal_m")), fmt_m(f.get("error_horizontal_m")),
                     f"{f.get('nees_pos', math.nan):.2f}", f"{s['duration_s']:g} s",
                     fmt_m(dist) if dist else "stationary",
                     f"{f.get('n_speed_accepted', 0):.0f} / {f.get('n_speed_rejected', 0):.0f}" if dist else "—"])
    B.append(("table", ["scenario", "beyond", "world", "paper case σ_H (this report)", "σ_H", "error_H",
                        "NEES (3 dof)", "simulated", "driven", "speed updates accepted / rejected"], rows))
    B.append(("p", "NEES is the final position NEES of the single run (χ²₃: 99.9 % point 16.3). The consistency "
                   "over many runs is a Monte Carlo: `python benchmarks/indexed_montecarlo.py --scenario NAME`."))
    for c in cases:
        s = summaries[c.name]
        B.append(("h", 3, f"{c.name}" + (f": {s['description']}" if s.get("description") else "")))
        for png, alt in (("position_errors.png", "position errors"), ("error_vs_distance.png", "error vs distance")):
            if (out / c.name / png).exists():
                B.append(("img", str(out / c.name / png), f"{c.name} {alt}"))
        csv = out / c.name / "timeseries.csv"
        if c.moves and csv.exists():
            trows = _traverse_rows(read_timeseries(csv))
            if trows:
                B.append(("table", ["distance (m)", "time (s)", "error_H", "σ_H", "error / σ"], trows))
        B.append(("p", f"Command: `orchestrate {c.name} --duration-s {s['duration_s']:g} --seed {s['seed']} "
                       f"--backend {s['backend']} --out {out / c.name}`"))
    if paper_budget is not None and beyond_budget is not None:
        B.append(("h", 3, f"What dominates once the bias is gone: {paper_budget['scenario']} against "
                          f"{beyond_budget['scenario']}"))
        B.append(("table", ["source (horizontal 1σ of its row)", f"`{paper_budget['scenario']}` at "
                            f"{paper_budget['duration_s']:g} s", f"`{beyond_budget['scenario']}` at "
                            f"{beyond_budget['duration_s']:g} s"],
                  budget_comparison_rows(paper_budget, beyond_budget)))
        B.extend(budget_blocks(beyond_budget, level=3, command=beyond_budget.get("command")))
    return B
