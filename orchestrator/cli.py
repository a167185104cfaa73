"""The ``orchestrate`` command: run the paper's scenarios and studies.

User errors (an unknown scenario, a bad field, an unwritable directory) print
one line and exit with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sains.errors import SainsInputError

from .scenario import list_scenarios, load_scenario

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _positive_float(name: str):
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}={text!r}: must be a positive number") from None
        if not v > 0 or v != v or v == float("inf"):
            raise argparse.ArgumentTypeError(f"{name}={text!r}: must be a positive number")
        return v
    return conv


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed={text!r}: must be a non-negative integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"seed={text!r}: must be a non-negative integer")
    return v


def _run_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="orchestrate", description=(
        "Run a SAINS co-simulation scenario: the vehicle, IMU, star camera, altimeter, odometer and EKF "
        "stepped together. SCENARIO is a built-in name (see --list) or a path to a scenario TOML file."))
    p.add_argument("scenario", nargs="?", help="scenario name or TOML file")
    p.add_argument("--list", action="store_true", help="list the built-in scenarios and exit")
    p.add_argument("--duration-s", type=_positive_float("duration-s"), default=None,
                   help="simulated time in seconds (default: the scenario's, 1000)")
    p.add_argument("--seed", type=_seed, default=None, help="scenario seed (default: the scenario's)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default results/<scenario>-<UTC timestamp>)")
    p.add_argument("--backend", choices=("inprocess",), default="inprocess",
                   help="inprocess: the blocks run directly in this process")
    p.add_argument("--coupling", choices=("gauss-seidel", "jacobi"), default=None,
                   help="master coupling order (default: the scenario's, gauss-seidel)")
    p.add_argument("--no-plot", action="store_true", help="skip position_errors.png")
    return p


def _print_list() -> None:
    for name in list_scenarios():
        scn = load_scenario(name)
        print(f"{name:26s} {scn['scenario'].get('description', '')}")


def cmd_run(argv: list[str]) -> int:
    args = _run_parser().parse_args(argv)
    if args.list:
        _print_list()
        return 0
    if not args.scenario:
        _run_parser().error("a scenario is required (see --list)")
    from .run import prepare_out_dir, run_scenario

    scn = load_scenario(args.scenario)
    scn = scn.with_overrides(seed=args.seed, duration_s=args.duration_s, coupling=args.coupling)
    out = prepare_out_dir(args.out, scn.name)
    res = run_scenario(scn, out, backend=args.backend, progress=True, plot=not args.no_plot)
    s = res.summary
    f = s["final"]
    if s["error"]:
        print(f"orchestrate: run stopped at t = {s['duration_s']:g} s: component {s['error']['component']}: "
              f"{s['error']['message']}", file=sys.stderr)
        print(f"results up to that point are in {out}", file=sys.stderr)
        return 1
    print(f"{scn.name}: {s['duration_s']:g} s simulated in {s['wall_s']:.2f} s "
          f"(real-time factor {s['real_time_factor']:.0f}), seed {s['seed']}, backend {s['backend']}")
    print(f"  final 1-sigma: north {f['sigma_north_m']:.1f} m, east {f['sigma_east_m']:.1f} m, "
          f"up {f['sigma_up_m']:.3f} m, horizontal {f['sigma_horizontal_m']:.1f} m")
    print(f"  final error:   north {f['error_north_m']:.1f} m, east {f['error_east_m']:.1f} m, "
          f"up {f['error_up_m']:.3f} m")
    fl = s["analytic_floor"]
    paper = s["paper"]["sigma_horizontal_m"]
    print(f"  analytic floor R*b/g: {fl['sigma_horizontal_m']:.1f} m horizontal"
          + (f"; paper: {paper:g} m" if paper else ""))
    print(f"  outputs: {out}/timeseries.csv, summary.json" + ("" if args.no_plot else ", position_errors.png"))
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return cmd_run(argv)
    except SainsInputError as exc:
        print(f"orchestrate: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("orchestrate: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
