"""The reproduction report: the paper's five cases, its error budget, and optionally a Monte Carlo study.

    orchestrate report [--monte-carlo N] [--out DIR] [--duration-s T] [--backend fmu|inprocess] [--paper-only]

:func:`run_report` runs the paper's cases (:func:`orchestrator.cases.paper_cases`,
Figures 2-6) two at a time on two cores, the
mars_ln100s error budget (Tables 3 and 4; always the in-process filter, whose
gains it stores), and with ``--monte-carlo N`` an N-run consistency study of
mars_ln100s (:func:`orchestrator.montecarlo.run_study`, two workers).  Writes
``DIR/report.html`` (self-contained: every figure embedded as a base64 PNG)
and ``DIR/report.md`` (figures linked from the run directories beside it),
and, unless ``--paper-only``, the scenarios that go beyond the paper (indexing, traverses:
:mod:`orchestrator.report_beyond`) beside their paper cases, with the indexed scenario's budget;
each figure and table beside the paper's numbers, the analytic floors, the
versions, seeds and the commands that made them.  Each case's own outputs
are in ``DIR/<scenario>/``, the budget in ``DIR/budget/``, the study in
``DIR/montecarlo/``.
"""

from __future__ import annotations

import inspect
import math
import shlex
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from sains.errors import SainsInputError

from .budget_doc import budget_blocks
from .cases import paper_cases
from .document import fmt_m, render_html, render_markdown
from .report_beyond import BEYOND_BUDGET_SCENARIO, beyond_blocks

__all__ = ["run_report", "make_report", "report_blocks", "BUDGET_SCENARIO", "MONTE_CARLO_SCENARIO"]

BUDGET_SCENARIO = "mars_ln100s"
MONTE_CARLO_SCENARIO = "mars_ln100s"


def _run_case(scn, out_dir: str, backend: str) -> dict:
    """One case, in a worker process: its summary (the run writes its own directory)."""
    from .run import run_scenario

    res = run_scenario(scn, Path(out_dir), backend=backend, plot=True)
    return res.summary


def _run_budget(scn, out_dir: str, command: str) -> dict:
    from .budget import run_budget

    return run_budget(scn, Path(out_dir), command=command)


def _rel(a, b) -> str:
    try:
        return f"{100 * (a / b - 1):+.1f} %"
    except (TypeError, ZeroDivisionError):
        return "—"


def _case_command(name: str, s: dict, backend: str, out: Path) -> str:
    return (f"orchestrate {name} --duration-s {s['requested_duration_s']:g} --seed {s['seed']} --backend {backend} "
            f"--out {shlex.quote(str(out / name))}")


def _mc_final(mc: dict, axis: str, key: str):
    """The study's final per-axis statistic (tolerates a flat key layout too)."""
    fin = mc.get("final", {})
    if isinstance(fin, dict) and isinstance(fin.get(axis), dict) and key in fin[axis]:
        return fin[axis][key]
    return mc.get(f"final_{axis}_{key}", mc.get(f"{key.replace('_m', '')}_{axis}_m"))


