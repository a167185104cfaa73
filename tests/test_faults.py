"""Scheduled faults inside the sensor blocks, and the filter's recovery from them.

Short seeded versions of the fault table (``benchmarks/fault_table.py``): each fault
must leave the filter consistent (final position NEES below the chi-square(3) 99.9 %
point) and healthy, and the same fault with recovery off must lose the filter (so
each check can fail).
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from scipy.stats import chi2

from orchestrator.cli import main
from orchestrator.run import run_scenario
from orchestrator.scenario import SCENARIO_DIR, parse_scenario, resolve
from sains.blocks.altimeter import Altimeter
from sains.errors import SainsInputError
from sains.faults import encode_faults, parse_faults

NEES_999 = float(chi2.ppf(0.999, 3))


def faulty(faults, duration_s=120.0, seed=1, **ekf):
    data = tomllib.loads((SCENARIO_DIR / "mars_ln100s.toml").read_text())
    data["faults"] = faults
    if ekf:
        data["ekf"] = ekf
    return parse_scenario(data, "faulty", "test").with_overrides(seed=seed, duration_s=duration_s)


def run(scn):
    return run_scenario(scn, None, backend="inprocess", write=False, plot=False).summary


SATURATION = {"component": "accelerometer", "kind": "saturation", "start_s": 20.0, "duration_s": 10.0,
              "magnitude": 2.0}
STUCK = {"component": "gyro", "kind": "stuck", "start_s": 20.0, "duration_s": 10.0, "magnitude": 0.0}


@pytest.mark.parametrize("fault, sensor", [(SATURATION, "odometer"), (STUCK, "star")])
def test_filter_recovers_from_the_fault_and_is_lost_without_recovery(fault, sensor):
    s = run(faulty([fault]))
    f = s["final"]
    assert f["filter_ok"] == 1 and f["health_code"] == 0
    assert f["nees_pos"] < NEES_999
    assert f[f"n_recoveries_{sensor}"] >= 1
    resp = s["faults"][0]
    assert resp["kind"] == fault["kind"] and resp["recoveries"][sensor] >= 1
    assert resp["time_back_inside_3sigma_s"] is not None and resp["time_back_inside_3sigma_s"] < 30.0
    off = run(faulty([fault], recovery_enabled=False))["final"]
    assert off["filter_ok"] == 0 and off["health_code"] != 0
    assert sum(off[f"n_recoveries_{k}"] for k in ("star", "alt", "odometer")) == 0


def test_unhealthy_filter_exits_3_with_one_line(tmp_path, capsys):
    path = tmp_path / "stuck.toml"
    path.write_text((SCENARIO_DIR / "mars_ln100s.toml").read_text()
                    + "\n[ekf]\nrecovery_enabled = false\n\n[[faults]]\ncomponent = \"gyro\"\nkind = \"stuck\"\n"
                      "start_s = 20\nduration_s = 10\nmagnitude = 0.0\n")
    rc = main([str(path), "--backend", "inprocess", "--duration-s", "80", "--out", str(tmp_path / "o"), "--no-plot"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 3
    assert len(err) == 1 and "filter_ok = 0" in err[0] and "lost on the stars" in err[0]


def test_misidentified_and_nan_stars_are_rejected_not_fatal():
    s = run(faulty([{"component": "star_sensor", "kind": "misidentification", "start_s": 0.0, "rate": 0.2},
                    {"component": "star_sensor", "kind": "nan", "start_s": 10.0, "duration_s": 4.0}], 60.0))
    f = s["final"]
    assert f["filter_ok"] == 1 and f["nees_pos"] < NEES_999
    assert f["n_star_rejected"] >= 0.1 * (f["n_star_accepted"] + f["n_star_rejected"])
    assert f["n_star_invalid"] >= 5  # the NaN frames


def test_unknown_star_id_is_an_invalid_measurement():
    from sains.blocks.ekf import SainsEkfBlock

    params = resolve(faulty([], 10.0))["ekf"]
    b = SainsEkfBlock()
    for k, v in params.items():
        b.set(k, v)
    b.initialize(0.0)
    b.set("star_hip[1]", 999999)
    b.set("star_valid[1]", True)
    b.set("s_c[1,3]", 1.0)
    b.set("frame_count", 1)
    b.do_step(0.0, 0.1)
    assert b.value("n_star_invalid") == 1 and b.value("filter_ok")


def test_fault_schedule_is_checked_at_load():
    bad = [({"component": "gyro", "kind": "melt", "start_s": 1.0}, "kind"),
           ({"component": "altimeter", "kind": "misidentification", "start_s": 1.0, "rate": 0.1}, "does not apply"),
           ({"component": "gyro", "kind": "saturation", "start_s": 1.0}, "magnitude"),
           ({"component": "gyro", "kind": "nan", "start_s": -1.0}, "start_s"),
           ({"component": "gyro", "kind": "nan", "start_s": 1.0, "colour": 1}, "unknown key"),
           ({"component": "lidar", "kind": "nan", "start_s": 1.0}, "component")]
    for entry, word in bad:
        with pytest.raises(SainsInputError, match=word):
            faulty([entry])
    with pytest.raises(SainsInputError, match="inside the run"):
        resolve(faulty([{"component": "gyro", "kind": "nan", "start_s": 500.0}], 100.0))
    with pytest.raises(SainsInputError, match="JSON"):
        parse_faults("[{")
    with pytest.raises(SainsInputError, match="pole"):
        resolve(parse_scenario({"site": {"lat_deg": 90.0}}, "pole", "test"))


def test_faults_reach_the_block_through_its_port_and_survive_a_state_round_trip():
    fault = parse_faults(encode_faults(parse_faults(
        '[{"component":"altimeter","kind":"outliers","start_s":0,"rate":0.5,"magnitude":100}]')))

    def block():
        b = Altimeter()
        b.set("faults", encode_faults(fault))
        b.set("seed", 3)
        b.initialize(0.0)
        return b

    def steps(b, k0, n):
        out = []
        for k in range(k0, k0 + n):
            b.do_step(k * 1.0, 1.0)
            out.append(b.value("h_meas_m"))
        return out

    a = block()
    first = steps(a, 0, 20)
    assert np.sum(np.abs(first) > 10.0) >= 3  # outliers of 100 m against 1 m of noise, rate 0.5
    st = a.get_state()
    cont = steps(a, 20, 20)
    b = block()
    b.set_state(st)
    assert steps(b, 20, 20) == cont


def test_faults_act_the_same_inside_the_fmus():
    """The schedule travels as the FMUs' faults parameter: the FMU backend gives the in-process table."""
    scn = faulty([STUCK, {"component": "altimeter", "kind": "bias_step", "start_s": 5.0, "magnitude": 3.0},
                  {"component": "star_sensor", "kind": "misidentification", "start_s": 0.0, "rate": 0.1}], 40.0)
    a = run_scenario(scn, None, backend="inprocess", write=False, plot=False)
    b = run_scenario(scn, None, backend="fmu", write=False, plot=False)
    assert a.summary["error"] is None and b.summary["error"] is None
    assert a.summary["final"]["n_recoveries_star"] >= 1
    for col, x in a.table.items():
        y = b.table[col]
        assert ((x == y) | (np.isnan(x) & np.isnan(y))).all(), col
