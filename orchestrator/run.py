"""Run one scenario: start (or resume), advance with checkpoints, finish with the recorded outputs.

The system it runs is assembled by :mod:`orchestrator.system`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sains.errors import SainsInputError
from sains.floors import floors, site_gravity

from .checkpoint import load_latest, rows_of, save_checkpoint
from .master import ComponentError, Master, RunStatus, collector_paused, terminating
from .outdir import prepare_out_dir, write_bytes_atomic
from .signals import Interrupted, StopOnSignal
from .figures import PLOT_COLUMNS, draw_run_figures
from .results import Recorder, derive, versions, write_json
from .stream import CsvTable, LastRow, SensorLog, SeriesStream
from .scenario import Scenario, imu_label, resolve, run_substeps
from .ssp import read_ssd, write_ssd
# the system assembly, also importable from here (tests, export and benchmarks import it from orchestrator.run)
from .truth import models
from .system import build_system, fmu_sources, make_adapters, required_interface, swap_component

__all__ = ["RunResult", "run_scenario", "resume_run", "ScenarioRun", "run_steps", "prepare_out_dir", "SensorLog",
           "build_system", "fmu_sources", "make_adapters", "required_interface", "swap_component"]


@dataclass
class RunResult:
    out_dir: Path | None
    summary: dict
    table: dict[str, np.ndarray]
    status: RunStatus


def _summary(scn: Scenario, table: dict[str, np.ndarray], status: RunStatus, backend: str, ssd_path: Path | None,
             extra: dict | None = None, substeps: int = 1) -> dict:
    s = scn["scenario"]
    params = resolve(scn)
    final = {}
    if len(table.get("time_s", [])):
        k = -1
        for key in ("sigma_north_m", "sigma_east_m", "sigma_up_m", "sigma_horizontal_m", "error_north_m",
                    "error_east_m", "error_up_m", "error_horizontal_m", "nees_pos", "time_s", "astro_error_north_m",
                    "astro_error_east_m", "sigma_astro_north_m", "sigma_astro_east_m"):
            if key in table:
                final[key] = float(table[key][k])
        for key in ("n_star_accepted", "n_star_rejected", "n_star_invalid", "n_star_skipped_moving", "n_alt_accepted",
                    "n_alt_rejected", "n_zupt_accepted", "n_zupt_rejected", "n_speed_accepted", "n_speed_rejected",
                    "n_invalid_input", "filter_ok", "health_code", "n_recoveries_star", "n_recoveries_alt",
                    "n_recoveries_odometer", "star_sensor.n_frames_blurred"):
            if key in table:
                final[key.split(".")[-1]] = int(table[key][k])
        if "distance_true_m" in table:
            final["distance_m"] = float(table["distance_true_m"][k])
    label = imu_label(scn)
    grav = site_gravity(params)
    out = {
        "scenario": scn.name,
        "scenario_source": scn.source,
        "description": s.get("description", ""),
        "seed": scn.seed,
        "duration_s": float(status.t_s),
        "requested_duration_s": s["duration_s"],
        "step_size_s": s["step_size_s"],
        "substeps": substeps,
        "communication_step_s": s["step_size_s"] * substeps,
        "coupling": s["coupling"],
        "backend": backend,
        "body": s["body"],
        "rotation_model": grav.body.model,
        "imu": label,
        **models(scn, params),
        "gravity": {"truth": grav.describe()},
        "final": final,
        "paper": {"figure": s.get("paper_figure", ""), "sigma_horizontal_m": s.get("paper_sigma_horizontal_m")},
        "analytic_floor": floors(params, grav),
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


def _make_master(system, backend: str, coupling: str, dt: float, adapters_factory=None):
    adapters = adapters_factory(system) if adapters_factory is not None else make_adapters(system, backend)
    return Master(system, adapters, dt, coupling), adapters


def run_steps(scn: Scenario, checkpoint_every_s: float | None = None, single: bool = False,
              substeps: int | None = None) -> tuple[int, float, int, int | None]:
    """A run's sub-steps per communication step, that step (s), the number of steps and the checkpoint
    interval in steps (or None), checked: the duration and the interval whole numbers of steps (a
    caller checks them before it writes anything; ``single``: one sub-step, a live or recorded run)."""
    s = scn["scenario"]
    sub = run_substeps(scn, checkpoint_every_s, single=single) if substeps is None else int(substeps)
    dt = s["step_size_s"] * sub
    n_total = int(round(s["duration_s"] / dt))
    if abs(n_total * dt - s["duration_s"]) > 1e-9 * max(1.0, s["duration_s"]):
        raise SainsInputError("scenario scenario.duration_s", s["duration_s"],
                              f"must be a whole number of steps of {dt:g} s")
    every = None
    if checkpoint_every_s is not None:
        every = round(checkpoint_every_s / dt)
        if every < 1 or abs(every * dt - checkpoint_every_s) > 1e-9 * max(1.0, checkpoint_every_s):
            raise SainsInputError("checkpoint-every-s", checkpoint_every_s,
                                  f"must be a positive whole number of steps of {dt:g} s")
    return sub, dt, n_total, every


class ScenarioRun:
    """One scenario run: start (or resume), advance with checkpoints, finish with outputs."""

    def __init__(self, scn: Scenario, out_dir: Path | None, backend: str = "inprocess", progress: bool = False,
                 adapters_factory=None, realtime_factor: float | None = None, plot: bool = True,
                 write: bool = True, checkpoint_every_s: float | None = None, record_sensors: bool = False,
                 fmu_paths: dict[str, str] | None = None, keep_table: bool = True, substeps: int | None = None,
                 figures=None):
        self.scn = scn
        self.keep_table = keep_table  # False (and not written): only the last row is kept (the budget's run)
        self.fmu_paths = fmu_paths  # prebuilt FMUs (e.g. for Monte Carlo workers, which never build)
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.backend = backend
        self.progress = progress
        self.adapters_factory = adapters_factory
        self.realtime_factor = realtime_factor
        self.plot = plot
        #: the helper process that draws the figures (orchestrator.figures.FigureHelper), or None: here
        self.figures = figures
        self.write = write and self.out_dir is not None
        self.checkpoint_every_s = checkpoint_every_s
        self.record_sensors = record_sensors
        s = scn["scenario"]
        #: steps of step_size_s per communication step (given: a resumed run's, or 1 for a live rig)
        self.substeps, self.dt, self.n_total, self.ckpt_every = run_steps(
            scn, checkpoint_every_s, bool(realtime_factor) or record_sensors, substeps)
        self.rec_every = max(1, int(round(s["record_interval_s"] / self.dt)))
        self.status = RunStatus()
        self.failed_initialising = False  # a component's initialisation failed (nothing was stepped)
        self.ssd_path: Path | None = None
        self.adapters: dict = {}  # filled by _build; terminated if the run fails (see terminating)
        self._t_created = time.perf_counter()
        self.summary_extra = None  # a callable returning more summary.json sections (the HIL run's)
        self.interrupted: int | None = None  # the signal that stopped the run (SIGINT, SIGTERM)

    # -- set-up -------------------------------------------------------------------------------
    def _build(self, resume_ssd: Path | None = None) -> None:
        s = self.scn["scenario"]
        if resume_ssd is not None:
            system = read_ssd(resume_ssd)
            self.ssd_path = resume_ssd
        else:
            sources = (self.fmu_paths or fmu_sources(self.scn)
                       if self.backend == "fmu" else None)
            if self.backend == "inprocess" and self.scn["components"]:
                name = next(iter(self.scn["components"]))
                raise SainsInputError(f"scenario components.{name}", self.scn["components"][name],
                                      "swapping a component for another FMU needs --backend fmu")
            system = build_system(self.scn, sources=sources, substeps=self.substeps)
            if self.write:
                self.ssd_path = write_ssd(system, self.out_dir / "SystemStructure.ssd", 0.0, s["duration_s"], self.dt)
                system = read_ssd(self.ssd_path)  # the run goes through the written description
                write_bytes_atomic(self.out_dir / "scenario.toml", (self.scn.text or "").encode())
                write_json(self.out_dir / "run.json", {
                    "scenario": self.scn.name, "scenario_source": self.scn.source,
                    "scenario_values": self.scn.as_dict(), "backend": self.backend,
                    "record_sensors": self.record_sensors, "checkpoint_every_s": self.checkpoint_every_s,
                    "realtime_factor": self.realtime_factor, "substeps": self.substeps})
        self.system = system
        self.master, adapters = _make_master(system, self.backend, s["coupling"], self.dt, self.adapters_factory)
        self.adapters.update(adapters)
        self.stream = self.sensor_stream = None  # written runs stream their rows to the output directory
        body, pck = s["body"], resolve(self.scn)["vehicle"]["pck"]
        if self.write:
            self.stream = SeriesStream(self.out_dir, "timeseries.csv", lambda t: derive(t, body, pck))
            if self.record_sensors:
                self.sensor_stream = SeriesStream(self.out_dir, "sensor_log.csv", order=False)
        elif not self.keep_table:
            self.stream = LastRow(lambda t: derive(t, body, pck))
        self.rec = Recorder(self.master, sink=self.stream)
        self.sensor_log = SensorLog(self.master, self.sensor_stream) if self.record_sensors else None

    def start(self) -> "ScenarioRun":
        with collector_paused():
            self._build()
            try:
                self.master.initialize(0.0)
            except ComponentError as exc:
                self.status.error = exc
                self.failed_initialising = True
                return self
        self.rec.record(0.0)
        if self.sensor_log is not None:
            self.sensor_log.record(0.0)
        return self

    def resume(self, ckpt: dict) -> "ScenarioRun":
        """Continue from a checkpoint (taken by :meth:`checkpoint` of an identical run)."""
        with collector_paused():  # as start: what is made here lives on
            self._build(resume_ssd=self.out_dir / "SystemStructure.ssd")
            self.master.initialize(0.0)
            self.master.set_state(ckpt["master"])
        streams = ckpt.get("streams") or {}  # the rows written before it (none: an older checkpoint holds all)
        self.rec.restore(rows_of(ckpt["record_rows"]), streams.get("timeseries"))
        if self.sensor_log is not None:
            self.sensor_log.restore(rows_of(ckpt.get("sensor_rows", [])), streams.get("sensor_log"))
        self.status.steps_done = int(ckpt["master"]["step_index"])
        self.status.t_s = self.master.time_s
        self.status.wall_s = float(ckpt.get("wall_s", 0.0))
        return self

    # -- stepping -----------------------------------------------------------------------------
    def checkpoint(self) -> Path:
        """Save every component's serialized state and the records so far (atomically; no pickle)."""
        streams = {"timeseries": self.rec.sink_state()}
        if self.sensor_stream is not None:
            streams["sensor_log"] = self.sensor_log.sink_state()
        path = save_checkpoint(self.out_dir / "checkpoints", self.master.step_index, self.master.get_state(),
                               self.rec.rows, self.sensor_log.rows if self.sensor_log else [],
                               self.status.wall_s, self.master.time_s, streams)
        self.status.checkpoints.append(str(path))
        return path

    def advance(self) -> "ScenarioRun":
        if self.status.error is not None:
            return self
        remaining = self.n_total - self.master.step_index
        bar = None
        if self.progress and sys.stderr.isatty() and remaining > 0:
            from tqdm import tqdm
            bar = tqdm(total=remaining, unit="step", desc=self.scn.name, mininterval=0.5, leave=False)
        rec_every, ck_every = self.rec_every, self.ckpt_every
        sensor_log = self.sensor_log

        def on_step(k: int, t: float) -> None:
            if k % rec_every == 0:
                self.rec.record(t)
            if sensor_log is not None:
                sensor_log.record(t)
            if ck_every is not None and k % ck_every == 0 and self.write:
                self.checkpoint()
            if bar is not None and k % 100 == 0:
                bar.update(100)

        def on_step_or_stop(k: int, t: float) -> None:
            on_step(k, t)
            if stop.signum is not None:
                raise Interrupted(stop.signum)

        wall0 = self.status.wall_s
        self.status.wall_s = 0.0
        with StopOnSignal() as stop:
            try:
                self.master.run(remaining, on_step=on_step_or_stop, realtime_factor=self.realtime_factor,
                                status=self.status)
            except Interrupted as exc:  # between two steps: every component's state is consistent
                self.interrupted = exc.signum
                self.status.t_s, self.status.steps_done = self.master.time_s, self.master.step_index
                if self.write:
                    self.checkpoint()
        self.status.wall_s += wall0
        if bar is not None:
            bar.close()
        if self.rec.last_t != self.master.time_s:  # "final" is the last step
            self.rec.record(self.master.time_s)
        return self

    # -- outputs ------------------------------------------------------------------------------
    def _draw_figures(self, table: CsvTable, title: str) -> None:
        """The run's figures from its written time series: by the figure helper when the run was
        given one (:mod:`orchestrator.figures`), else (or when it fails) here."""
        columns = [c for c in PLOT_COLUMNS if c in table]
        if self.figures is not None:
            why = self.figures.draw(self.out_dir, table.path, columns, title, self.scn.name)
            if why is None:
                return
            print(f"orchestrate: note: the figure helper did not draw the figures ({why}); drawing them here",
                  file=sys.stderr)
        draw_run_figures(self.out_dir, table.path, columns, title, self.scn.name)

    def finish(self) -> RunResult:
        self.master.terminate()
        s = self.scn["scenario"]
        if self.stream is not None:  # written: the last rows out, the file renamed; the table read back lazily
            self.rec.flush()
            csv_path = self.stream.close()
            final = {c: np.array([v]) for c, v in (self.stream.last or {}).items()}
            table = CsvTable(csv_path, self.stream.columns) if csv_path is not None else final
        else:
            table = derive(self.rec.table(), s["body"], resolve(self.scn)["vehicle"]["pck"]) if self.rec.rows else {}
            final = table
        summary = _summary(self.scn, final, self.status, self.backend, self.ssd_path, substeps=self.substeps)
        if self.realtime_factor:
            summary["realtime"] = {"factor": self.realtime_factor, "overruns": self.status.overruns,
                                   "worst_lag_s": self.status.worst_lag_s}
        if self.status.checkpoints:
            summary["checkpoints"] = self.status.checkpoints
        if self.summary_extra is not None:
            summary.update(self.summary_extra())
        if self.interrupted is not None:
            import signal
            summary["interrupted"] = {"signal": signal.Signals(self.interrupted).name, "t_s": self.master.time_s}
        if self.scn.values.get("faults") and (self.write or self.keep_table):  # needs the whole table
            from .faults_report import fault_responses
            if isinstance(table, CsvTable):  # the columns the responses read, in one pass
                table.load(c for c in table.columns if c == "time_s" or c.startswith(("error_", "sigma_", "n_")))
            summary["faults"] = fault_responses(self.scn.values["faults"], table)
        summary["wall_total_s"] = time.perf_counter() - self._t_created
        if summary["error"] is not None:
            summary["error"]["phase"] = "initialisation" if self.failed_initialising else "step"
        if self.write:
            if table and self.plot:
                self._draw_figures(table, f"{self.scn.name}: {summary['description']}")
            if self.sensor_log is not None:
                self.sensor_log.write(self.out_dir / "sensor_log.csv")
            write_json(self.out_dir / "summary.json", summary)
        return RunResult(self.out_dir, summary, table, self.status)




