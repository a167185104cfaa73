"""The position error budget (the paper's Tables 3 and 4) by linear covariance analysis.

* the rows sum to the covariance of an ordinary run of the same scenario (recorder off), by
  linearity (measured: ~1e-13 relative for mars_ln100s at 1000 s; the test allows 1e-6);
* for mars_ln100s the accelerometer-bias row dominates latitude and longitude and equals the floor
  R sigma_b / g, written out here from the ellipsoid, the LN-100S bias (25 ug) and the equatorial
  gravity GM/a^2 (1 + 3/2 J2) - omega^2 a, within 3 m of its ~220 m per axis; the altimeter row
  dominates height;
* a source switched off in the scenario (star-sensor errors, the altimeter) has a zero row;
* the gravity-model row is exactly zero when truth and filter agree; with truth 20x20 and filter 5x5
  it is non-zero and equals the error of a noise-free run (the only error source left) within 2%;
* the CLI writes budget.json and budget.md, and a bad scenario is one line, exit 2.
"""

from __future__ import annotations

import json
import math

import pytest

from orchestrator.budget import run_budget
from orchestrator.cli import cmd_budget
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario
from sains.bodies import get_body
from sains.constants import G0_MPS2
from sains.blocks.ekf import default_config
from sains.ekf import SainsEkf
from sains.errors import SainsInputError

VKEYS = ("var_lat_rad2", "var_lon_rad2", "var_h_m2")

NOISE_FREE_GRAVITY_MISMATCH = """
[scenario]
name = "grav20_noise_free"
body = "mars"
imu_grade = "ln100s"
duration_s = 200
[truth]
gravity_field = "gmm3"
gravity_degree = 20
pck = "pck00008.tpc"
catalogue_errors = false
time_tag_bias_s = 0.0
time_tag_jitter_s = 0.0
[imu]
errors_enabled = false
noise_enabled = false
[star_sensor]
errors_enabled = false
noise_enabled = false
almanac_error_sigma_arcsec = 0
[altimeter]
noise_enabled = false
[odometer]
noise_enabled = false
[ekf]
init_perturb = false
"""


SOURCES_OFF = """
[scenario]
name = "stars_errors_and_altimeter_off"
body = "mars"
imu_grade = "ln100s"
duration_s = 60
[star_sensor]
errors_enabled = false
[ekf]
use_altimeter = false
"""


@pytest.fixture(scope="module")
def ln100s():
    return run_budget("mars_ln100s", None)


def _rows(b):
    return {r["key"]: r for r in b["rows"]}


def test_recorder_is_off_by_default():
    from sains.bodies import get_body
    from sains.instruments import IMU_GRADES

    cfg = default_config(**IMU_GRADES["ln100s"].values(), star_bias_sigma=0.0, star_scale_sigma=0.0,
                         star_nonorth_sigma_rad=0.0)
    assert SainsEkf(get_body("mars"), None, cfg).recorder is None


def test_rows_sum_to_an_ordinary_runs_covariance(ln100s):
    """The sum of the rows against the filter of an ordinary run (recorder off), final sigmas in lat, lon, h."""
    t = run_scenario(load_scenario("mars_ln100s"), None, write=False, plot=False).table
    b = ln100s
    assert b["duration_s"] == pytest.approx(1000.0) and t["time_s"][-1] == pytest.approx(1000.0)
    for k, col in zip(VKEYS, ("sigma_lat_rad", "sigma_lon_rad", "sigma_h_m")):
        assert math.sqrt(b["sum"][k]) == pytest.approx(float(t[col][-1]), rel=1e-6), k


def test_accel_bias_dominates_horizontal_and_equals_floor(ln100s):
    r = _rows(ln100s)
    ba = r["imu_ba"]
    for k, pk in (("var_lat_rad2", "pct_lat"), ("var_lon_rad2", "pct_lon")):
        assert ba[k] == max(x[k] for x in ln100s["rows"])
        assert ba[pk] > 90.0
    # R sigma_b / g at 0 N, h = 0: R_m = b^2/a north, R_p = a east; J2 of GMM-3 (unnormalised)
    body = get_body("mars")
    a, gm, w = body.a_m, body.gm_m3ps2, body.omega_radps
    g = gm / a**2 * (1.0 + 1.5 * 1.9566e-3) - w * w * a
    sigma_b = 0.025e-3 * G0_MPS2  # LN-100S accelerometer bias, 0.025 mg (the paper's Table 2)
    for k, radius in (("var_lat_rad2", body.b_m**2 / a), ("var_lon_rad2", a)):
        assert abs(math.sqrt(ba[k]) * radius - radius * sigma_b / g) < 3.0, k  # metres


def test_source_switched_off_has_a_zero_row(tmp_path):
    p = tmp_path / "off.toml"
    p.write_text(SOURCES_OFF)
    r = _rows(run_budget(str(p), None))
    for key in ("star_bs", "star_xs", "star_ns", "r_alt"):
        assert all(r[key][k] == 0.0 for k in VKEYS), key
    assert r["imu_ba"]["var_lat_rad2"] > 0.0 and r["r_star"]["var_lat_rad2"] > 0.0


def test_altimeter_dominates_height(ln100s):
    r = _rows(ln100s)
    assert r["r_alt"]["var_h_m2"] == max(x["var_h_m2"] for x in ln100s["rows"])
    assert r["r_alt"]["pct_h"] > 50.0


def test_gravity_row_zero_when_models_agree(ln100s):
    g = _rows(ln100s)["gravity"]
    assert ln100s["gravity"]["same"]
    assert not g["modelled"]
    assert all(g[k] == 0.0 for k in VKEYS)


