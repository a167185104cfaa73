"""The command line and child process of :func:`orchestrator.third_party.run_master`.

    python -m orchestrator.third_party_cli {libcosim,ecos} PACKAGE.ssp [--n-steps N] [--step-size-s DT]
        [--parameter-set NAME] [--variables comp.var,...] [--result FILE.npz]

From the command line it runs the package isolated (like :func:`run_master`) and prints the final
values; with ``--result`` it is the child :func:`run_master` starts: it runs the master in this
process and saves every step's values to FILE.npz.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from sains.errors import SainsInputError

from .third_party import DEFAULT_VARIABLES, MASTERS, ThirdPartyError, _resolve_run, _run_here, run_master


def _main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m orchestrator.third_party_cli", description=(
        "Run an exported SAINS SSP package in libcosim or ecos and print the final filter outputs "
        "(or save every step's values with --result FILE.npz)."))
    p.add_argument("master", choices=MASTERS)
    p.add_argument("ssp", type=Path)
    p.add_argument("--n-steps", type=int, default=None)
    p.add_argument("--step-size-s", type=float, default=None)
    p.add_argument("--parameter-set", default=None)
    p.add_argument("--variables", default=None, help="comma-separated component.variable list")
    p.add_argument("--result", type=Path, default=None)
    args = p.parse_args(argv)
    variables = DEFAULT_VARIABLES
    if args.variables:
        variables = tuple(tuple(x.split(".", 1)) for x in args.variables.split(","))
    try:
        if args.result is not None:  # the child of run_master: run here
            ssp, dt, n, pset = _resolve_run(args.ssp, args.step_size_s, args.n_steps, args.parameter_set)
            run = _run_here(args.master, ssp, dt, n, pset, variables)
        else:  # from the command line: isolated, like run_master
            run = run_master(args.master, args.ssp, args.n_steps, args.step_size_s, args.parameter_set, variables)
    except SainsInputError as exc:
        print(f"third_party: error: {exc}", file=sys.stderr)
        return 2
    except ThirdPartyError as exc:
        print(f"third_party: {exc}", file=sys.stderr)
        return 1
    if args.result is not None:
        meta = {"parameter_set": run.parameter_set, "parameters_checked": run.parameters_checked,
                "wall_s": run.wall_s}
        arrays = {f"v:{k}": v for k, v in run.values.items()}
        np.savez(args.result, time_s=run.time_s, meta=np.array(json.dumps(meta)), **arrays)
    else:
        print(f"{run.master}: {run.n_steps} steps of {run.step_size_s:g} s in {run.wall_s:.2f} s, parameter set "
              f"{run.parameter_set!r} ({run.parameters_checked} parameters verified)")
        for k, v in run.values.items():
            print(f"  {k:28s} {float(v[-1])!r}")
    return 0


if __name__ == "__main__":
    sys.exit(_main())
