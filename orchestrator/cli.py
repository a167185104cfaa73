"""The ``orchestrate`` command: run the paper's scenarios and studies.

    orchestrate SCENARIO [options]        run one scenario (FMU backend by default)
    orchestrate build [--out DIR]         build every FMU
    orchestrate export SCENARIO --out DIR write DIR/SCENARIO.ssp and DIR/experiment.json
    orchestrate resume DIR                continue a checkpointed run
    orchestrate rig SCENARIO --target H:P  stream sensor packets to a run with --hil
    orchestrate budget SCENARIO           the paper's error budget (Tables 3-4)
    orchestrate report [--monte-carlo N]  the reproduction report (Figures 2-6, Tables 3-4)

User errors (an unknown scenario, a bad field, an unwritable directory, a bad
FMU, a component that rejects its parameters at initialisation) print one line
and exit with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import gc
import sys
from pathlib import Path

from sains.argtypes import EXIT_USAGE, OneLineParser, nonnegative_int, positive_float, positive_int
from sains.errors import SainsInputError



def load_scenario(name_or_path: str):
    """:func:`orchestrator.scenario.load_scenario`, imported on first use (the import is slow; a Ctrl-C
    during it is then caught by :func:`main`)."""
    from .scenario import load_scenario as load
    return load(name_or_path)

_seed = nonnegative_int("seed")


def _run_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="orchestrate", description=(
        "Run a SAINS co-simulation scenario: the vehicle, IMU, star camera, altimeter, odometer and EKF "
        "stepped together. SCENARIO is a built-in name (see --list) or a path to a scenario TOML file. "
        "Other commands: 'orchestrate build', 'orchestrate export SCENARIO --out DIR', "
        "'orchestrate resume DIR', 'orchestrate budget SCENARIO', 'orchestrate report' (each with --help)."))
    p.add_argument("scenario", nargs="?", help="scenario name or TOML file")
    p.add_argument("--list", action="store_true", help="list the built-in scenarios and exit")
    p.add_argument("--describe", metavar="BLOCK",
                   help="list every parameter of a block (vehicle, imu, star_sensor, altimeter, odometer, ekf): "
                        "scenario key, FMU variable, units, default and range, then exit")
    p.add_argument("--duration-s", type=positive_float("duration-s"), default=None,
                   help="simulated time in seconds (default: the scenario's, 1000)")
    p.add_argument("--seed", type=_seed, default=None, help="scenario seed (default: the scenario's)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default results/<scenario>-<UTC timestamp>)")
    p.add_argument("--backend", choices=("fmu", "inprocess"), default="fmu",
                   help="fmu (default): every block an FMI 2.0 FMU stepped through fmpy, built automatically "
                        "when its sources change; inprocess: the same blocks called directly")
    p.add_argument("--coupling", choices=("gauss-seidel", "jacobi"), default=None,
                   help="master coupling order (default: the scenario's, gauss-seidel)")
    p.add_argument("--realtime", nargs="?", type=positive_float("realtime"), const=1.0, default=None,
                   metavar="FACTOR", help="pace the master to the wall clock (FACTOR times real time, default 1); "
                                          "overruns are reported in summary.json")
    p.add_argument("--checkpoint-every-s", type=positive_float("checkpoint-every-s"), default=None,
                   help="save every component's serialized state every N simulated seconds "
                        "(DIR/checkpoints; continue with 'orchestrate resume DIR')")
    p.add_argument("--record-sensors", action="store_true",
                   help="write DIR/sensor_log.csv: every step's sensor outputs, for replay into the filter")
    p.add_argument("--no-plot", action="store_true", help="skip position_errors.png")
    from .hil_ports import DEFAULT_LISTEN  # not .hil: the figure helper starts before numpy's import

    p.add_argument("--hil", nargs="?", const=DEFAULT_LISTEN, default=None, metavar="HOST:PORT",
                   help="hardware in the loop (in-process): the filter takes the sensors from a live UDP stream "
                        f"on PORT..PORT+3 ('orchestrate rig'; default {DEFAULT_LISTEN}), paced by it; latency in "
                        "summary.json")
    p.add_argument("--nav-target", default=None, metavar="HOST:PORT",
                   help="with --hil: where the navigation packets go (default HOST:PORT+4)")
    mc = p.add_argument_group("Monte Carlo (Dask distributed)")
    mc.add_argument("--monte-carlo", type=positive_int("monte-carlo"), default=None, metavar="N",
                    help="run N seeded co-simulations (seeds from SeedSequence(seed).spawn(N)); an interrupted "
                         "study started again with the same --out resumes")
    mc.add_argument("--workers", type=positive_int("workers"), default=None, metavar="W",
                    help="worker processes of the local Dask cluster (default 2)")
    mc.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                    help="use an existing Dask cluster instead of a local one (tcp:// or tls://)")
    mc.add_argument("--dashboard", action="store_true", help="local cluster: serve the Dask dashboard on "
                    "127.0.0.1:8787 (without it the cluster opens no HTTP port)")
    for opt, what in (("ca-file", "CA certificate"), ("cert", "client certificate"), ("key", "client key")):
        mc.add_argument(f"--tls-{opt}", type=Path, default=None, help=f"tls:// scheduler: the {what} (PEM)")
    return p


def _print_list() -> None:
    from .scenario import list_scenarios
    for name in list_scenarios():
        scn = load_scenario(name)
        print(f"{name:26s} {scn['scenario'].get('description', '')}")


def _report(res, out: Path, plot: bool) -> int:
    s = res.summary
    f = s["final"]
    if s["error"] and s["error"].get("phase") == "initialisation":  # rejected before any step: a user error
        msg = " ".join(s["error"]["message"].splitlines())
        print(f"orchestrate: error: component {s['error']['component']}: {msg}", file=sys.stderr)
        return EXIT_USAGE
    if s.get("interrupted"):
        from .signals import EXIT_SIGNAL
        i = s["interrupted"]
        print(f"orchestrate: {i['signal']} at t = {i['t_s']:g} s: results so far and a checkpoint are in {out}; "
              f"continue with 'orchestrate resume {out}'", file=sys.stderr)
        return EXIT_SIGNAL.get(getattr(__import__("signal"), i["signal"]), 130)
    if s["error"]:
        print(f"orchestrate: run stopped at t = {s['duration_s']:g} s: component {s['error']['component']}: "
              f"{s['error']['message']}", file=sys.stderr)
        print(f"orchestrate: results up to that point are in {out}", file=sys.stderr)
        return 1
    print(f"{s['scenario']}: {s['duration_s']:g} s simulated in {s['wall_s']:.2f} s "
          f"(real-time factor {s['real_time_factor']:.0f}), seed {s['seed']}, backend {s['backend']}")
    print(f"  final 1-sigma: north {f['sigma_north_m']:.1f} m, east {f['sigma_east_m']:.1f} m, "
          f"up {f['sigma_up_m']:.3f} m, horizontal {f['sigma_horizontal_m']:.1f} m")
    print(f"  final error:   north {f['error_north_m']:.1f} m, east {f['error_east_m']:.1f} m, "
          f"up {f['error_up_m']:.3f} m")
    if "astro_error_north_m" in f:
        print(f"  astronomic:    error north {f['astro_error_north_m']:.1f} m, east {f['astro_error_east_m']:.1f} m; "
              f"1-sigma north {f['sigma_astro_north_m']:.1f} m, east {f['sigma_astro_east_m']:.1f} m")
    if "truth" in s:
        from .truth import describe_line
        print(describe_line({"truth": s["truth"], "filter": s["filter"]}))
    fl = s["analytic_floor"]
    paper = s["paper"]["sigma_horizontal_m"]
    print(f"  analytic floor R*b/g: {fl['sigma_horizontal_m']:.1f} m horizontal"
          + (f"; paper: {paper:g} m" if paper else ""))
    if "realtime" in s:
        r = s["realtime"]
        print(f"  real-time pacing x{r['factor']:g}: {r['overruns']} overruns, worst lag {r['worst_lag_s']:.4f} s")
    print(f"  outputs: {out}/timeseries.csv, summary.json" + ("" if not plot else ", position_errors.png"))
    return _health_exit(s)


def _health_exit(s: dict) -> int:
    """Exit status 3, with one line saying why, when the filter ends unhealthy (filter_ok = 0)."""
    f = s["final"]
    if f.get("n_star_accepted", 1) + f.get("n_star_rejected", 0) == 0:
        print(f"orchestrate: warning: the run saw no stars in {s['duration_s']:g} s (field of view, elevation "
              "mask, Sun exclusion, magnitude limit or frame interval): no star updates", file=sys.stderr)
    if f.get("filter_ok", 1):
        return 0
    from sains.health import describe_health
    print(f"orchestrate: filter not healthy at t = {s['duration_s']:g} s (filter_ok = 0): "
          f"{describe_health(f.get('health_code', 1))}", file=sys.stderr)
    return 3


def cmd_run(argv: list[str]) -> int:
    args = _run_parser().parse_args(argv)
    if args.list:
        _print_list()
        return 0
    if args.describe:
        from .describe import describe_block
        print(describe_block(args.describe))
        return 0
    if not args.scenario:
        _run_parser().error("a scenario is required (see --list)")
    figures = None
    if not args.no_plot and args.hil is None and args.monte_carlo is None:
        # matplotlib's import on another core, from the start of the run: it pays even for a 1 s in-process
        # run (0.667 against 0.699 s drawn in this process, medians of 21 interleaved rounds), now that the
        # helper starts before numpy's import and ends without the interpreter's teardown
        from .figures import FigureHelper
        figures = FigureHelper()
    try:
        return _run(args, figures)
    finally:
        if figures is not None:
            figures.close()


def _run(args, figures) -> int:
    """:func:`cmd_run` once the arguments are parsed (``figures``: the figure helper, or None)."""
    from .outdir import check_out_dir
    from .run import prepare_out_dir, run_scenario, run_steps

    scn = load_scenario(args.scenario)
    scn = scn.with_overrides(seed=args.seed, duration_s=args.duration_s, coupling=args.coupling)
    from .scenario import resolve
    resolve(scn)  # every model and parameter checked before anything is written
    if args.hil is not None:
        from .hil import cmd_hil
        return cmd_hil(scn, args)
    if args.monte_carlo is not None:
        return _monte_carlo(scn, args)
    if args.workers or args.scheduler:
        _run_parser().error("--workers and --scheduler need --monte-carlo N")
    paths = None
    run_steps(scn, args.checkpoint_every_s, bool(args.realtime) or args.record_sensors)  # whole numbers of steps
    out = check_out_dir(args.out, scn.name)  # a used output directory is refused before an FMU is built
    if args.backend == "fmu":  # build or check every FMU, and the swaps' parameters, before anything is written
        from .system import build_system, fmu_sources
        paths = fmu_sources(scn)
        build_system(scn, paths)
    out = prepare_out_dir(out, scn.name)
    res = run_scenario(scn, out, backend=args.backend, progress=True, plot=not args.no_plot,
                       realtime_factor=args.realtime, checkpoint_every_s=args.checkpoint_every_s,
                       record_sensors=args.record_sensors, fmu_paths=paths,  # checked once, not again
                       figures=figures)
    return _report(res, out, not args.no_plot)


def _monte_carlo(scn, args) -> int:
    from .montecarlo import run_study

    if args.workers and args.scheduler:
        _run_parser().error("give --workers (local cluster) or --scheduler (existing cluster), not both")
    from .dask_cluster import check_address, tls_security

    security = None
    if args.scheduler:
        if check_address(args.scheduler)[0] == "tls" or args.tls_ca_file or args.tls_cert or args.tls_key:
            security = tls_security(args.tls_ca_file, args.tls_cert, args.tls_key)
    elif args.tls_ca_file or args.tls_cert or args.tls_key:
        _run_parser().error("--tls-ca-file, --tls-cert and --tls-key need --scheduler tls://HOST:PORT")
    from .outdir import default_out
    out = args.out or default_out(Path("results"), f"{scn.name}-mc{args.monte_carlo}")
    from .signals import EXIT_SIGNAL, Interrupted
    try:
        mc = run_study(scn, args.monte_carlo, out, workers=args.workers, scheduler=args.scheduler, progress=True,
                       backend=args.backend, security=security, dashboard=args.dashboard)
    except Interrupted as exc:
        n_done = len(list((Path(out) / "runs").glob("*.json")))
        print(f"orchestrate: {exc}: {n_done} of {args.monte_carlo} runs are in {out}; the same command adds the "
              f"rest", file=sys.stderr)
        return EXIT_SIGNAL.get(exc.signum, 130)
    print(f"{scn.name}: {mc['runs']} runs ({mc['runs_computed_now']} computed now) in {mc['wall_s']:.1f} s, "
          f"seed {mc['seed']}")
    for a, f in mc["final"].items():
        print(f"  {a:5s}: mean error {f['mean_error_m']:9.3f} m, sample std {f['sample_std_m']:9.3f} m, "
              f"mean filter sigma {f['mean_sigma_m']:9.3f} m (std/sigma {f['sample_std_over_mean_sigma']:.3f})")
    print(f"  ANEES {mc['anees']:.3f}, 95% band [{mc['anees_95_lower']:.3f}, {mc['anees_95_upper']:.3f}], "
          f"inside the band {100 * mc['anees_inside_band_fraction_of_time']:.1f}% of the time")
    print(f"  outputs: {out}/montecarlo.json, montecarlo_timeseries.csv, ensemble_errors.png, anees.png, runs/")
    return 0


def cmd_build(argv: list[str]) -> int:
    p = OneLineParser(prog="orchestrate build", description="Build every sains FMU (skipped when up to date).")
    p.add_argument("--out", type=Path, default=None, help="output directory (default build/fmus)")
    p.add_argument("--force", action="store_true", help="rebuild even if the sources did not change")
    args = p.parse_args(argv)
    from fmus.build import DEFAULT_BUILD_DIR, FMU_SCRIPTS, build_fmu

    from .outdir import check_path
    from .results import make_writable_dir
    out = make_writable_dir(check_path("out", args.out or DEFAULT_BUILD_DIR))
    for name in FMU_SCRIPTS:
        if not FMU_SCRIPTS[name].exists():
            continue
        path = build_fmu(name, out, force=args.force)
        print(f"{name:16s} {path}")
    return 0


def cmd_export(argv: list[str]) -> int:
    p = OneLineParser(prog="orchestrate export", description=(
        "Export a scenario as an SSP 1.0 package: DIR/<scenario>.ssp (SystemStructure.ssd with the scenario's "
        "parameter set, and resources/*.fmu) and DIR/experiment.json (step_size_s, stop_time_s, seed)."))
    p.add_argument("scenario", help="scenario name or TOML file")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--duration-s", type=positive_float("duration-s"), default=None)
    p.add_argument("--seed", type=_seed, default=None)
    args = p.parse_args(argv)
    from .export import export_ssp
    from .outdir import check_path, make_writable_dir

    # the scenario first (bad input writes nothing), then the directory, before the FMUs are built
    scn = load_scenario(args.scenario).with_overrides(seed=args.seed, duration_s=args.duration_s)
    make_writable_dir(check_path("out", args.out))
    ssp, exp = export_ssp(scn, args.out)
    print(f"{ssp}\n{exp}")
    return 0


def cmd_resume(argv: list[str]) -> int:
    p = OneLineParser(prog="orchestrate resume", description=(
        "Continue a run from its last checkpoint (written with --checkpoint-every-s) to its duration, "
        "or to --duration-s."))
    p.add_argument("dir", type=Path, help="the run's output directory")
    p.add_argument("--duration-s", type=positive_float("duration-s"), default=None)
    args = p.parse_args(argv)
    from .run import resume_run

    res = resume_run(args.dir, args.duration_s, progress=True)
    return _report(res, args.dir, True)


def cmd_budget(argv: list[str]) -> int:
    p = OneLineParser(prog="orchestrate budget", description=(
        "Position error budget in the form of the paper's Tables 3 and 4: run the filter once in-process, store "
        "its gains, and propagate each error source alone through the stored-gain filter. Writes "
        "DIR/budget.json and DIR/budget.md."))
    p.add_argument("scenario", help="scenario name or TOML file")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default results/budget-<scenario>-<UTC timestamp>)")
    p.add_argument("--duration-s", type=positive_float("duration-s"), default=None,
                   help="simulated time in seconds (default: the scenario's, 1000; the paper's budget is at 1000 s)")
    p.add_argument("--seed", type=_seed, default=None, help="scenario seed (default: the scenario's)")
    args = p.parse_args(argv)
    from .budget import VKEYS, run_budget
    from .run import prepare_out_dir

    scn = load_scenario(args.scenario).with_overrides(seed=args.seed, duration_s=args.duration_s)
    out = prepare_out_dir(args.out, f"budget-{scn.name}")
    b = run_budget(scn, out, command="orchestrate budget " + " ".join(argv))
    t, c = b["total"], b["sum_minus_total_relative"]
    print(f"{b['scenario']}: error budget at {b['duration_s']:g} s, seed {b['seed']} "
          f"({b['operations']['propagations']} propagations, {b['operations']['updates']} updates; "
          f"run {b['wall_s']['run']:.1f} s, analysis {b['wall_s']['analysis']:.1f} s)")
    print(f"  {'source':28s} {'lat %':>8s} {'lon %':>8s} {'h %':>8s}")
    for r in b["rows"]:
        if r["modelled"] and max(abs(r["pct_lat"]), abs(r["pct_lon"]), abs(r["pct_h"])) < 0.05:
            continue
        print(f"  {r['key']:28s} {r['pct_lat']:8.2f} {r['pct_lon']:8.2f} {r['pct_h']:8.2f}")
    print(f"  total: lat {t['var_lat_rad2']:.4e} rad2, lon {t['var_lon_rad2']:.4e} rad2, h {t['var_h_m2']:.4e} m2; "
          f"sum - total: {max(abs(c[k]) for k in VKEYS):.1e} relative")
    print(f"  outputs: {out}/budget.json, budget.md")
    return 0


def cmd_report(argv: list[str]) -> int:
    from .report import MONTE_CARLO_SCENARIO

    p = OneLineParser(prog="orchestrate report", description=(
        "Run the paper's five cases (Figures 2-6) and the mars_ln100s error budget (Tables 3-4), the "
        "scenarios that go beyond the paper (indexing, traverses) with their budget, optionally a Monte Carlo "
        "study, and write DIR/report.html (self-contained) and DIR/report.md beside the paper's numbers."))
    p.add_argument("--monte-carlo", type=positive_int("monte-carlo"), default=None, metavar="N",
                   help=f"also run an N-run Monte Carlo consistency study of {MONTE_CARLO_SCENARIO} (2 workers)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default results/report-<UTC timestamp>)")
    p.add_argument("--duration-s", type=positive_float("duration-s"), default=None,
                   help="simulated time of every run (default: the scenarios': 1000 s for the paper's cases, "
                        "1 h indexed, the traverses' own)")
    p.add_argument("--backend", choices=("fmu", "inprocess"), default="fmu",
                   help="backend of the cases and the study (default fmu); the budgets are in-process")
    p.add_argument("--paper-only", action="store_true",
                   help="only the paper's cases and budget, not the indexed and traverse scenarios")
    args = p.parse_args(argv)
    from .report import run_report

    html, md = run_report(args.out, argv, duration_s=args.duration_s, backend=args.backend,
                          monte_carlo=args.monte_carlo, paper_only=args.paper_only)
    print(f"report: {html}\n        {md}")
    return 0


def cmd_rig(argv: list[str]) -> int:
    from .rig import cmd_rig as rig
    return rig(argv)


COMMANDS = {"build": cmd_build, "export": cmd_export, "resume": cmd_resume, "budget": cmd_budget,
            "report": cmd_report, "rig": cmd_rig}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] in COMMANDS:
            return COMMANDS[argv[0]](argv[1:])
        return cmd_run(argv)
    except SainsInputError as exc:
        print(f"orchestrate: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("orchestrate: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, a directory that vanished: one line, no traceback
        where = f": {exc.filename}" if exc.filename else ""
        print(f"orchestrate: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_USAGE


def entry() -> None:
    """The ``orchestrate`` program: :func:`main`, then the process's exit, whose collections skip what
    exists then (gc.freeze): it all dies with the process, its files closed by the commands, and the
    interpreter's last passes over it took 20-30 ms of a run's start-up figure."""
    code = main()
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    entry()
