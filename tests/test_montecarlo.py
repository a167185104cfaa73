"""Monte Carlo on Dask: consistency over 100 runs, a real cluster, faults, resume and bad input."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from orchestrator.ensemble import anees_band
from orchestrator.montecarlo import run_study

BIN = Path(sys.executable).parent


def orchestrate(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=1200, **kw)


def _runs(d: Path) -> dict[int, dict]:
    return {int(p.stem): json.loads(p.read_text()) for p in sorted((d / "runs").glob("*.json"))}


# -- the paper's check: 100 runs of mars_ln100s --------------------------------------------------------

@pytest.fixture(scope="module")
def study100(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc100")
    return run_study("mars_ln100s", 100, out, workers=2), out


def test_anees_inside_its_band(study100):
    mc, _ = study100
    lo, hi = anees_band(100)
    assert (mc["anees_95_lower"], mc["anees_95_upper"]) == (lo, hi)
    assert lo <= mc["anees"] <= hi, mc["anees"]


@pytest.mark.parametrize("axis", ["north", "east", "up"])
def test_sample_std_matches_filter_sigma(study100, axis):
    f = study100[0]["final"][axis]
    assert abs(f["sample_std_m"] / f["mean_sigma_m"] - 1.0) <= 0.15, f


@pytest.mark.parametrize("axis", ["north", "east", "up"])
def test_mean_error_near_zero(study100, axis):
    f = study100[0]["final"][axis]
    assert abs(f["mean_error_m"]) <= 3.0 * f["sample_std_m"] / math.sqrt(100), f


def test_study_outputs(study100):
    mc, out = study100
    assert mc["runs"] == 100 and len(_runs(out)) == 100
    for name in ("montecarlo.json", "montecarlo_timeseries.csv", "ensemble_errors.png", "anees.png", "study.json"):
        assert (out / name).exists(), name
    seeds = [r["seed"] for r in _runs(out).values()]
    assert len(set(seeds)) == 100
    assert all(r["completed"] and r["error"] is None for r in _runs(out).values())


# -- a real cluster on loopback ------------------------------------------------------------------------

@pytest.fixture()
def cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes (one thread each), stopped afterwards."""
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                              start_new_session=True)]
    deadline = time.time() + 60
    address = None
    while address is None and time.time() < deadline:
        try:
            address = json.loads(sched_file.read_text())["address"]
        except (OSError, ValueError, KeyError):  # not written yet, or half written
            time.sleep(0.2)
    assert address, "the dask scheduler did not start"
    for _ in range(2):
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nthreads", "1", "--nworkers", "1",
                                       "--no-dashboard", "--no-nanny"], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, env=env, cwd=str(tmp_path), start_new_session=True))
    from dask.distributed import Client
    with Client(address, timeout="30s") as c:
        c.wait_for_workers(2, timeout=60)
    yield address, procs
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)


def test_real_cluster_gives_the_local_results(cluster, tmp_path):
    address, _ = cluster
    r = orchestrate("mars_ln100s", "--monte-carlo", "4", "--duration-s", "40", "--scheduler", address,
                    "--out", str(tmp_path / "remote"))
    assert r.returncode == 0, r.stderr
    r = orchestrate("mars_ln100s", "--monte-carlo", "4", "--duration-s", "40", "--workers", "2",
                    "--out", str(tmp_path / "local"))
    assert r.returncode == 0, r.stderr
    remote = _runs(tmp_path / "remote")
    local = _runs(tmp_path / "local")
    assert sorted(remote) == sorted(local) == [0, 1, 2, 3]
    for k in range(4):
        assert (tmp_path / "remote" / "runs" / f"{k:04d}.csv").read_bytes() == \
            (tmp_path / "local" / "runs" / f"{k:04d}.csv").read_bytes()
    a = json.loads((tmp_path / "remote" / "montecarlo.json").read_text())
    b = json.loads((tmp_path / "local" / "montecarlo.json").read_text())
    assert a["final"] == b["final"] and a["anees"] == b["anees"]
    assert len({r["worker_pid"] for r in remote.values()}) == 2  # both workers did runs


