"""Monte Carlo studies on Dask distributed: the paper's consistency check.

``orchestrate SCENARIO --monte-carlo N [--workers W | --scheduler tcp://HOST:PORT] [--out DIR]``

* N co-simulations with the FMU backend, run ``k`` seeded with the ``k``-th child of
  ``numpy.random.SeedSequence(scenario_seed).spawn(N)`` (so run ``k`` does not depend on N);
* on a Dask ``LocalCluster`` of W single-threaded worker processes, or on an existing
  cluster given by its scheduler address; workers are long-lived (one interpreter, one
  import and one FMU unpacking for all their runs); a task holds one run, or several when a
  worker has more than 50 to do (:func:`runs_per_task`);
* each run's time series and summary are written by the client the moment the run
  finishes (``DIR/runs/NNNN.csv``, ``DIR/runs/NNNN.json``, atomically), so a study that
  is interrupted and started again with the same DIR skips the finished runs; a task whose
  worker dies is re-run by Dask on another worker, and its result is written once;
* ``DIR/montecarlo.json`` and ``DIR/montecarlo_timeseries.csv``: per axis the mean error,
  the sample standard deviation and the mean filter sigma, and the average NEES with its
  95% chi-square band, at the final time and over time; ``DIR/ensemble_errors.png`` and
  ``DIR/anees.png``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from sains.errors import SainsInputError

from .ensemble import AXES, consistency, ensemble_seeds
from .signals import Interrupted, StopOnSignal
from .results import (make_writable_dir, new_figure, read_timeseries, save_figure, versions, write_json,
                      write_timeseries)
from .dask_cluster import connect, probe as _probe
from .scenario import Scenario, load_scenario, parse_scenario

__all__ = ["run_study", "RUN_COLUMNS", "connect"]

RUN_COLUMNS = ["time_s", "nees_pos", "error_horizontal_m", "sigma_horizontal_m",
               *[f"error_{a}_m" for a in AXES], *[f"sigma_{a}_m" for a in AXES],
               "lat_rad", "lon_rad", "h_m", "lat_true_rad", "lon_true_rad", "h_true_m"]


#: a task holds several runs only when there are many per worker: at most this fraction of a
#: worker's share of the study is in one task, so the last tasks leave no worker idle for long
#: (per task, Dask costs a few milliseconds; per run, a warm worker ~0.15 s of set-up)
MAX_TASK_FRACTION = 0.02


def runs_per_task(n_todo: int, n_workers: int) -> int:
    """Runs batched in one task: 1 unless a worker has more than 1 / MAX_TASK_FRACTION runs to do."""
    return max(1, int(n_todo / max(1, n_workers) * MAX_TASK_FRACTION))


def _task(values: dict, name: str, source: str, seed: int, index: int, fmu_paths: dict | None, unzip_dir: str,
          backend: str) -> dict:
    """One run, on a worker: returns its reduced time series and summary (the FMUs are prebuilt).

    The worker is a long-lived process: its interpreter, imports and unzipped FMUs serve all
    its runs (``SAINS_UNZIP_DIR`` is the client's, so nothing is unpacked again).
    """
    os.environ["SAINS_UNZIP_DIR"] = unzip_dir
    from .run import run_scenario

    t0 = time.perf_counter()
    scn = parse_scenario(values, name, source).with_overrides(seed=seed)
    res = run_scenario(scn, None, backend=backend, write=False, plot=False, fmu_paths=fmu_paths)
    table = {c: res.table[c] for c in RUN_COLUMNS if c in res.table}
    s = res.summary
    summary = {"index": index, "seed": seed, "scenario": name, "final": s["final"], "error": s["error"],
               "wall_s": s["wall_s"], "task_wall_s": time.perf_counter() - t0, "completed": s["completed"],
               "worker_pid": os.getpid()}
    return {"index": index, "table": table, "summary": summary}


def _batch_task(values: dict, name: str, source: str, items: list, fmu_paths: dict | None, unzip_dir: str,
                backend: str) -> list[dict]:
    """Several runs ``[(seed, index), ...]`` in one task, one after another on the same worker."""
    return [_task(values, name, source, seed, index, fmu_paths, unzip_dir, backend) for seed, index in items]


def _run_paths(out_dir: Path, index: int) -> tuple[Path, Path]:
    return out_dir / "runs" / f"{index:04d}.csv", out_dir / "runs" / f"{index:04d}.json"


def _is_done(out_dir: Path, index: int, seed: int) -> bool:
    csv, js = _run_paths(out_dir, index)
    if not (csv.exists() and js.exists()):
        return False
    try:
        return json.loads(js.read_text())["seed"] == seed
    except (OSError, ValueError, KeyError):
        return False


def _prepare_dir(out_dir: Path, scn: Scenario, n_runs: int) -> None:
    study = {"scenario": scn.name, "seed": scn.seed, "duration_s": scn["scenario"]["duration_s"],
             "scenario_values": scn.as_dict()}
    from .outdir import check_path
    check_path("out", out_dir)
    meta = out_dir / "study.json"
    if out_dir.exists() and not out_dir.is_dir():
        raise SainsInputError("out", str(out_dir), "is not a directory")
    if meta.exists():
        try:
            old = json.loads(meta.read_text())
        except (OSError, ValueError):
            raise SainsInputError("out", str(out_dir), "holds an unreadable study.json") from None
        if old.get("scenario") != scn.name or old.get("scenario_values") != study["scenario_values"]:
            raise SainsInputError("out", str(out_dir), f"holds a study of another scenario "
                                  f"({old.get('scenario')}, seed {old.get('seed')}, "
                                  f"{old.get('duration_s')} s); choose another directory")
        more = sorted(int(p.stem) for p in (out_dir / "runs").glob("[0-9][0-9][0-9][0-9].json")
                      if int(p.stem) >= n_runs) if (out_dir / "runs").is_dir() else []
        if more:
            raise SainsInputError("monte-carlo", n_runs, f"is fewer runs than the study in {out_dir} holds (run "
                                  f"{more[-1]} is done): give --monte-carlo {more[-1] + 1} or more to add runs, "
                                  "or choose another directory (a study is never shortened)")
    elif out_dir.exists() and any(out_dir.iterdir()):
        raise SainsInputError("out", str(out_dir), "already exists and holds no study; choose a new directory")
    make_writable_dir(out_dir)
    (out_dir / "runs").mkdir(exist_ok=True)
    if not meta.exists():
        write_json(meta, {**study, "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})


def _write_run(out_dir: Path, result: dict) -> None:
    csv, js = _run_paths(out_dir, result["index"])
    write_timeseries(csv, result["table"], order=False)
    write_json(js, result["summary"])  # written last: its presence marks the run done


def run_study(scenario: str | Scenario, n_runs: int, out_dir: Path, workers: int | None = None,
              scheduler: str | None = None, progress: bool = False, duration_s: float | None = None,
              backend: str = "fmu", on_result=None, security=None, dashboard: bool = False) -> dict:
    """Run (or resume) a Monte Carlo study; returns the montecarlo.json content."""
    if isinstance(n_runs, bool) or not isinstance(n_runs, int) or n_runs < 1:
        raise SainsInputError("monte-carlo", n_runs, "must be a positive number of runs")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise SainsInputError("workers", workers, "must be a positive number of worker processes")
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    scn = scn.with_overrides(duration_s=duration_s)
    out_dir = Path(out_dir)
    _prepare_dir(out_dir, scn, n_runs)
    seeds = ensemble_seeds(scn.seed, n_runs)
    todo = [k for k in range(n_runs) if not _is_done(out_dir, k, seeds[k])]
    from fmus.build import build_dir as fmu_build_dir

    from .fmu_backend import _unzip_root

    build_dir = fmu_build_dir().resolve()
    unzip_dir = _unzip_root().resolve()
    if scheduler:
        _probe(scheduler)
    fmu_paths = None
    if backend == "fmu":
        from .system import fmu_sources
        fmu_paths = fmu_sources(scn, build_dir)  # build once, on the client, before any worker starts
    t0 = time.perf_counter()
    n_workers = None
    if todo:
        client, cluster = connect(scheduler, workers, security, dashboard)
        try:
            n_workers = len(client.scheduler_info().get("workers", {}))
            per = runs_per_task(len(todo), n_workers or 1)
            values = scn.as_dict()
            futures = [client.submit(_batch_task, values, scn.name, scn.source,
                                     [(seeds[k], k) for k in todo[j:j + per]], fmu_paths, str(unzip_dir), backend,
                                     key=f"sains-runs-{scn.name}-{todo[j]:04d}-{len(todo[j:j + per])}-{seeds[todo[j]]}",
                                     retries=3, pure=False) for j in range(0, len(todo), per)]
            bar = None
            if progress and sys.stderr.isatty():
                from tqdm import tqdm
                bar = tqdm(total=n_runs, initial=n_runs - len(todo), unit="run", desc=f"{scn.name} Monte Carlo",
                           smoothing=0.1)
            # each run is written as soon as its task returns; SIGINT / SIGTERM stop the study between
            # two results (the runs written so far stay, the same command adds the rest)
            with StopOnSignal() as stop:
                pending = list(futures)
                while pending and stop.signum is None:
                    ready = [f for f in pending if f.done()]
                    if not ready:
                        time.sleep(0.2)
                        continue
                    for fut in ready:
                        pending.remove(fut)
                        for result in fut.result():
                            _write_run(out_dir, result)
                            if bar is not None:
                                bar.update(1)
                            if on_result is not None:
                                on_result(result)
                if stop.signum is not None:
                    client.cancel(pending)
                    raise Interrupted(stop.signum)
            if bar is not None:
                bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    wall = time.perf_counter() - t0
    return summarize(out_dir, scn, n_runs, seeds, wall, n_workers, len(todo))


def summarize(out_dir: Path, scn: Scenario, n_runs: int, seeds: list[int], wall_s: float,
              workers: int | None, new_runs: int) -> dict:
    runs = []
    for k in range(n_runs):
        csv, js = _run_paths(out_dir, k)
        meta = json.loads(js.read_text())
        if meta["seed"] != seeds[k]:
            raise SainsInputError("out", str(out_dir), f"run {k} has seed {meta['seed']}, expected {seeds[k]}")
        try:
            runs.append(read_timeseries(csv))
        except (OSError, ValueError) as exc:
            raise SainsInputError("out", str(out_dir), f"holds an unreadable run {k} ({csv.name}: {exc}); move "
                                  "that run's two files away and the same command computes it again") from None
    n_t = min(len(r["time_s"]) for r in runs)
    runs = [{c: v[:n_t] for c, v in r.items()} for r in runs]
    c = consistency(runs)
    lo, hi = c["anees_95_lower"], c["anees_95_upper"]
    final = {}
    for a in AXES:
        m, sd, sg = (float(c[f"mean_error_{a}_m"][-1]), float(c[f"sample_std_{a}_m"][-1]),
                     float(c[f"mean_sigma_{a}_m"][-1]))
        final[a] = {"mean_error_m": m, "sample_std_m": sd, "mean_sigma_m": sg,
                    "sample_std_over_mean_sigma": sd / sg if sg > 0 else None,
                    "mean_error_bound_m": 3.0 * sd / math.sqrt(n_runs) if n_runs > 1 else None}
    anees = c["anees"]
    inside = float(np.mean((anees >= lo) & (anees <= hi)))
    out = {
        "scenario": scn.name, "seed": scn.seed, "runs": n_runs, "duration_s": float(c["time_s"][-1]),
        "seeds": "numpy.random.SeedSequence(seed).spawn(runs)[k].generate_state(1, uint64)[0] >> 1",
        "final": final,
        "anees": float(anees[-1]), "anees_95_lower": lo, "anees_95_upper": hi,
        "anees_inside_band_fraction_of_time": inside,
        "wall_s": wall_s, "workers": workers, "runs_computed_now": new_runs,
        "versions": versions(),
    }
    ts = {"time_s": c["time_s"], "anees": anees, "anees_95_lower": np.full(n_t, lo),
          "anees_95_upper": np.full(n_t, hi)}
    for a in AXES:
        for key in (f"mean_error_{a}_m", f"sample_std_{a}_m", f"mean_sigma_{a}_m", f"rms_error_over_sigma_{a}"):
            ts[key] = c[key]
    write_timeseries(out_dir / "montecarlo_timeseries.csv", ts, order=False)
    write_json(out_dir / "montecarlo.json", out)
    _plots(out_dir, scn.name, runs, c)
    return out


def _plots(out_dir: Path, name: str, runs: list[dict], c: dict) -> None:
    t = c["time_s"]
    fig = new_figure((8, 9))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, a in zip(axes, AXES):
        for r in runs:
            ax.plot(t, r[f"error_{a}_m"], color="0.7", lw=0.4)
        s, sd, m = c[f"mean_sigma_{a}_m"], c[f"sample_std_{a}_m"], c[f"mean_error_{a}_m"]
        ax.plot(t, s, "C3--", lw=1.2, label="+-1 sigma, filter (mean)")
        ax.plot(t, -s, "C3--", lw=1.2)
        ax.plot(t, m + sd, "C0", lw=1.2, label="mean +- 1 sample std")
        ax.plot(t, m - sd, "C0", lw=1.2)
        lim = 4.0 * float(np.nanmax(s[len(s) // 10:])) if len(s) > 10 else None
        if lim:
            ax.set_ylim(-lim, lim)
        ax.set_ylabel(f"{a} error (m)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{name}: {len(runs)} Monte Carlo runs")
    fig.tight_layout()
    save_figure(fig, out_dir / "ensemble_errors.png")
    fig = new_figure((8, 4))
    ax = fig.subplots()
    ax.plot(t, c["anees"], "C0", lw=1.0, label="ANEES (position, 3 dof)")
    ax.axhline(c["anees_95_lower"], color="C3", ls="--", label="95% chi-square band")
    ax.axhline(c["anees_95_upper"], color="C3", ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("ANEES")
    ax.set_ylim(0, max(2 * c["anees_95_upper"], float(np.nanpercentile(c["anees"], 95)) * 1.1))
    ax.legend(loc="upper right")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{name}: average NEES over {len(runs)} runs")
    fig.tight_layout()
    save_figure(fig, out_dir / "anees.png")
