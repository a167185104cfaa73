"""The rover traverse (issue 10) against independent computations and closed loops.

* the distance of a scripted path: the truth's end point of a due-north leg against the meridian
  arc (scipy quadrature of the radius of curvature), and its distance output against the legs';
* the mechanization in closed loop over a short traverse (stop, turns, drives on rough terrain,
  an indexed stop), every error off: position error below 1 mm;
* a short seeded run: speed updates accepted while driving, summary fields, error within 3 sigma;
* bad input: one line, exit code 2.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from sains.attitude import quat_mult
from sains.blocks.vehicle import LEGS_MAX, Vehicle
from sains.geodesy import radii_of_curvature
from sains.ins import Mechanization, NavState
from sains.traverse import start_attitude, terrain_from_params

DEG = math.pi / 180.0


def _vehicle(legs, **params) -> Vehicle:
    v = Vehicle("vehicle")
    v.set("rotation", "uniform")
    v.set("gravity_field", "normal")
    for k, x in params.items():
        v.set(k, x)

    def pad(xs, fill=0.0):
        return list(xs) + [fill] * (LEGS_MAX - len(xs))
    v.set("leg_count", len(legs))
    v.set("leg_heading_rad", pad([lg[0] for lg in legs]))
    v.set("leg_speed_mps", pad([lg[1] for lg in legs]))
    v.set("leg_duration_s", pad([lg[2] for lg in legs]))
    v.set("leg_index", pad([lg[3] for lg in legs], False))
    v.set("q_lc", start_attitude(0.0, terrain_from_params(v.param)).tolist())
    v.initialize(0.0)
    return v


def test_due_north_leg_against_the_meridian_arc():
    lat0, h0, v_mps, dur, ramp = 10.0 * DEG, 100.0, 0.5, 1010.0, 10.0
    v = _vehicle([(0.0, v_mps, dur, False)], lat_rad=lat0, h_m=h0, ramp_s=ramp)
    dt = 1.0
    for k in range(int(dur) + 5):
        v.do_step(k * dt, dt)
    d = v_mps * (dur - ramp)  # 500 m
    assert v.out("distance_true_m")[0] == pytest.approx(d, abs=1e-9)

    def arc(lat):
        return quad(lambda p: radii_of_curvature(v.body, p)[0] + h0, lat0, lat, epsabs=1e-9, epsrel=1e-13)[0]
    lat_end = brentq(lambda x: arc(x) - d, lat0, lat0 + 1e-3, xtol=1e-15)
    rm = radii_of_curvature(v.body, lat_end)[0]
    assert abs(v.out("lat_true_rad")[0] - lat_end) * rm < 1e-4  # m
    assert v.out("lon_true_rad")[0] == 0.0 and np.allclose(v.out("v_true_l_mps"), 0.0)


_LEGS = [(0.0, 0.0, 20.0, False), (45 * DEG, 0.2, 100.0, False), (0.0, 0.0, 80.0, True),
         (170 * DEG, 0.1, 60.0, False), (0.0, 0.0, 20.0, False)]


def test_mechanization_closed_loop_over_a_traverse():
    v = _vehicle(_LEGS, lat_rad=20 * DEG, attitude_profile="index", index_dwell_s=5.0, terrain_slope_rad=2 * DEG,
                 terrain_roughness_rad=0.5 * DEG, terrain_wavelength_m=20.0)
    assert v.traverse.distance_m == pytest.approx(0.2 * 90.0 + 0.1 * 50.0)
    mech = Mechanization(v.body, v.gravity, motion_corrections=True)
    nav = NavState(v.lat, v.lon, v.h, np.zeros(3), v.q0.copy())
    dt = 0.1
    worst = 0.0
    for k in range(int(round((v.traverse.t_end + 10.0) / dt))):
        v.do_step(k * dt, dt)
        nav = mech.step(nav, v.out("f_ic_c_mps2") * dt, v.out("omega_ic_c_radps") * dt, dt)
        lat = v.out("lat_true_rad")[0]
        rm, rp = radii_of_curvature(v.body, lat)
        d = np.array([(nav.lat_rad - lat) * rm, (nav.lon_rad - v.out("lon_true_rad")[0]) * rp * math.cos(lat),
                      nav.h_m - v.out("h_true_m")[0]])
        worst = max(worst, float(np.linalg.norm(d)))
    assert v.out("distance_true_m")[0] == pytest.approx(v.traverse.distance_m)
    dq = quat_mult(nav.q_lc, v.out("q_lc_true") * np.array([-1.0, -1.0, -1.0, 1.0]))
    assert worst < 1e-3 and 2.0 * np.abs(dq[:3]).max() < 1e-8


SHORT = """
[scenario]
name = "short_traverse"
body = "mars"
imu_grade = "ln100s"
duration_s = {duration}
[truth]
deflection_error_sigma_arcsec = 1.0
[ekf]
deflection_sigma_arcsec = 1.0
pck = "pck00011.tpc"
[vehicle]
attitude_profile = "index"
index_dwell_s = 60.0
terrain_roughness_deg = 0.5
[odometer]
scale_sigma_ppm = 2000.0
slip_sigma = 0.005
[star_sensor]
exposure_s = 0.1
{legs}
"""


def orchestrate(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


def test_short_traverse_run(tmp_path):
    legs = ("[[traverse.legs]]\nstop_s = 420.0\nindex = true\n"
            "[[traverse.legs]]\nheading_deg = 60.0\nspeed_mps = 0.2\ndistance_m = 40.0\n"
            "[[traverse.legs]]\nstop_s = 30.0\n")
    p = tmp_path / "short.toml"
    p.write_text(SHORT.format(duration=700.0, legs=legs))
    r = orchestrate(str(p), "--backend", "inprocess", "--out", str(tmp_path / "o"), "--no-plot")
    assert r.returncode == 0, r.stderr
    f = json.loads((tmp_path / "o" / "summary.json").read_text())["final"]
    assert f["distance_m"] == pytest.approx(40.0, abs=1e-6)
    assert f["n_speed_accepted"] > 150 and f["n_speed_rejected"] <= 2
    for axis in ("north", "east", "up"):
        assert abs(f[f"error_{axis}_m"]) <= 3.0 * f[f"sigma_{axis}_m"], (axis, f)


@pytest.mark.parametrize("legs, text", [
    ("[[traverse.legs]]\nheading_deg = 0.0\nspeed_mps = -0.1\nduration_s = 100.0\n", "traverse.legs[1].speed_mps"),
    ("[traverse]\nlegs = []\n", "traverse.legs"),
    ("[[traverse.legs]]\nheading_deg = 0.0\nspeed_mps = 5.0\ndistance_m = 6000000.0\n", "latitude"),
])
def test_bad_traverse_is_one_line_exit_2(tmp_path, legs, text):
    p = tmp_path / "bad.toml"
    p.write_text(f'[scenario]\nname = "bad"\n{legs}')
    r = orchestrate(str(p), "--backend", "inprocess", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
