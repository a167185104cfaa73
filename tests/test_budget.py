"""The position error budget (the paper's Tables 3 and 4) by linear covariance analysis.

* the rows sum to the total by linearity (measured: ~2e-13 relative for mars_ln100s at 1000 s; the
  test allows 1%), and the total is the filter's own final covariance;
* for mars_ln100s the accelerometer-bias row dominates latitude and longitude and equals the floor
  (R sigma_b / g)^2 within 15% (measured: 0.2%), and the altimeter row dominates height;
* the gravity-model row is exactly zero when truth and filter agree; with truth 20x20 and filter 5x5
  it is non-zero and equals the error of a noise-free run (the only error source left) within 2%;
* the CLI writes budget.json and budget.md, and a bad scenario is one line, exit 2.
"""

from __future__ import annotations

import json
import math

import pytest

from orchestrator.budget import cmd_budget, run_budget
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario
from sains.ekf import FilterConfig, SainsEkf
from sains.errors import SainsInputError

VKEYS = ("var_lat_rad2", "var_lon_rad2", "var_h_m2")

NOISE_FREE_GRAVITY_MISMATCH = """
[scenario]
name = "grav20_noise_free"
body = "mars"
imu_grade = "ln100s"
duration_s = 200
[gravity]
truth_degree = 20
filter_degree = 5
[imu]
errors_enabled = false
noise_enabled = false
[star_sensor]
errors_enabled = false
noise_enabled = false
almanac_error_arcsec = 0
[altimeter]
noise_enabled = false
[odometer]
noise_enabled = false
[ekf]
init_perturb = false
"""


@pytest.fixture(scope="module")
def ln100s():
    return run_budget("mars_ln100s", None)


def _rows(b):
    return {r["key"]: r for r in b["rows"]}


def test_recorder_is_off_by_default():
    from sains.bodies import get_body
    from sains.instruments import IMU_GRADES

    imu = {k: v for k, v in IMU_GRADES["ln100s"].as_dict().items() if k != "name"}
    cfg = FilterConfig(**imu, star_bias_sigma=0.0, star_scale_sigma=0.0, star_nonorth_sigma_rad=0.0)
    assert SainsEkf(get_body("mars"), None, cfg).recorder is None


def test_rows_sum_to_total(ln100s):
    b = ln100s
    assert b["duration_s"] == pytest.approx(1000.0)
    for k in VKEYS:
        s = sum(r[k] for r in b["rows"] if r["modelled"])
        assert s == pytest.approx(b["sum"][k], rel=1e-12)
        assert abs(s / b["total"][k] - 1.0) < 0.01, (k, s, b["total"][k])
    # measured ~1e-13: the recursion is linear, so it closes to rounding
    assert max(abs(v) for v in b["sum_minus_total_relative"].values()) < 1e-9
    assert sum(r["pct_lat"] for r in b["rows"] if r["modelled"]) == pytest.approx(100.0, abs=1e-6)


def test_total_is_the_filters_final_covariance(ln100s):
    """The total against an ordinary run (recorder off): the recorder changes nothing."""
    f = run_scenario(load_scenario("mars_ln100s"), None, write=False, plot=False).summary["final"]
    s = ln100s["final_sigma_m"]
    assert s["north"] == pytest.approx(f["sigma_north_m"], rel=1e-9)
    assert s["east"] == pytest.approx(f["sigma_east_m"], rel=1e-9)
    assert s["up"] == pytest.approx(f["sigma_up_m"], rel=1e-9)


def test_accel_bias_dominates_horizontal_and_equals_floor(ln100s):
    r = _rows(ln100s)
    ba = r["imu_ba"]
    for k, pk in (("var_lat_rad2", "pct_lat"), ("var_lon_rad2", "pct_lon")):
        assert ba[k] == max(x[k] for x in ln100s["rows"])
        assert ba[pk] > 90.0
    fl = ln100s["accel_bias_floor"]
    assert fl["var_lat_rad2"] == pytest.approx((fl["north_m"] / ln100s["radii_m"]["north"]) ** 2)
    assert abs(ba["var_lat_rad2"] / fl["var_lat_rad2"] - 1.0) <= 0.15
    assert abs(ba["var_lon_rad2"] / fl["var_lon_rad2"] - 1.0) <= 0.15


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

    if "budget" in getattr(cli, "SUBCOMMANDS", ()):  # once the lead has wired it in
        assert cli.main(["budget", "no_such_scenario"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("orchestrate: error:")