def report_blocks(out: Path, summaries: dict, budget: dict | None, mc: dict | None, meta: dict) -> list:
    """The report as document blocks (see :mod:`orchestrator.document`)."""
    B: list = [("h", 1, "sains: reproduction of Malay, Gaylor & Davis, stellar-aided inertial navigation")]
    B.append(("p", f"Generated {meta['utc']} by `{meta['command']}` (wall time {meta['wall_s']:.0f} s). "
                   f"Simulated duration {meta['duration_text']}, backend `{meta['backend']}` for the five cases "
                   "(the error budget always runs the in-process filter, whose gains it stores). Paper: "
                   "Figures 2–6 (position errors of five stationary cases at 0° N 0° E, star frames every 2 s) "
                   "and Tables 3–4 (the Mars LN-100S error budget at 1000 s)."))
    # -- the five cases
    B.append(("h", 2, "The five cases against the paper and the analytic floors"))
    rows = []
    for case in paper_cases():
        name, fig, paper_m, paper_txt = case.name, case.figure, case.sigma_horizontal_m, case.sigma_text
        s = summaries.get(name)
        if s is None:
            rows.append([fig, name, paper_txt] + ["not run"] * 8)
            continue
        f, fl = s["final"], s["analytic_floor"]
        sh = f.get("sigma_horizontal_m")
        rows.append([fig, f"`{name}`", paper_txt, fmt_m(fl["sigma_horizontal_m"]),
                     fmt_m(fl["generalised_sigma_horizontal_m"]), fmt_m(sh),
                     _rel(sh, fl["sigma_horizontal_m"]), _rel(sh, paper_m),
                     f"{f.get('sigma_up_m', float('nan')):.3f} m",
                     f"{f.get('error_north_m', float('nan')):.0f} / {f.get('error_east_m', float('nan')):.0f} m",
                     f"{s['duration_s']:g} s" + ("" if s.get("completed") else " (stopped: see below)")])
    B.append(("table", ["Paper", "scenario", "paper σ_H", "floor R·σ_b/g", "generalised floor", "sains σ_H",
                        "vs floor", "vs paper", "sains σ_up", "error N / E", "simulated"], rows))
    B.append(("p", "σ_H is the final horizontal 1σ (RSS of north and east) of the filter. The floor is what a "
                   "stationary filter cannot tell from tilt: a horizontal accelerometer bias b looks like a tilt "
                   "b/g, which the star fix turns into a position error R·b/g per axis (√2 of it horizontally). "
                   "The generalised floor adds the other tilt-like constants of a stationary, zenith-pointing "
                   "system: the accelerometer non-orthogonality and the star camera's bias and non-orthogonality. "
                   "Both are summary['analytic_floor'] of each run. The paper's values are at 1000 s."))
    B.extend(_realistic_blocks(summaries))
    for case in paper_cases():
        name, fig, paper_txt = case.name, case.figure, case.sigma_text
        s = summaries.get(name)
        B.append(("h", 3, f"{fig} — {name}" + (f": {s['description']}" if s and s.get("description") else "")))
        if s is None:
            B.append(("p", "Not run."))
            continue
        png = out / name / "position_errors.png"
        if png.exists():
            B.append(("img", str(png), f"{fig}: {name} position errors"))
        f, fl = s["final"], s["analytic_floor"]
        B.append(("p", f"Paper ({fig}): **{paper_txt}**. sains at {s['duration_s']:g} s: σ_H "
                       f"**{fmt_m(f.get('sigma_horizontal_m'))}** (north {f.get('sigma_north_m', 0):.1f} m, east "
                       f"{f.get('sigma_east_m', 0):.1f} m, up {f.get('sigma_up_m', 0):.3f} m); floor R·σ_b/g "
                       f"{fmt_m(fl['sigma_horizontal_m'])} ({fl['north_m']:.0f} m north, {fl['east_m']:.0f} m "
                       f"east, g = {fl['specific_force_mps2']:.4f} m/s²), generalised floor "
                       f"{fmt_m(fl['generalised_sigma_horizontal_m'])}. IMU {s.get('imu')}, seed {s['seed']}, "
                       f"backend {s['backend']}, {s['wall_s']:.1f} s wall."))
        if s.get("error"):
            B.append(("p", f"**The run stopped** at {s['duration_s']:g} s: component {s['error']['component']}: "
                           f"{s['error']['message']}"))
        B.append(("p", f"Command: `{_case_command(name, s, s['backend'], out)}`"))
    # -- the budget
    if budget is not None:
        B.extend(budget_blocks(budget, level=2, command=budget.get("command")))
    # -- Monte Carlo
    if mc is not None:
        B.append(("h", 2, f"Monte Carlo consistency: {mc.get('scenario', MONTE_CARLO_SCENARIO)}, "
                          f"{mc.get('runs')} runs"))
        B.append(("p", "The paper: 'The mean values of the estimation errors are zero and the square root of the "
                       "covariance are equal to the standard deviations.' Final-time statistics over the ensemble:"))
        rows = []
        for a in ("north", "east", "up"):
            m, sd, sg = (_mc_final(mc, a, "mean_error_m"), _mc_final(mc, a, "sample_std_m"),
                         _mc_final(mc, a, "mean_sigma_m"))
            n = mc.get("runs") or 0
            bound = 3 * sd / math.sqrt(n) if isinstance(sd, (int, float)) and n > 1 else None
            rows.append([a, _num(m), _num(bound), _num(sd), _num(sg),
                         f"{sd / sg:.3f}" if isinstance(sd, (int, float)) and sg else "—"])
        B.append(("table", ["axis", "mean error (m)", "±3σ/√N (m)", "sample std (m)", "mean filter σ (m)",
                            "std / σ"], rows))
        an, lo, hi = mc.get("anees"), mc.get("anees_95_lower"), mc.get("anees_95_upper")
        an_final = an[-1] if isinstance(an, (list, tuple)) else an
        txt = (f"Average position NEES at the final time {_num(an_final, '.3f')}, 95% χ² band "
               f"[{_num(lo, '.3f')}, {_num(hi, '.3f')}] (3 degrees of freedom).")
        if isinstance(mc.get("anees_inside_band_fraction_of_time"), (int, float)):
            txt += f" Inside the band for {100 * mc['anees_inside_band_fraction_of_time']:.0f} % of the record times."
        B.append(("p", txt))
        for png, alt in (("ensemble_errors.png", "ensemble errors"), ("anees.png", "ANEES")):
            p = out / "montecarlo" / png
            if p.exists():
                B.append(("img", str(p), alt))
        B.append(("p", f"Command: `{meta['mc_command']}`"))
    # -- reproducibility
    B.append(("h", 2, "Reproducibility"))
    B.append(("p", "The report, and the equivalent single commands that make each part of it:"))
    cmds = [meta["command"]] + [_case_command(n, summaries[n], summaries[n]["backend"], out)
                                for n in (c.name for c in paper_cases()) if n in summaries]
    if budget is not None and budget.get("command"):
        cmds.append(budget["command"])
    if mc is not None:
        cmds.append(meta["mc_command"])
    B.append(("pre", "\n".join(cmds)))
    from .scenario import component_seeds

    rows = []
    for n in (c.name for c in paper_cases()):
        s = summaries.get(n)
        if s is None:
            continue
        cs = component_seeds(int(s["seed"]))
        rows.append([f"`{n}`", str(s["seed"]), ", ".join(f"{k} {v}" for k, v in cs.items())])
    B.append(("p", "Seeds: one scenario seed per case; each component's seed is drawn from it by "
                   "numpy.random.SeedSequence (orchestrator.scenario.component_seeds)."))
    B.append(("table", ["scenario", "seed", "component seeds"], rows))
    vers = next((s.get("versions") for s in summaries.values() if s.get("versions")), None) or meta["versions"]
    B.append(("table", ["package", "version"], [[k, f"`{v}`"] for k, v in vers.items()]))
    return B


