"""Run one scenario: system description, backend, master, recording, outputs."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sains.errors import SainsInputError

from .master import ComponentError, InProcessComponent, Master, RunStatus
from .results import (Recorder, analytic_floor, derive, plot_position_errors, versions, write_json,
                      write_timeseries)
from .scenario import COMPONENTS, Scenario, imu_spec, resolve, step_multiples
from .ssp import read_ssd, standard_system, write_ssd

__all__ = ["RunResult", "run_scenario", "prepare_out_dir", "build_system"]


@dataclass
class RunResult:
    out_dir: Path | None
    summary: dict
    table: dict[str, np.ndarray]
    status: RunStatus


def prepare_out_dir(out: Path | None, scenario_name: str, results_root: Path = Path("results")) -> Path:
    """A fresh output directory; an existing non-empty one is refused (earlier results stay intact)."""
    if out is None:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        out = results_root / f"{scenario_name}-{stamp}"
        k = 1
        while out.exists():
            out = results_root / f"{scenario_name}-{stamp}-{k}"
            k += 1
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise SainsInputError("out", str(out), "already exists and is not empty; choose a new directory "
                              "(earlier results are never overwritten)")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise SainsInputError("out", str(out), f"is not writable ({exc.strerror})") from None
    return out


def make_adapters(system, backend: str) -> dict:
    """One adapter per component of the system, for the chosen backend."""
    if backend == "inprocess":
        from sains.blocks import BLOCKS
        return {c.name: InProcessComponent(c.name, BLOCKS[c.name]) for c in system.components}
    if backend == "fmu":
        from .fmu_backend import FmuComponent
        base = system.path.parent if system.path is not None else Path.cwd()
        adapters = {}
        try:
            for c in system.components:
                src = Path(c.source)
                adapters[c.name] = FmuComponent(c.name, src if src.is_absolute() else base / src)
        except BaseException:
            for a in adapters.values():
                a.terminate()
            raise
        return adapters
    raise SainsInputError("backend", backend, "allowed values are fmu, inprocess")


def required_interface(component: str) -> dict[str, tuple[str, str]]:
    """The variables a component slot must offer: those its connections use."""
    from sains.blocks import BLOCKS

    from .ssp import STANDARD_CONNECTIONS, expand_connections

    types = {s.name: s.port.type for s in BLOCKS[component].scalars()}
    need: dict[str, tuple[str, str]] = {}
    for a, pa, b, pb in expand_connections(BLOCKS, STANDARD_CONNECTIONS):
        if a == component:
            need[pa] = (types[pa], "output")
        if b == component:
            need[pb] = (types[pb], "input")
    return need


def fmu_sources(scn: Scenario, build_dir: Path | None = None) -> dict[str, str]:
    """Absolute FMU path of every component: built (if out of date) or the scenario's swap.

    A swapped FMU is checked before the run: it must exist, be a safe FMI 2.0
    co-simulation FMU, and offer every variable the slot's connections use.
    """
    import os

    from fmus.build import DEFAULT_BUILD_DIR, build_fmu

    from .fmu_backend import check_interface, open_fmu

    build_dir = Path(build_dir or os.environ.get("SAINS_BUILD_DIR") or DEFAULT_BUILD_DIR)
    base = Path(scn.source).parent if scn.source != "built-in" else Path.cwd()
    out = {}
    for comp in COMPONENTS:
        swap = scn["components"].get(comp)
        if swap is None:
            out[comp] = str(build_fmu(comp, build_dir).resolve())
            continue
        p = Path(swap)
        p = p if p.is_absolute() else (base / p)
        try:
            md = open_fmu(p)
        except SainsInputError as exc:
            raise SainsInputError(f"scenario components.{comp}", swap, exc.allowed) from None
        check_interface(comp, md, required_interface(comp))
        out[comp] = str(p.resolve())
    return out


def build_system(scn: Scenario, sources: dict[str, str] | None = None, interfaces=None):
    params = resolve(scn)
    mult = step_multiples(scn)
    return standard_system(scn.name, params, mult, sources=sources, interfaces=interfaces)


def _summary(scn: Scenario, table: dict[str, np.ndarray], status: RunStatus, backend: str, ssd_path: Path | None,
             extra: dict | None = None) -> dict:
    s = scn["scenario"]
    final = {}
    if len(table.get("time_s", [])):
        k = -1
        for key in ("sigma_north_m", "sigma_east_m", "sigma_up_m", "sigma_horizontal_m", "error_north_m",
                    "error_east_m", "error_up_m", "error_horizontal_m", "nees_pos", "time_s"):
            if key in table:
                final[key] = float(table[key][k])
        for key in ("n_star_accepted", "n_star_rejected", "n_star_invalid", "n_alt_accepted", "n_alt_rejected",
                    "n_zupt_accepted", "n_zupt_rejected", "n_invalid_input", "filter_ok"):
            if key in table:
                final[key] = int(table[key][k])
    label, spec = imu_spec(scn)
    lat = scn["site"]["lat_deg"] * math.pi / 180
    from sains.bodies import get_body
    from sains.gravity import GravityModel
    body = get_body(s["body"], s["pck"])
    gkey = scn["gravity"]["truth_field"]
    grav = GravityModel(body, body.default_gravity if gkey == "default" else gkey, scn["gravity"]["truth_degree"])
    from sains.ins import specific_force_l_stationary
    f = float(np.linalg.norm(specific_force_l_stationary(
        body, grav.gravitation_l(lat, scn["site"]["lon_deg"] * math.pi / 180, scn["site"]["h_m"]), lat,
        scn["site"]["h_m"])))
    st = scn["star_sensor"]
    floor = analytic_floor(s["body"], lat, scn["site"]["h_m"], f, spec["accel_bias_sigma_mps2"],
                           spec["accel_nonorth_sigma_rad"] if scn["imu"]["errors_enabled"] else 0.0,
                           st["bias_arcsec"] * math.pi / 648000 if st["errors_enabled"] else 0.0,
                           st["nonorth_arcsec"] * math.pi / 648000 if st["errors_enabled"] else 0.0, s["pck"])
    out = {
        "scenario": scn.name,
        "scenario_source": scn.source,
        "description": s.get("description", ""),
        "seed": scn.seed,
        "duration_s": float(status.t_s),
        "requested_duration_s": s["duration_s"],
        "step_size_s": s["step_size_s"],
        "coupling": s["coupling"],
        "backend": backend,
        "body": s["body"],
        "rotation_model": body.model,
        "imu": label,
        "gravity": {"truth": grav.describe(), "filter_field": scn["gravity"]["filter_field"],
                    "filter_degree": scn["gravity"]["filter_degree"]},
        "final": final,
        "paper": {"figure": s.get("paper_figure", ""), "sigma_horizontal_m": s.get("paper_sigma_horizontal_m")},
        "analytic_floor": floor,
        "wall_s": status.wall_s,
        "real_time_factor": (status.t_s / status.wall_s) if status.wall_s > 0 else None,
        "completed": status.error is None and abs(status.t_s - s["duration_s"]) < 1e-6,
        "error": None if status.error is None else {"component": status.error.component,
                                                     "message": status.error.message},
        "versions": versions(),
        "system_description": str(ssd_path) if ssd_path else None,
        "scenario_values": scn.as_dict(),
    }
    if extra:
        out.update(extra)
    return out


def run_scenario(scn: Scenario, out_dir: Path | None, backend: str = "inprocess", progress: bool = False,
                 adapters_factory=None, realtime_factor: float | None = None, plot: bool = True,
                 write: bool = True, checkpoint_every_s: float | None = None) -> RunResult:
    """Run a scenario end to end and (if ``write``) store its outputs in ``out_dir``."""
    s = scn["scenario"]
    dt = s["step_size_s"]
    n_steps = int(round(s["duration_s"] / dt))
    if abs(n_steps * dt - s["duration_s"]) > 1e-9 * max(1.0, s["duration_s"]):
        raise SainsInputError("scenario scenario.duration_s", s["duration_s"],
                              f"must be a whole number of steps of {dt:g} s")
    sources = fmu_sources(scn) if backend == "fmu" and adapters_factory is None else None
    if backend == "inprocess" and scn["components"]:
        name = next(iter(scn["components"]))
        raise SainsInputError(f"scenario components.{name}", scn["components"][name],
                              "swapping a component for another FMU needs --backend fmu")
    system = build_system(scn, sources=sources)
    ssd_path = None
    if write and out_dir is not None:
        ssd_path = write_ssd(system, out_dir / "SystemStructure.ssd", 0.0, s["duration_s"], dt)
        system = read_ssd(ssd_path)  # the run goes through the written description
        (out_dir / "scenario.toml").write_text(scn.text or "")
    if adapters_factory is None:
        adapters = make_adapters(system, backend)
    else:
        adapters = adapters_factory(system)
    master = Master(system, adapters, dt, s["coupling"])
    rec = Recorder(adapters)
    status = RunStatus()
    t0 = time.perf_counter()
    try:
        master.initialize(0.0)
    except ComponentError as exc:
        status.error = exc
    rec_every = max(1, int(round(s["record_interval_s"] / dt)))
    if status.error is None:
        rec.record(0.0)
        bar = None
        if progress and sys.stderr.isatty():
            from tqdm import tqdm
            bar = tqdm(total=n_steps, unit="step", desc=scn.name, mininterval=0.5, leave=False)

        def on_step(k: int, t: float) -> None:
            if k % rec_every == 0:
                rec.record(t)
            if bar is not None and k % 100 == 0:
                bar.update(100)

        master.run(n_steps, on_step=on_step, realtime_factor=realtime_factor, status=status)
        if bar is not None:
            bar.close()
        if status.error is not None and (not rec.rows or rec.rows[-1][0] != status.t_s):
            rec.record(status.t_s)
    status.wall_s = time.perf_counter() - t0
    master.terminate()
    table = derive(rec.table(), s["body"], s["pck"]) if rec.rows else {}
    summary = _summary(scn, table, status, backend, ssd_path)
    if realtime_factor:
        summary["realtime"] = {"factor": realtime_factor, "overruns": status.overruns,
                               "worst_lag_s": status.worst_lag_s}
    if write and out_dir is not None:
        if table:
            write_timeseries(out_dir / "timeseries.csv", table)
            if plot:
                plot_position_errors(out_dir / "position_errors.png", table,
                                     f"{scn.name}: {summary['description']}")
        write_json(out_dir / "summary.json", summary)
    return RunResult(out_dir, summary, table, status)

