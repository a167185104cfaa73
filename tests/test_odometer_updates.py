"""The odometer on a traverse (issue 10): the body-frame velocity update against finite differences,
and dead reckoning against the chi-square law.

* the Jacobian of the odometer's body-frame velocity (forward speed with the scale factor and the
  mean slip, the non-holonomic lateral and vertical constraints) against central differences of
  its prediction through the filter's own error injection;
* a seeded one-leg dead-reckoning run (no stars) with a 1 % odometer scale-factor error: the
  position NEES at the stop after the drive below the chi-square 99.9 % point, no odometer or
  zero-velocity update rejected.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest


def orchestrate(*args):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=600)

def test_body_velocity_jacobian_matches_finite_differences():
    """The odometer's body-frame velocity (forward speed and the non-holonomic constraints) against
    central differences of its prediction through the filter's own error injection."""
    from sains.attitude import rotvec_to_quat
    from sains.ekf import IDX, N_ERR, N_SENS, body_velocity_prediction, inject
    from sains.ins import NavState

    nav = NavState(math.radians(-14.6), math.radians(175.5), -1500.0, np.array([0.08, -0.06, 0.002]),
                   rotvec_to_quat(np.array([0.02, -0.01, 2.3])))
    sens = np.zeros(N_SENS)
    sens[IDX["odo"].start - 9] = 0.0011
    sens[IDX["tt"].start - 9] = 0.02  # the turntable's home-angle error: the case turned 1.1 deg from the body
    y0, H = body_velocity_prediction(nav, sens, 0.004)
    eps = 1e-7
    for k in [*range(3, 9), IDX["odo"].start, IDX["tt"].start]:
        d = np.zeros(N_ERR)
        d[k] = eps
        yp, _ = body_velocity_prediction(*inject(nav, sens, d), 0.004)
        yn, _ = body_velocity_prediction(*inject(nav, sens, -d), 0.004)
        np.testing.assert_allclose((yp - yn) / (2 * eps), H[:, k], rtol=0, atol=1e-9, err_msg=f"column {k}")
    assert np.all(H[:, :3] == 0.0) and np.all(H[:, 9:IDX["odo"].start] == 0.0)
    assert np.abs(H[:, IDX["tt"].start]).max() > 0.05  # ~|v| (0.1 m/s): a real column, not a zero


DR = """
[scenario]
name = "dr_one_leg"
body = "mars"
imu_grade = "ln100s"
duration_s = 980.0
[ekf]
use_stars = false
init_sigma_north_m = 0.1
init_sigma_east_m = 0.1
odometer_body_update = true
[vehicle]
terrain_slope_deg = 1.0
terrain_roughness_deg = 0.5
[odometer]
scale_sigma_ppm = 10000.0
slip_sigma = 0.005
[[traverse.legs]]
stop_s = 420.0
[[traverse.legs]]
heading_deg = 60.0
speed_mps = 0.2
distance_m = 100.0
[[traverse.legs]]
stop_s = 30.0
"""


@pytest.mark.parametrize("seed", [7, 16])  # odometer scale-factor draws of -1.8 and -1.4 sigma
def test_dead_reckoning_is_consistent_at_the_stop(tmp_path, seed):
    """Dead reckoning (IMU, odometer, altimeter; no stars) over one 100 m leg on rough terrain with
    a 1 % odometer scale-factor error and 0.5 % slip, from a position known to 0.1 m: at the stop
    after the drive the position NEES (3 dof) is below the chi-square 99.9 % point, every
    odometer update and every zero-velocity update after the drive is accepted.  (The scale factor
    carried as white noise, or the speed of eq. 11 without the non-holonomic constraints, fail it:
    the 1 % scale error alone is ~1 m along the track against a 0.1 m start.)"""
    p = tmp_path / "dr.toml"
    p.write_text(DR)
    r = orchestrate(str(p), "--backend", "inprocess", "--out", str(tmp_path / "o"), "--no-plot", "--seed", str(seed))
    assert r.returncode == 0, r.stderr
    f = json.loads((tmp_path / "o" / "summary.json").read_text())["final"]
    assert f["distance_m"] == pytest.approx(100.0, abs=1e-6)
    assert f["nees_pos"] < 16.27, f  # chi-square, 3 dof, 99.9 %
    assert f["n_speed_accepted"] > 450 and f["n_speed_rejected"] == 0 and f["n_zupt_rejected"] == 0, f


def test_turntable_home_error_is_carried(tmp_path):
    """A 1 deg turntable home-angle error (the IMU case turned from the rover body while driving) over
    the same 100 m of dead reckoning, the filter starting from the case's attitude: the lateral
    constraint then reads 1.7 % of the speed, and a filter that takes the turntable to be exactly
    home puts the track 1.7 m to the side (NEES above the chi-square 99.9 % point); with its state
    for the error (a 1 deg prior) the stop's NEES stays below it."""
    nees = {}
    for name, ekf_sigma in (("carried", "1.0"), ("ignored", "0.0")):
        text = DR.replace("[vehicle]\n", "[vehicle]\nturntable_home_error_deg = 1.0\n").replace(
            "[ekf]\n", f"[ekf]\nturntable_home_error_sigma_deg = {ekf_sigma}\n")
        p = tmp_path / f"{name}.toml"
        p.write_text(text)
        r = orchestrate(str(p), "--backend", "inprocess", "--out", str(tmp_path / name), "--no-plot", "--seed", "7")
        assert r.returncode == 0, r.stderr
        f = json.loads((tmp_path / name / "summary.json").read_text())["final"]
        assert f["distance_m"] == pytest.approx(100.0, abs=1e-6)
        assert f["n_speed_rejected"] == 0 and f["n_zupt_rejected"] == 0, (name, f)
        nees[name] = f["nees_pos"]
    assert nees["carried"] < 16.27 < nees["ignored"], nees


def test_turntable_home_error_needs_a_traverse(tmp_path):
    """A home-angle error on a vehicle that does not drive is one line and exit 2, naming the field."""
    p = tmp_path / "still.toml"
    p.write_text('[scenario]\nname = "still"\nduration_s = 10\n[vehicle]\nturntable_home_error_deg = 1.0\n')
    r = orchestrate(str(p), "--backend", "inprocess", "--out", str(tmp_path / "o"), "--no-plot")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "vehicle.turntable_home_error_rad" in r.stderr and "needs a traverse" in r.stderr