def _num(x, fmt: str = ".2f") -> str:
    return format(x, fmt) if isinstance(x, (int, float)) and math.isfinite(x) else "—"


def _realistic_blocks(summaries: dict) -> list:
    """The paper's assumption (the world is the filter's models) beside an independent world."""
    rows = []
    for case in paper_cases():
        p, r = summaries.get(case.name), summaries.get(case.name + REALISTIC)
        if p is None or r is None:
            continue
        fp, fr = p["final"], r["final"]
        astro_s = math.hypot(fr.get("sigma_astro_north_m", math.nan), fr.get("sigma_astro_east_m", math.nan))
        astro_e = math.hypot(fr.get("astro_error_north_m", math.nan), fr.get("astro_error_east_m", math.nan))
        rows.append([case.figure, f"`{case.name}`", case.sigma_text, fmt_m(fp.get("sigma_horizontal_m")),
                     fmt_m(fp.get("error_horizontal_m")), fmt_m(fr.get("sigma_horizontal_m")),
                     fmt_m(fr.get("error_horizontal_m")), f"{fr.get('nees_pos', math.nan):.2f}",
                     fmt_m(astro_s), fmt_m(astro_e)])
    if not rows:
        return []
    return [("h", 2, "The paper's assumption against an independent world"),
            ("table", ["Paper", "scenario", "paper σ_H", "paper-mode σ_H", "error_H", "realistic σ_H", "error_H",
                       "NEES", "astronomic σ_H", "astronomic error_H"], rows),
            ("p", "Paper mode (`[truth] mode = \"filter\"`) is the paper's assumption: the simulated world uses "
                  "the filter's own gravity field (5×5), rotation model, catalogue and clock. The `_realistic` "
                  "twin gives the world its own models (GMM-3 degree 120 / LP165P degree 165, IAU 2015 / DE421 "
                  "rotation, Hipparcos 2 catalogue errors, star-camera time-tag errors), and the filter carries "
                  "what it does not know: the deflection of the vertical and the vertical gravity its field "
                  "omits and the rotation between the two planet-fixed frames (orchestrator/truth.py). The "
                  "astronomic solution (the plumb line's direction, what stars and accelerometers measure) "
                  "does not contain the deflection error.")]


REALISTIC = "_realistic"


