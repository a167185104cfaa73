"""IMU indexing (issue 10): the turning case against closed forms and closed loops.

* the truth IMU of a level case turning about the vertical at a constant rate against the closed
  form of its step-mean angular rate (the planet's rate seen from the turning case);
* the index schedule's attitudes at known times (heading after each dwell and turn);
* the mechanization in closed loop, every error off, through the turns: with the coning and
  sculling corrections the position stays within 1 mm over 10 min (and without them it does not);
* the covariance propagation while turning: at a 1 s interval (interval means of F) against
  the same at the 0.1 s IMU interval;
* star smear: frames above the blur limit are rejected and counted;
* bad input: one line, exit code 2.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from sains.attitude import quat_mult, quat_to_mat
from sains.blocks.ekf import default_config
from sains.blocks.vehicle import Vehicle
from sains.ekf import N_ERR, SainsEkf
from sains.geodesy import radii_of_curvature
from sains.indexing import IndexSchedule, rotating_mean
from sains.ins import Mechanization, NavState

DEG = math.pi / 180.0


def _vehicle(**params) -> Vehicle:
    v = Vehicle("vehicle")
    v.set("rotation", "uniform")  # the planet turns at its mean rate about its pole: a closed form
    for k, x in params.items():
        v.set(k, x)
    v.initialize(0.0)
    return v


def test_turning_case_rate_against_closed_form():
    """Level case at 30 N turning about up at 5 deg/s: omega_ic_c = (wN sin psi, wN cos psi, wU + rate)."""
    lat, rate, dt = 30.0 * DEG, 5.0 * DEG, 0.3
    v = _vehicle(attitude_profile="rotate", profile_rate_radps=rate, lat_rad=lat)
    w = v.body.omega_radps
    wn, wu = w * math.cos(lat), w * math.sin(lat)
    worst = 0.0
    for k in range(200):
        t0 = k * dt
        v.do_step(t0, dt)
        p0, p1 = rate * t0, rate * (t0 + dt)
        expect = np.array([wn * (math.cos(p0) - math.cos(p1)) / (rate * dt),
                           wn * (math.sin(p1) - math.sin(p0)) / (rate * dt), wu + rate])
        worst = max(worst, float(np.abs(v.out("omega_ic_c_radps") - expect).max()))
    assert worst < 1e-13  # rad/s (2e-8 deg/h: the rounding of psi(t1) - psi(t0) at psi ~ 50 rad)


def test_turning_case_specific_force_is_the_static_one_turned():
    """|f| is the static case's, its vertical component too, and the horizontal part turns."""
    static = _vehicle(lat_rad=0.4)
    static.do_step(0.0, 1.0)
    f_l = static.out("f_ic_c_mps2").copy()  # level case: case axes = ENU
    v = _vehicle(attitude_profile="index", index_dwell_s=2.0, index_rate_radps=10.0 * DEG, lat_rad=0.4)
    sched = v.schedule
    for k in range(40):
        t0, dt = 0.7 * k, 0.7
        v.do_step(t0, dt)
        f = v.out("f_ic_c_mps2")
        # independent: a 1000-point midpoint rule of the instantaneous turned vector
        ts = t0 + (np.arange(1000) + 0.5) / 1000 * dt
        brute = np.mean([quat_to_mat(v.attitude_profile(x)[0]).T @ f_l for x in ts], axis=0)
        assert np.abs(f - brute).max() < 2e-9  # m/s^2 (the midpoint rule's own error at the rate steps)
        assert f[2] == pytest.approx(f_l[2], abs=1e-12)
    assert sched.period_s == pytest.approx(4 * 2.0 + 3 * 9.0 + 27.0)


def test_rotating_mean_small_and_zero_rate():
    a = np.array([0.0, 0.0, 1.0])
    x = np.array([1.0, 2.0, 3.0])
    assert np.allclose(rotating_mean(a, x, 0.3, 0.0, 2.0),
                       2.0 * (quat_to_mat(np.array([0, 0, math.sin(0.15), math.cos(0.15)])).T @ x), atol=1e-15)
    assert np.allclose(rotating_mean(a, x, 0.3, 1e-12, 2.0), rotating_mean(a, x, 0.3, 0.0, 2.0), atol=1e-12)


def test_index_schedule_headings():
    """After each dwell and turn the case is at the next angle (relative to the first)."""
    s = IndexSchedule.discrete([10 * DEG, 100 * DEG, 190 * DEG], 60.0, 5 * DEG)
    assert s.angle_rate(30.0) == (0.0, 0.0)
    assert s.angle_rate(60.0 + 18.0 + 1.0) == (pytest.approx(90 * DEG), 0.0)
    psi, r = s.angle_rate(60 + 18 + 60 + 18 + 60 + 18.0)  # half way back from 180 to 0
    assert psi == pytest.approx(90 * DEG) and r == pytest.approx(-5 * DEG)
    assert s.angle_rate(s.period_s + 5.0) == (pytest.approx(0.0, abs=1e-12), 0.0)
    pieces = s.pieces(55.0, 80.0)
    assert [p[3] for p in pieces] == [0.0, 5 * DEG, 0.0] and pieces[1][:2] == (60.0, 78.0)