def test_killing_a_worker_loses_and_duplicates_nothing(cluster, tmp_path):
    address, procs = cluster
    out = tmp_path / "killed"
    killed = []

    def on_result(result):
        if not killed:  # after the first finished run, kill the worker that ran it
            pid = result["summary"]["worker_pid"]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    mc = run_study("moon_ln100s", 6, out, scheduler=address, duration_s=60.0, on_result=on_result)
    assert killed
    runs = _runs(out)
    assert sorted(runs) == list(range(6)) and mc["runs"] == 6
    assert len({r["seed"] for r in runs.values()}) == 6
    # the survivor's runs equal a clean local study's, byte for byte
    ref = tmp_path / "ref"
    run_study("moon_ln100s", 6, ref, workers=2, duration_s=60.0)
    for k in range(6):
        assert (out / "runs" / f"{k:04d}.csv").read_bytes() == (ref / "runs" / f"{k:04d}.csv").read_bytes()


def test_interrupted_study_resumes(tmp_path):
    # runs long enough (~1.5 s each on an idle machine) that the six left after the interrupt cannot
    # all finish while the client shuts its workers down
    out = tmp_path / "study"
    cmd = [sys.executable, "-m", "orchestrator.cli", "mars_mimu", "--monte-carlo", "8", "--duration-s", "400",
           "--workers", "2", "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while len(list((out / "runs").glob("*.json"))) < 2 and time.time() < deadline and p.poll() is None:
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    done = {q.name: q.stat().st_mtime_ns for q in (out / "runs").glob("*.json")}
    assert 2 <= len(done) < 8, done
    r = orchestrate(*cmd[3:])
    assert r.returncode == 0, r.stderr
    mc = json.loads((out / "montecarlo.json").read_text())
    assert mc["runs"] == 8 and mc["runs_computed_now"] == 8 - len(done)
    after = {q.name: q.stat().st_mtime_ns for q in (out / "runs").glob("*.json")}
    assert len(after) == 8 and all(after[n] == m for n, m in done.items())  # finished runs not redone


# -- bad input ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("args, text", [
    (["--monte-carlo", "0"], "monte-carlo='0'"),
    (["--monte-carlo", "-4"], "monte-carlo='-4'"),
    (["--monte-carlo", "2", "--workers", "0"], "workers='0'"),
])
def test_bad_counts(args, text):
    r = orchestrate("mars_ln100s", *args)
    assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr


def test_unreachable_scheduler_fails_fast_naming_it(tmp_path):
    t0 = time.perf_counter()
    r = orchestrate("mars_ln100s", "--monte-carlo", "2", "--scheduler", "tcp://127.0.0.1:9",
                    "--out", str(tmp_path / "x"))
    assert time.perf_counter() - t0 < 10.0
    assert r.returncode == 2 and "scheduler='tcp://127.0.0.1:9'" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_unwritable_directory():
    r = orchestrate("mars_ln100s", "--monte-carlo", "2", "--out", "/proc/sains-study")
    assert r.returncode == 2 and "out='/proc/sains-study'" in r.stderr and "not writable" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_directory_of_another_scenario_is_refused(tmp_path):
    out = tmp_path / "s"
    run_study("mars_mimu", 1, out, workers=1, duration_s=5.0)
    r = orchestrate("moon_mimu", "--monte-carlo", "1", "--duration-s", "5", "--out", str(out))
    assert r.returncode == 2 and "another scenario" in r.stderr and "mars_mimu" in r.stderr
    r = orchestrate("mars_mimu", "--monte-carlo", "1", "--duration-s", "6", "--out", str(out))
    assert r.returncode == 2 and "another scenario" in r.stderr  # same name, other duration
    assert np.isfinite(json.loads((out / "montecarlo.json").read_text())["anees"])


def test_an_unreadable_run_is_named_in_one_line_and_nothing_is_lost(tmp_path):
    """A run's CSV damaged after the study (a line of other length): the summary names the run, the file
    and what is wrong, exits 2, and leaves the study's files as they were."""
    out = tmp_path / "s"
    run_study("mars_mimu", 2, out, workers=1, duration_s=5.0)
    bad = out / "runs" / "0001.csv"
    bad.write_bytes(bad.read_bytes() + b"garbage,1\r\n")
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    r = orchestrate("mars_mimu", "--monte-carlo", "2", "--duration-s", "5", "--out", str(out))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "run 1" in lines[0] and "0001.csv" in lines[0] and "not rows of" in lines[0], lines
    assert {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()} == before


def test_runs_per_task_keeps_the_tail_short():
    from orchestrator.montecarlo import MAX_TASK_FRACTION, runs_per_task

    assert runs_per_task(100, 2) == runs_per_task(4, 2) == runs_per_task(1, 8) == 1
    for n, w in ((1000, 2), (10000, 8)):
        per = runs_per_task(n, w)
        assert 1 < per <= MAX_TASK_FRACTION * n / w