def make_report(out: Path, summaries: dict, budget: dict | None, mc: dict | None, meta: dict,
                beyond_budget: dict | None = None) -> tuple[Path, Path]:
    blocks = report_blocks(out, summaries, budget, mc, meta)
    k = next(i for i, b in enumerate(blocks) if b[:3] == ("h", 2, "Reproducibility"))
    blocks[k:k] = beyond_blocks(out, summaries, budget, beyond_budget)
    md, html = out / "report.md", out / "report.html"
    from .outdir import write_bytes_atomic
    write_bytes_atomic(md, render_markdown(blocks, base=out).encode())
    write_bytes_atomic(html, render_html(blocks, "sains reproduction report").encode())
    return html, md


def run_report(out: Path, argv: list[str], duration_s: float | None = None, backend: str = "fmu",
               monte_carlo: int | None = None, paper_only: bool = False) -> tuple[Path, Path]:
    """Run the cases, the budget and (with ``monte_carlo``) the study; write the report into ``out``.

    ``argv`` is the report command's arguments, recorded in the report.
    """
    from .results import versions
    from .run import prepare_out_dir
    from .scenario import load_scenario

    t0 = time.perf_counter()
    names = [c.name for c in paper_cases()]
    names += [n + REALISTIC for n in names]  # each paper case's twin with an independent world
    if not paper_only:
        from .cases import beyond_cases
        names += [c.name for c in beyond_cases()]
    scns = {name: load_scenario(name).with_overrides(duration_s=duration_s) for name in names}
    if backend == "fmu":  # build or check every FMU once, before any worker starts
        from .system import fmu_sources
        for scn in scns.values():
            fmu_sources(scn)
    run_study = None
    if monte_carlo:
        try:
            from .montecarlo import run_study
        except ImportError as exc:
            raise SainsInputError("monte-carlo", monte_carlo,
                                  f"orchestrator.montecarlo is not available ({exc})") from None
    out = prepare_out_dir(out, "report")
    command = "orchestrate report " + " ".join(shlex.quote(a) for a in argv)
    bscn = scns[BUDGET_SCENARIO]
    bdur = bscn["scenario"]["duration_s"]
    budget_cmd = (f"orchestrate budget {BUDGET_SCENARIO} --duration-s {bdur:g} --seed {bscn.seed} "
                  f"--out {shlex.quote(str(out / 'budget'))}")
    xscn = None if paper_only else scns[BEYOND_BUDGET_SCENARIO]
    summaries: dict = {}
    with ProcessPoolExecutor(2) as ex:
        futs = {name: ex.submit(_run_case, scns[name], str(out / name), backend) for name in names}
        fut_b = ex.submit(_run_budget, bscn, str(out / "budget"), budget_cmd)
        fut_x = None
        if xscn is not None:
            xdir = out / ("budget_" + xscn.name)
            fut_x = ex.submit(_run_budget, xscn, str(xdir), (
                f"orchestrate budget {xscn.name} --duration-s {xscn['scenario']['duration_s']:g} --seed {xscn.seed} "
                f"--out {shlex.quote(str(xdir))}"))
        for name, fut in futs.items():
            summaries[name] = fut.result()
            s = summaries[name]
            print(f"  {name:24s} sigma_H {s['final'].get('sigma_horizontal_m', float('nan')):8.1f} m "
                  f"(floor {s['analytic_floor']['sigma_horizontal_m']:.0f} m) in {s['wall_s']:.1f} s", flush=True)
        budget = fut_b.result()
        beyond_budget = fut_x.result() if fut_x is not None else None
    mc = None
    mc_cmd = None
    if run_study is not None:
        params = inspect.signature(run_study).parameters
        kw = {k: v for k, v in (("duration_s", duration_s), ("backend", backend)) if k in params}
        mc_cmd = (f"orchestrate {MONTE_CARLO_SCENARIO} --monte-carlo {monte_carlo} --workers 2 "
                  f"--backend {backend} "
                  + (f"--duration-s {duration_s:g} " if duration_s else "")
                  + f"--out {shlex.quote(str(out / 'montecarlo'))}")
        mc = run_study(MONTE_CARLO_SCENARIO, monte_carlo, out / "montecarlo", workers=2, **kw)
    meta = {"utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "command": command,
            "wall_s": time.perf_counter() - t0, "backend": backend,
            "duration_text": f"{duration_s:g} s" if duration_s else "1000 s (the scenarios')",
            "versions": versions(), "mc_command": mc_cmd}
    return make_report(out, summaries, budget, mc, meta, beyond_budget)
