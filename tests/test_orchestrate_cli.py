"""The ``orchestrate`` command: outputs, the closed loop, and bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cases import paper_cases
from orchestrator.results import read_timeseries
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario


def orchestrate(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


def test_list_names_the_five_paper_cases():
    r = orchestrate("--list")
    assert r.returncode == 0
    assert len(paper_cases()) == 5
    for c in paper_cases():
        assert c.name in r.stdout


def test_short_run_writes_csv_json_png(tmp_path):
    out = tmp_path / "run"
    r = orchestrate("mars_mimu", "--duration-s", "20", "--seed", "7", "--out", str(out), "--backend", "inprocess")
    assert r.returncode == 0, r.stderr
    ts = read_timeseries(out / "timeseries.csv")
    for col in ("time_s", "error_north_m", "error_east_m", "error_up_m", "sigma_north_m", "sigma_east_m",
                "sigma_up_m", "lat_true_rad", "lat_rad"):
        assert col in ts
    assert ts["time_s"][-1] == pytest.approx(20.0) and len(ts["time_s"]) == 21
    s = json.loads((out / "summary.json").read_text())
    for key in ("scenario", "seed", "duration_s", "wall_s", "versions"):
        assert key in s
    assert s["seed"] == 7 and s["scenario"] == "mars_mimu"
    for key in ("sigma_north_m", "sigma_east_m", "sigma_up_m", "sigma_horizontal_m", "error_north_m", "error_east_m",
                "error_up_m"):
        assert np.isfinite(s["final"][key])
    assert s["final"]["sigma_horizontal_m"] == pytest.approx(np.hypot(s["final"]["sigma_north_m"],
                                                                      s["final"]["sigma_east_m"]))
    assert (out / "position_errors.png").stat().st_size > 10_000
    assert (out / "SystemStructure.ssd").exists()
    # an existing result directory is never overwritten
    r2 = orchestrate("mars_mimu", "--duration-s", "2", "--out", str(out))
    assert r2.returncode == 2 and "out=" in r2.stderr
    assert json.loads((out / "summary.json").read_text())["seed"] == 7


def test_a_used_output_directory_is_refused_before_the_fmus_are_built(tmp_path):
    """With FMUs (the default backend), an output directory that holds results is refused in one line,
    exit 2, before the FMUs are built: a fresh build directory stays unmade and the results untouched; a
    duration of no whole number of steps is refused before the output directory is made."""
    import os

    out = tmp_path / "earlier"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    build = tmp_path / "fmus"
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "mars_mimu", "--duration-s", "2", "--out",
                        str(out)], capture_output=True, text=True, timeout=600, cwd=tmp_path,
                       env=dict(os.environ, SAINS_BUILD_DIR=str(build)))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and f"out='{out}'" in r.stderr
    assert not build.exists() and not (tmp_path / "build").exists()
    assert [p.name for p in out.iterdir()] == ["summary.json"] and (out / "summary.json").read_text() == "{}"
    # a duration that is not a whole number of steps is refused before the output directory is made
    fresh = tmp_path / "fresh"
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "mars_mimu", "--duration-s", "10.05", "--out",
                        str(fresh)], capture_output=True, text=True, timeout=600, cwd=tmp_path,
                       env=dict(os.environ, SAINS_BUILD_DIR=str(build)))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "duration_s=10.05" in r.stderr
    assert not fresh.exists() and not build.exists()


def test_same_seed_same_answer_and_other_seed_differs():
    scn = load_scenario("moon_ln100s").with_overrides(duration_s=10.0)
    a = run_scenario(scn, None, write=False, plot=False).table
    b = run_scenario(scn, None, write=False, plot=False).table
    c = run_scenario(scn.with_overrides(seed=2), None, write=False, plot=False).table
    np.testing.assert_array_equal(a["lat_rad"], b["lat_rad"])
    assert not np.array_equal(a["lat_rad"], c["lat_rad"])


CLOSED_LOOP = """
[scenario]
name = "closed_loop"
body = "{body}"
imu_grade = "mimu"
duration_s = 1000.0
[site]
lat_deg = 33.0
lon_deg = 40.0
h_m = 1000.0
heading_deg = 30.0
pitch_deg = 2.0
roll_deg = -3.0
[truth]
mode = "filter"
[vehicle]
rotation = "uniform"
[imu]
errors_enabled = false
noise_enabled = false
[ekf]
init_perturb = false
use_stars = false
use_altimeter = false
use_odometer = false
"""


@pytest.mark.parametrize("body", ["mars", "moon"])
def test_closed_loop_holds_a_stationary_vehicle_to_a_millimetre(tmp_path, body):
    """Every error and noise off, no aiding: the mechanization keeps the truth for 1000 s."""
    p = tmp_path / "closed.toml"
    p.write_text(CLOSED_LOOP.format(body=body))
    t = run_scenario(load_scenario(str(p)), None, write=False, plot=False).table
    worst = max(np.abs(t[f"error_{a}_m"]).max() for a in ("north", "east", "up"))
    assert worst < 1e-3, worst
    assert np.abs(np.stack([t[f"v_l_mps[{i}]"] for i in (1, 2, 3)])).max() < 1e-6


def test_unknown_scenario_lists_the_known_ones():
    r = orchestrate("mars_imu")
    assert r.returncode == 2
    assert "scenario='mars_imu'" in r.stderr and "mars_mimu" in r.stderr and "moon_ln100s" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("body, field", [
    ("[altimeter]\nsigma_m = -1.0\n", "altimeter.sigma_m=-1.0"),
    ("[star_sensor]\nnoise_arcsec = nan\n", "star_sensor.noise_arcsec=nan"),
    ("[imu]\naccel_bias_mg = inf\n", "imu.accel_bias_mg=inf"),
    ("[site]\nlat_deg = 95\n", "site.lat_deg=95"),
    ("[imu]\nbias = 3\n", "imu.bias=3"),
    ("[scenario\nname = 'x'\n", "scenario file="),
    ("[ekf]\nuse_stars = 'yes'\n", "ekf.use_stars='yes'"),
])
def test_bad_scenario_file_is_one_line_exit_2(tmp_path, body, field):
    p = tmp_path / "bad.toml"
    p.write_text(body)
    r = orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o"))
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], r.stderr
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


@pytest.mark.parametrize("args, text", [
    (["mars_mimu", "--duration-s", "-5"], "duration-s"),
    (["mars_mimu", "--seed", "-1"], "seed"),
    (["--duration-s", "3"], "scenario is required"),
])
def test_bad_arguments(args, text):
    r = orchestrate(*args)
    assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr


def test_missing_scenario_file(tmp_path):
    r = orchestrate(str(tmp_path / "none.toml"))
    assert r.returncode == 2 and "does not exist" in r.stderr


@pytest.mark.parametrize("enabled", [True, False])
def test_a_runs_start_up_pauses_the_collector_and_gives_it_back_as_it_was(monkeypatch, enabled):
    """The cyclic collector is off while a run builds and initialises its components (orchestrator.master.
    collector_paused), on through the steps, and as the caller had it afterwards."""
    import gc

    from orchestrator.master import Master
    seen = {}
    init, run = Master.initialize, Master.run

    def initialize(self, *a, **k):
        seen["initialising"] = gc.isenabled()
        return init(self, *a, **k)

    def stepping(self, *a, **k):
        seen["stepping"] = gc.isenabled()
        return run(self, *a, **k)

    monkeypatch.setattr(Master, "initialize", initialize)
    monkeypatch.setattr(Master, "run", stepping)
    (gc.enable if enabled else gc.disable)()
    try:
        res = run_scenario(load_scenario("mars_mimu").with_overrides(duration_s=5.0), None, write=False, plot=False)
        after = gc.isenabled()
    finally:
        gc.enable()
    assert res.summary["error"] is None
    assert seen == {"initialising": False, "stepping": enabled} and after == enabled
