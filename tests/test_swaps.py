"""Swapping blocks (issue 4, part 6): replay, the perfect IMU, and the checks before and during a run.

* A recorded sensor log replayed into the filter reproduces the recorded run's
  estimates exactly (asserted to 1e-9 relative; measured: bit for bit).
* The perfect IMU has the IMU's interface and no errors: the horizontal error
  collapses from the accelerometer-bias floor (~1.5 km) to tens of metres.
* Bad swaps are refused before the run, in one line, exit status 2; a swapped
  FMU that fails mid-run stops the run with its own message, results saved.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmus.build import FMU_SCRIPTS, build_fmu
from orchestrator.results import read_timeseries
from orchestrator.run import required_interface, run_scenario
from orchestrator.scenario import SCENARIO_DIR, load_scenario
from sains.blocks import Altimeter, Imu, Odometer, StarSensor
from sains.blocks.perfect_imu import PerfectImu
from sains.blocks.replay import REPLAY_BLOCKS, ReplayAltimeter, ReplayImu
from sains.errors import SainsInputError

REPO = Path(__file__).resolve().parents[1]
BUILD_DIR = REPO / "build" / "fmus"
FIXTURES = Path(__file__).resolve().parent / "fixtures"
SENSORS = ("imu", "star_sensor", "altimeter", "odometer")
#: EKF outputs compared between a run and its replay
ESTIMATES = ("lat_rad", "lon_rad", "h_m", "sigma_lat_rad", "sigma_lon_rad", "sigma_h_m", "sigma_north_m",
             "sigma_east_m", "sigma_up_m", *(f"v_l_mps[{i}]" for i in (1, 2, 3)),
             *(f"q_lc[{i}]" for i in (1, 2, 3, 4)), *(f"accel_bias_mps2[{i}]" for i in (1, 2, 3)),
             *(f"sigma_accel_bias_mps2[{i}]" for i in (1, 2, 3)), "n_star_accepted", "n_alt_accepted",
             "n_zupt_accepted")


@pytest.fixture(scope="session")
def fmus() -> dict[str, Path]:
    """Every FMU of fmus/build.py (standard and swap variants), built once into build/fmus."""
    return {name: build_fmu(name, BUILD_DIR).resolve() for name in FMU_SCRIPTS}


@pytest.fixture(scope="session")
def fixture_fmus(tmp_path_factory) -> dict[str, Path]:
    """The test FMUs of tests/fixtures (failing altimeter, faulty IMU interface)."""
    out = tmp_path_factory.mktemp("fixture_fmus")
    built = {}
    with pytest.MonkeyPatch.context() as mp:
        for name in ("failing_altimeter", "bad_imu"):
            mp.setitem(FMU_SCRIPTS, name, FIXTURES / f"{name}_fmu" / f"{name}_fmu.py")
            built[name] = build_fmu(name, out).resolve()
    return built


@pytest.fixture
def build_env(monkeypatch):
    monkeypatch.setenv("SAINS_BUILD_DIR", str(BUILD_DIR))


def orchestrate(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, SAINS_BUILD_DIR=str(BUILD_DIR))
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=600, env=env, cwd=REPO)


def scenario_file(path: Path, extra: str, base: str = "mars_mimu") -> Path:
    """A built-in scenario's text plus extra tables (components, component_parameters ...)."""
    path.write_text((SCENARIO_DIR / f"{base}.toml").read_text() + "\n" + extra)
    return path


def replay_tables(fmus: dict[str, Path], log: Path) -> str:
    text = "[components]\n" + "".join(f'{c} = "{fmus["replay_" + c]}"\n' for c in SENSORS)
    for c in SENSORS:
        text += f'[component_parameters.{c}]\nlog_file = "{log}"\n'
    return text


def rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.maximum(np.abs(a), np.abs(b))
    d = np.abs(a - b)
    return float(np.max(np.where(scale > 0, d / np.where(scale > 0, scale, 1.0), 0.0)))


# -- replay ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def recorded(fmus, tmp_path_factory):
    """mars_mimu, 60 s on the FMU backend, every step recorded, with its sensor log."""
    out = tmp_path_factory.mktemp("recorded") / "run"
    scn = load_scenario("mars_mimu").with_overrides(duration_s=60.0, record_interval_s=0.1)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SAINS_BUILD_DIR", str(BUILD_DIR))
        res = run_scenario(scn, out, backend="fmu", plot=False, record_sensors=True)
    assert res.summary["completed"], res.summary["error"]
    return res