def _closed_loop(coning: bool, duration_s: float = 600.0, dt: float = 0.1) -> tuple[float, float]:
    v = _vehicle(attitude_profile="index", index_dwell_s=60.0, index_rate_radps=5.0 * DEG, lat_rad=30.0 * DEG)
    mech = Mechanization(v.body, v.gravity, motion_corrections=coning)
    nav = NavState(v.lat, v.lon, v.h, np.zeros(3), v.q0.copy())
    rm, rp = radii_of_curvature(v.body, v.lat)
    worst = 0.0
    for k in range(int(round(duration_s / dt))):
        v.do_step(k * dt, dt)
        nav = mech.step(nav, v.out("f_ic_c_mps2") * dt, v.out("omega_ic_c_radps") * dt, dt)
        d = np.array([(nav.lat_rad - v.lat) * rm, (nav.lon_rad - v.lon) * rp * math.cos(v.lat), nav.h_m - v.h])
        worst = max(worst, float(np.linalg.norm(d)))
    dq = quat_mult(nav.q_lc, v.out("q_lc_true") * np.array([-1.0, -1.0, -1.0, 1.0]))
    return worst, 2.0 * float(np.abs(dq[:3]).max())


def test_mechanization_closed_loop_through_the_turns():
    pos_m, att_rad = _closed_loop(True)
    assert pos_m < 1e-3 and att_rad < 1e-9
    pos_off, _ = _closed_loop(False)
    assert pos_off > 5e-3  # the corrections are what closes the loop


def _filter_sigmas(cov_dt_s: float, duration_s: float = 120.0, dt: float = 0.1) -> np.ndarray:
    v = _vehicle(attitude_profile="rotate", profile_rate_radps=5.0 * DEG)
    cfg = default_config(cov_dt_s=cov_dt_s, motion_corrections=True, accel_bias_sigma_mps2=1e-3,
                         gyro_bias_sigma_radps=1e-6)
    f = SainsEkf(v.body, v.gravity, cfg)
    nav = NavState(v.lat, v.lon, v.h, np.zeros(3), v.q0.copy())
    f.reset(nav, f.initial_covariance(v.lat, v.h))
    for k in range(int(round(duration_s / dt))):
        v.do_step(k * dt, dt)
        f.propagate(v.out("f_ic_c_mps2") * dt, v.out("omega_ic_c_radps") * dt, dt)
    f.propagate_covariance()
    return f.sigmas()[:9]


def test_covariance_while_turning_matches_fine_propagation():
    coarse, fine = _filter_sigmas(1.0), _filter_sigmas(0.1)
    assert np.all(np.abs(coarse / fine - 1.0) < 0.01), coarse / fine
    assert N_ERR == 53


def orchestrate(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


@pytest.mark.parametrize("line, text", [
    ("index_angles_deg = [0.0]", "vehicle.index_angles_deg"),
    ("index_rate_deg_s = 0.0", "vehicle.index_rate_deg_s"),
])
def test_bad_indexing_is_one_line_exit_2(tmp_path, line, text):
    p = tmp_path / "bad.toml"
    p.write_text(f'[scenario]\nname = "bad"\n[vehicle]\nattitude_profile = "index"\n{line}\n')
    r = orchestrate(str(p), "--backend", "inprocess", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_rover_indexing_turns_about_the_local_vertical():
    """indexing = "rover": on a tilted site the case turns about the local vertical (l up), so
    mat_lc(t) mat_lc0^T is a rotation about up by the index angle; a turntable turns about its
    case axis instead."""
    q0 = quat_mult(np.array([math.sin(0.1), 0.0, 0.0, math.cos(0.1)]), np.array([0.0, math.sin(0.05), 0.0,
                                                                                 math.cos(0.05)]))
    up = np.array([0.0, 0.0, 1.0])
    for mode in ("rover", "turntable"):
        v = _vehicle(q_lc=q0.tolist(), attitude_profile="index", indexing=mode, index_dwell_s=10.0,
                     index_rate_radps=10 * DEG)
        t = 10.0 + 9.0 + 5.0  # dwelling at 90 deg
        rel = quat_to_mat(v.attitude_profile(t)[0]) @ quat_to_mat(q0).T
        if mode == "rover":
            assert np.allclose(rel @ up, up, atol=1e-14)
            assert math.degrees(math.atan2(rel[1, 0], rel[0, 0])) == pytest.approx(90.0, abs=1e-9)
        else:
            axis_l = quat_to_mat(q0) @ up
            assert np.allclose(rel @ axis_l, axis_l, atol=1e-14) and not np.allclose(rel @ up, up, atol=1e-3)


def test_indexed_scenario_short_run():
    """mars_ln100s_indexed, first 600 s (one turn after 300 s): below the 30 m goal, each axis within
    3 sigma, and the frames taken during the 5 deg/s turns rejected for their smear."""
    from orchestrator.run import run_scenario
    from orchestrator.scenario import load_scenario

    res = run_scenario(load_scenario("mars_ln100s_indexed").with_overrides(duration_s=600.0), None,
                       write=False, plot=False)
    f = res.summary["final"]
    assert f["sigma_horizontal_m"] < 30.0
    for axis in ("north", "east", "up"):
        assert abs(f[f"error_{axis}_m"]) <= 3.0 * f[f"sigma_{axis}_m"], (axis, f)
    assert 5 <= f["n_frames_blurred"] <= 10  # the 18 s turn, a frame every 2 s