def run_scenario(scn: Scenario, out_dir: Path | None, backend: str = "inprocess", progress: bool = False,
                 adapters_factory=None, realtime_factor: float | None = None, plot: bool = True,
                 write: bool = True, checkpoint_every_s: float | None = None,
                 record_sensors: bool = False, fmu_paths: dict[str, str] | None = None,
                 figures=None) -> RunResult:
    """Run a scenario end to end and (if ``write``) store its outputs in ``out_dir``; ``figures``: a
    :class:`~orchestrator.figures.FigureHelper` to draw the figures (default: drawn here)."""
    run = ScenarioRun(scn, out_dir, backend, progress, adapters_factory, realtime_factor, plot, write,
                      checkpoint_every_s, record_sensors, fmu_paths, figures=figures)
    with terminating(run.adapters):
        run.start().advance()
    return run.finish()


def resume_run(out_dir: Path, duration_s: float | None = None, progress: bool = False) -> RunResult:
    """Continue the run in ``out_dir`` from its last checkpoint (to its duration, or ``duration_s``)."""

    from .scenario import parse_scenario

    from .resume_checks import check_identity, check_not_shortening, read_run_meta

    out_dir = Path(out_dir)
    meta = read_run_meta(out_dir)
    scn = parse_scenario(meta["scenario_values"], meta["scenario"], meta["scenario_source"],
                         (out_dir / "scenario.toml").read_text() if (out_dir / "scenario.toml").exists() else "")
    if duration_s is not None:
        scn = scn.with_overrides(duration_s=duration_s)
    check_not_shortening(out_dir, scn["scenario"]["duration_s"])
    ckpt, _ = load_latest(out_dir)  # the newest readable one; refuses pickles
    run = ScenarioRun(scn, out_dir, meta["backend"], progress, realtime_factor=meta.get("realtime_factor"),
                      checkpoint_every_s=meta.get("checkpoint_every_s"), record_sensors=meta.get("record_sensors"),
                      substeps=meta.get("substeps", 1))
    if run.n_total < ckpt["master"]["step_index"]:
        raise SainsInputError("duration-s", scn["scenario"]["duration_s"],
                              f"must be at least the checkpoint's time ({ckpt['time_s']:g} s)")
    with terminating(run.adapters):
        run.resume(ckpt)
        check_identity(run)
        run.advance()
    return run.finish()