def test_replay_blocks_have_the_connected_interface_of_the_sensor():
    for comp, cls in REPLAY_BLOCKS.items():
        need = required_interface(comp)
        have = {s.name: (s.port.type, s.port.causality) for s in cls.scalars()}
        assert all(have.get(n) == tc for n, tc in need.items()), comp
        outputs = {n for n, (_, c) in have.items() if c == "output"}
        assert outputs == {n for n, (_, c) in need.items() if c == "output"}, comp
        assert have["log_file"] == ("String", "parameter")


def test_sensor_log_replayed_into_the_filter_reproduces_the_run(recorded, fmus, tmp_path, build_env):
    log = recorded.out_dir / "sensor_log.csv"
    header = log.read_text().splitlines()[0]
    assert header.startswith("time_s,imu.dv_c_mps[1]")
    p = scenario_file(tmp_path / "replay.toml", replay_tables(fmus, log))
    scn = load_scenario(str(p)).with_overrides(duration_s=60.0, record_interval_s=0.1)
    res = run_scenario(scn, tmp_path / "replay", backend="fmu", plot=False)
    assert res.summary["completed"], res.summary["error"]
    a, b = recorded.table, res.table
    assert len(a["time_s"]) == len(b["time_s"]) == 601
    worst = max(rel_diff(a[k], b[k]) for k in ESTIMATES)
    assert worst <= 1e-9, worst
    exact = all(np.array_equal(a[k], b[k]) for k in ESTIMATES)
    print(f"replay: worst relative difference {worst:.3g}, bit-identical: {exact}")
    # the run's written timeseries agree too (full-precision CSV)
    ta, tb = read_timeseries(recorded.out_dir / "timeseries.csv"), read_timeseries(tmp_path / "replay" / "timeseries.csv")
    assert max(rel_diff(ta[k], tb[k]) for k in ("lat_rad", "lon_rad", "h_m", "sigma_lat_rad", "sigma_lon_rad",
                                                  "sigma_h_m")) <= 1e-9
    # the replays do not offer truth they cannot know: no true IMU bias columns in the replay's record
    assert "imu.accel_bias_true_mps2[1]" in ta and "imu.accel_bias_true_mps2[1]" not in tb


def test_replay_stepped_every_step_gives_the_same_estimates(recorded, fmus, tmp_path, build_env):
    """The replays in the multi-rate slots (star camera every 20 steps, altimeter/odometer every 10) and
    stepped at every communication step give the filter the same values."""
    log = recorded.out_dir / "sensor_log.csv"
    extra = replay_tables(fmus, log) + "[step_multiple]\nstar_sensor = 1\naltimeter = 1\nodometer = 1\n"
    scn = load_scenario(str(scenario_file(tmp_path / "r1.toml", extra))).with_overrides(
        duration_s=60.0, record_interval_s=0.1)
    res = run_scenario(scn, None, backend="fmu", plot=False, write=False)
    assert max(rel_diff(recorded.table[k], res.table[k]) for k in ESTIMATES) <= 1e-9


def test_replay_beyond_the_log_names_the_missing_time(recorded, fmus, tmp_path, build_env):
    log = recorded.out_dir / "sensor_log.csv"
    scn = load_scenario(str(scenario_file(tmp_path / "r.toml", replay_tables(fmus, log)))).with_overrides(
        duration_s=61.0)
    res = run_scenario(scn, tmp_path / "o", backend="fmu", plot=False)
    err = res.summary["error"]
    assert err["component"] == "imu" and "has no row for time_s = 60.1 s" in err["message"], err
    assert str(log) in err["message"] and res.summary["duration_s"] == pytest.approx(60.0)


def _log(path: Path, rows: list[list[float]], columns: list[str]) -> Path:
    path.write_text(",".join(["time_s", *columns]) + "\n" + "".join(",".join(repr(float(x)) for x in r) + "\n"
                                                                    for r in rows))
    return path


