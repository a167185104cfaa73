"""The reproduction table: the paper's five cases at 1000 s, seed 1, against the floors.

    python benchmarks/paper_cases.py

Prints a Markdown table (runs two cases at a time on two cores).
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

from orchestrator.cases import paper_cases
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario


def one(name: str) -> dict:
    return run_scenario(load_scenario(name), None, write=False, plot=False).summary


def main() -> None:
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    print("| scenario | paper | floor R*b/g | generalised floor | sains sigma_H | vs floor | sigma_up | error N / E |")
    print("|---|---|---|---|---|---|---|---|")
    names = [c.name for c in paper_cases()]
    with ProcessPoolExecutor(2) as ex:
        for name, s in zip(names, ex.map(one, names)):
            f, fl = s["final"], s["analytic_floor"]
            print(f"| {name} | {s['paper']['sigma_horizontal_m']:g} m | {fl['sigma_horizontal_m']:.0f} m | "
                  f"{fl['generalised_sigma_horizontal_m']:.0f} m | {f['sigma_horizontal_m']:.0f} m | "
                  f"{100 * (f['sigma_horizontal_m'] / fl['sigma_horizontal_m'] - 1):+.1f}% | "
                  f"{f['sigma_up_m']:.3f} m | {f['error_north_m']:.0f} / {f['error_east_m']:.0f} m |")


if __name__ == "__main__":
    main()