def test_gravity_row_matches_noise_free_run_when_models_differ(tmp_path):
    p = tmp_path / "grav20.toml"
    p.write_text(NOISE_FREE_GRAVITY_MISMATCH)
    b = run_budget(str(p), None)
    assert not b["gravity"]["same"]
    assert b["gravity"]["truth"]["degree"] == 20 and b["gravity"]["filter"]["degree"] == 5
    g = _rows(b)["gravity"]
    assert g["var_lat_rad2"] > 0 and g["var_lon_rad2"] > 0
    d = g["deterministic_error"]  # truth minus estimate
    assert math.hypot(d["north_m"], d["east_m"]) > 100.0  # the 20x20 - 5x5 deflection at 0 N 0 E
    # with every other error source off, the run's own error (estimate minus truth) is the gravity error
    err = b["run_final_error_m"]
    assert -err["north"] == pytest.approx(d["north_m"], rel=0.02)
    assert -err["east"] == pytest.approx(d["east_m"], rel=0.02)
    # the modelled rows still sum to the filter's total
    for k in VKEYS:
        assert abs(b["sum"][k] / b["total"][k] - 1.0) < 1e-6


def test_cli_writes_json_and_markdown(tmp_path, capsys):
    out = tmp_path / "b"
    assert cmd_budget(["mars_ln100s", "--duration-s", "60", "--out", str(out)]) == 0
    b = json.loads((out / "budget.json").read_text())
    assert b["scenario"] == "mars_ln100s" and b["seed"] == 1 and "versions" in b
    assert b["duration_s"] == pytest.approx(60.0)
    assert {"total", "sum", "rows"} <= set(b)
    for r in b["rows"]:
        assert {"source", "var_lat_rad2", "var_lon_rad2", "var_h_m2", "pct_lat", "pct_lon", "pct_h"} <= set(r)
    md = (out / "budget.md").read_text()
    for s in ("Table 3 form", "Table 4 form", "8.1780e-10", "85.3 %", "78.9 %", "IMU: accelerometer bias"):
        assert s in md
    assert "budget.json" in capsys.readouterr().out


def test_bad_scenario_is_one_line(capsys):
    with pytest.raises(SainsInputError) as exc:
        cmd_budget(["no_such_scenario"])
    assert "\n" not in str(exc.value) and "no_such_scenario" in str(exc.value)
    with pytest.raises(SystemExit) as ex:
        cmd_budget(["mars_ln100s", "--duration-s", "-3"])
    assert ex.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "duration-s" in err
    from orchestrator import cli

    assert cli.main(["budget", "no_such_scenario"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("orchestrate: error:")


def test_indexing_removes_the_bias_row_and_the_deflection_knowledge_dominates():
    """mars_ln100s_indexed after two index positions (0 and 90 deg, 400 s): the accelerometer-bias
    row falls below a tenth of the floor (R sigma_b/g)^2 it equals without indexing, and the largest
    horizontal row is the stated gravity knowledge, a 1" deflection: R x 1" per axis (closed form,
    R_m = b^2/a north and R_p = a east at 0 N), within 1 m of its ~16 m."""
    from orchestrator.budget_doc import budget_markdown
    from sains.constants import ARCSEC

    scn = load_scenario("mars_ln100s_indexed").with_overrides(duration_s=400.0)
    b = run_budget(scn, None)
    r = _rows(b)
    fl = b["accel_bias_floor"]
    assert fl["accel_bias_row_over_floor_lat"] < 0.1 and fl["accel_bias_row_over_floor_lon"] < 0.1
    body = get_body("mars", "pck00011.tpc")
    a = body.a_m
    for k, radius in (("var_lat_rad2", body.b_m**2 / a), ("var_lon_rad2", a)):
        assert r["model_dfl"][k] == max(x[k] for x in b["rows"] if x["modelled"]), k
        assert abs(math.sqrt(r["model_dfl"][k]) * radius - radius * 1.0 * ARCSEC) < 1.0, k  # metres
        assert b["sum"][k] == pytest.approx(b["total"][k], rel=1e-6)
    md = budget_markdown(b)
    assert "The accelerometer bias is no longer the floor" in md
    assert "instead: Model: deflection of the vertical" in md


SHORT_TRAVERSE = """
[scenario]
name = "short_traverse_budget"
body = "mars"
imu_grade = "ln100s"
duration_s = 200.0
[odometer]
scale_sigma_ppm = 2000.0
slip_sigma = 0.005
[[traverse.legs]]
stop_s = 40.0
[[traverse.legs]]
heading_deg = 30.0
speed_mps = 0.2
distance_m = 20.0
[[traverse.legs]]
stop_s = 40.0
"""


def test_a_traverse_budget_closes_with_its_odometer_row(tmp_path):
    """Driving, the odometer's scale-factor state enters the position: the budget has its row, and the
    rows still sum to the filter's whole covariance (the closure measured ~1e-13; without the odometer
    row it was 2e-4 of the largest element for this 20 m drive)."""
    p = tmp_path / "drive.toml"
    p.write_text(SHORT_TRAVERSE)
    b = run_budget(str(p), None)
    r = _rows(b)
    assert b["operations"]["accepted"]["speed"] > 50
    assert r["odo_scale"]["var_lat_rad2"] > 0.0 and r["odo_scale"]["var_lon_rad2"] > 0.0
    assert b["sum_minus_total_relative"]["max_abs_matrix_diff_over_max_abs"] < 1e-9
    for k in VKEYS:
        assert b["sum"][k] == pytest.approx(b["total"][k], rel=1e-9), k