def test_replay_block_outputs_the_row_of_each_communication_point(tmp_path):
    cols = ["altimeter.h_meas_m", "altimeter.h_valid", "altimeter.h_count", "extra.column"]
    log = _log(tmp_path / "log.csv", [[0.0, 0.0, 0, 0, 9], [0.5, 10.25, 1, 1, 9], [1.0, 11.5, 0, 2, 9],
                                      [1.5, 12.75, 1, 3, 9]], cols)
    b = ReplayAltimeter("altimeter")
    b.set("log_file", str(log))
    b.initialize(0.0)
    assert (b.value("h_meas_m"), b.value("h_valid"), b.value("h_count")) == (0.0, False, 0)
    b.do_step(0.0, 1.0)  # a macro step: the row at its end
    assert (b.value("h_meas_m"), b.value("h_valid"), b.value("h_count")) == (11.5, False, 2)
    b.do_step(1.0, 0.5)
    assert (b.value("h_meas_m"), b.value("h_valid"), b.value("h_count")) == (12.75, True, 3)
    state = b.get_state()
    with pytest.raises(SainsInputError, match=r"has no row for time_s = 2.0 s \(the log covers 0.0 to 1.5 s\)"):
        b.do_step(1.5, 0.5)
    c = ReplayAltimeter("altimeter")
    c.set_state(state)  # a fresh instance re-reads the log
    assert c.value("h_meas_m") == 12.75
    c.set_state(state)
    with pytest.raises(SainsInputError, match="time_s = 1.25 s"):
        c.do_step(1.0, 0.25)


@pytest.mark.parametrize("content, text", [
    (None, "does not exist"),
    ("time_s,imu.dv_c_mps[1]\n0.0,1.0\n", "lacks column 'imu.dv_c_mps[2]'"),
    ("", "is empty"),
    (("time_s,imu.dv_c_mps[1],imu.dv_c_mps[2],imu.dv_c_mps[3],imu.dtheta_c_rad[1],imu.dtheta_c_rad[2],"
      "imu.dtheta_c_rad[3],imu.dt_imu_s\n0.0,1,2,3,4,5,x,7\n"), "line 2: not a number"),
    ("time_s,star_sensor.frame_count\n", "lacks column"),
])
def test_replay_block_rejects_bad_logs_naming_the_file(tmp_path, content, text):
    p = tmp_path / "log.csv"
    if content is not None:
        p.write_text(content)
    b = ReplayImu("imu")
    b.set("log_file", str(p))
    with pytest.raises(SainsInputError) as ei:
        b.initialize(0.0)
    assert text in str(ei.value) and str(p) in str(ei.value) and "imu.log_file" in str(ei.value)


def test_replay_block_checks_integer_and_boolean_columns(tmp_path):
    log = _log(tmp_path / "log.csv", [[0.0, 1.0, 2, 0]], ["altimeter.h_meas_m", "altimeter.h_valid",
                                                          "altimeter.h_count"])
    b = ReplayAltimeter("altimeter")
    b.set("log_file", str(log))
    with pytest.raises(SainsInputError, match="'h_valid' holds 2.0, not a Boolean value"):
        b.initialize(0.0)


def test_replay_classes_are_generated_from_the_sensors():
    for cls, orig in ((REPLAY_BLOCKS["imu"], Imu), (REPLAY_BLOCKS["star_sensor"], StarSensor),
                      (REPLAY_BLOCKS["altimeter"], Altimeter), (REPLAY_BLOCKS["odometer"], Odometer)):
        assert cls.ORIGINAL is orig and cls.NAME == f"replay_{orig.NAME}"
        for p in cls.ports("output"):
            q = orig.layout().ports[p.name]
            assert (p.type, p.unit, p.shape) == (q.type, q.unit, q.shape)
        assert [p.name for p in cls.ports("input")] == [p.name for p in orig.ports("input")]


# -- the perfect IMU ---------------------------------------------------------------------------

def test_perfect_imu_increments_are_f_dt_and_omega_dt():
    b = PerfectImu("imu")
    b.initialize(0.0)
    f, w = np.array([0.1, -0.2, 3.71]), np.array([1e-5, 2e-5, 7e-5])
    b.set("f_ic_c_mps2", f)
    b.set("omega_ic_c_radps", w)
    b.do_step(0.0, 0.1)
    np.testing.assert_array_equal(b.value("dv_c_mps"), f * (10 * (1.0 / 100.0)))
    np.testing.assert_array_equal(b.value("dtheta_c_rad"), w * (10 * (1.0 / 100.0)))
    assert b.value("dt_imu_s") == pytest.approx(0.1) and b.value("imu_sample_count") == 10
    for name in ("accel_bias_true_mps2", "gyro_bias_true_radps", "accel_scale_true", "gyro_nonorth_true_rad"):
        assert not np.any(b.value(name))
    assert [p.name for p in PerfectImu.PORTS] == [p.name for p in Imu.PORTS]


def test_perfect_imu_swapped_in_removes_the_accelerometer_floor(fmus, tmp_path, build_env):
    """mars_mimu for 60 s with the IMU, with the perfect IMU, and with the perfect IMU and a filter told so."""
    runs = {}
    for label, extra in (
            ("imu", ""),
            ("perfect", f'[components]\nimu = "{fmus["perfect_imu"]}"\n'),
            ("perfect_told", (f'[components]\nimu = "{fmus["perfect_imu"]}"\n'
                              "[imu]\nerrors_enabled = false\nnoise_enabled = false\n"))):
        scn = load_scenario(str(scenario_file(tmp_path / f"{label}.toml", extra))).with_overrides(duration_s=60.0)
        res = run_scenario(scn, None, backend="fmu", plot=False, write=False)
        assert res.summary["completed"], res.summary["error"]
        runs[label] = {k: v[-1] for k, v in res.table.items()}
    std, perf, told = runs["imu"], runs["perfect"], runs["perfect_told"]
    # the perfect IMU's published truth: no errors at all
    for axis in (1, 2, 3):
        assert perf[f"imu.accel_bias_true_mps2[{axis}]"] == 0.0 == perf[f"imu.gyro_bias_true_radps[{axis}]"]
    assert abs(std["imu.accel_bias_true_mps2[3]"]) > 1e-4
    # the filter's vertical accelerometer-bias estimate follows the real IMU's bias, and stays at zero without one
    assert abs(std["accel_bias_mps2[3]"]) > 1e-4
    assert abs(perf["accel_bias_mps2[3]"]) < 1e-6
    # horizontal error: the bias floor R b/g (~1.3 km) with the IMU; tens of metres with the perfect IMU
    assert std["error_horizontal_m"] > 1000.0
    assert perf["error_horizontal_m"] < 100.0
    # a filter that knows the IMU is perfect says so: its horizontal sigma collapses too
    assert std["sigma_horizontal_m"] > 1000.0 and perf["sigma_horizontal_m"] > 1000.0
    assert told["sigma_horizontal_m"] < 50.0 and told["error_horizontal_m"] < 3 * told["sigma_horizontal_m"]
    print({k: (round(v["error_horizontal_m"], 1), round(v["sigma_horizontal_m"], 1)) for k, v in runs.items()})


# -- checks before the run: one line, exit status 2 --------------------------------------------

def _one_line_exit_2(r: subprocess.CompletedProcess, *texts: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for t in texts:
        assert t in lines[0], (t, lines[0])
    return lines[0]


def test_swap_path_that_does_not_exist(tmp_path):
    p = scenario_file(tmp_path / "s.toml", f'[components]\nimu = "{tmp_path / "none.fmu"}"\n')
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "components.imu=", "none.fmu", "does not exist")
    assert not (tmp_path / "o").exists()


def test_swap_file_that_is_not_an_fmu(tmp_path):
    bad = tmp_path / "imu.fmu"
    bad.write_text("not a zip archive\n")
    p = scenario_file(tmp_path / "s.toml", f'[components]\nimu = "{bad}"\n')
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "components.imu=", "is not an FMU")


def test_swap_zip_with_path_traversal_is_refused(tmp_path, fmus):
    evil = tmp_path / "evil.fmu"
    with zipfile.ZipFile(fmus["altimeter"]) as zin, zipfile.ZipFile(evil, "w") as zout:
        zout.writestr("modelDescription.xml", zin.read("modelDescription.xml"))
        zout.writestr("../evil", "escaped the unzip directory\n")
    p = scenario_file(tmp_path / "s.toml", f'[components]\naltimeter = "{evil}"\n')
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "components.altimeter=", "unsafe entry '../evil'", "path traversal")
    assert not (tmp_path.parent / "evil").exists()


def test_swap_lacking_required_variables(tmp_path, fmus, fixture_fmus):
    p = scenario_file(tmp_path / "s.toml", f'[components]\nimu = "{fmus["altimeter"]}"\n')
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "components.imu='SainsAltimeter'", "interface mismatch", "missing input f_ic_c_mps2[1]",
                     "missing input omega_ic_c_radps[3]; and 7 more")  # the 7 outputs dv_c_mps[1] ... dt_imu_s
    p = scenario_file(tmp_path / "s2.toml", f'[components]\nimu = "{fixture_fmus["bad_imu"]}"\n')
    line = _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                            "components.imu='SainsBadImu'",
                            "missing output dv_c_mps[3]")
    assert "dv_c_mps[1]" not in line


def test_swap_with_a_mistyped_variable(tmp_path, fixture_fmus):
    p = scenario_file(tmp_path / "s.toml", f'[components]\nimu = "{fixture_fmus["bad_imu"]}"\n')
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "dt_imu_s is Integer, needs Real")


def test_scenario_parameter_out_of_range_fails_validation(tmp_path):
    p = scenario_file(tmp_path / "s.toml", "[altimeter]\nsigma_m = -1\n")
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "altimeter.sigma_m=-1", "allowed range is [0, 10000]")
    assert not (tmp_path / "o").exists()


def test_fmu_parameter_out_of_range_is_rejected_at_initialisation(tmp_path, fmus):
    """A value the scenario cannot check (a swapped FMU's own parameter) is refused by the FMU itself,
    at initialisation, before any step: one line naming the variable, exit status 2."""
    p = scenario_file(tmp_path / "s.toml", f'[components]\naltimeter = "{fmus["altimeter"]}"\n'
                                           "[component_parameters.altimeter]\nsigma_m = -1.0\n")
    out = tmp_path / "o"
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "5", "--out", str(out)),
                     "component altimeter", "altimeter.sigma_m=-1.0", "allowed range is [0, 10000]", "initialisation")
    s = json.loads((out / "summary.json").read_text())
    assert s["error"]["phase"] == "initialisation" and s["duration_s"] == 0.0
    assert not (out / "timeseries.csv").exists()


def test_swap_parameters_are_checked_against_the_fmu(tmp_path, fmus):
    p = scenario_file(tmp_path / "s.toml", f'[components]\nimu = "{fmus["replay_imu"]}"\n'
                                           "[component_parameters.imu]\nlog_fil = 'x.csv'\n")
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "component_parameters.imu.log_fil='x.csv'", "is not a parameter of replay_imu.fmu",
                     "log_file")
    p = scenario_file(tmp_path / "s2.toml", f'[components]\nimu = "{fmus["replay_imu"]}"\n'
                                            "[component_parameters.imu]\nlog_file = 3\n")
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "component_parameters.imu.log_file=3",
                     "must be a String value")
    p = scenario_file(tmp_path / "s3.toml", "[component_parameters.imu]\nlog_file = 'x.csv'\n")
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "component_parameters.imu",
                     "applies only to a swapped component")
    assert not (tmp_path / "o").exists()


def test_replay_log_without_a_needed_column_is_rejected_at_initialisation(tmp_path, fmus):
    log = tmp_path / "sensor_log.csv"
    log.write_text("time_s,imu.dv_c_mps[1]\n0.0,0.0\n")
    p = scenario_file(tmp_path / "s.toml", f'[components]\nimu = "{fmus["replay_imu"]}"\n'
                                           f'[component_parameters.imu]\nlog_file = "{log}"\n')
    _one_line_exit_2(orchestrate(str(p), "--duration-s", "1", "--out", str(tmp_path / "o")),
                     "imu.log_file=", str(log), "lacks column 'imu.dv_c_mps[2]'")


# -- a swapped FMU failing mid-run -------------------------------------------------------------

def test_fmu_raising_mid_run_stops_with_its_message_and_keeps_the_results(tmp_path, fixture_fmus):
    p = scenario_file(tmp_path / "s.toml", f'[components]\naltimeter = "{fixture_fmus["failing_altimeter"]}"\n')
    out = tmp_path / "o"
    r = orchestrate(str(p), "--duration-s", "20", "--out", str(out), "--no-plot")
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    block_message = "failing_altimeter: simulated pressure-transducer failure at t = 5 s"
    assert block_message in r.stderr and "component altimeter" in r.stderr, r.stderr
    assert "Fatal py exception" not in r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] is False and s["error"]["component"] == "altimeter"
    assert block_message in s["error"]["message"] and s["error"]["phase"] == "step"
    assert s["duration_s"] == pytest.approx(4.9)
    t = read_timeseries(out / "timeseries.csv")
    assert t["time_s"][-1] == pytest.approx(4.9) and len(t["time_s"]) == 6  # 0, 1, ..., 4 and the stop
    assert np.all(np.isfinite(t["sigma_north_m"]))
