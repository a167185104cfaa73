"""Sensor models: every error term comes back from the samples it generates.

* Units: the conversions of the instrument tables against hand values.
* IMU: a 24-position, rate-table calibration recovers the bias, the scale
  factors and the six non-orthogonality terms of each triad by least squares
  (each within 4.5 standard errors of the truth the block publishes), and the
  noise density from the sample std and the Allan deviation (within 5%).
* Star camera: bias, scale and non-orthogonality by least squares over many
  directions; noise from the residuals.
* Altimeter and odometer: noise sigma, dropout rate, the wheels-still flag.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sains.blocks import Altimeter, Imu, Odometer, StarSensor
from sains.constants import ARCSEC
from sains.instruments import IMU_GRADES, nonorthogonality_jacobian, nonorthogonality_matrix
from sains.units import (arcsec_to_rad, deg_per_h_to_radps, deg_per_rth_to_radps_per_rthz, mg_to_mps2, ppm_to_ratio,
                         ug_per_rthz_to_mps2_per_rthz)


def test_unit_conversions():
    assert mg_to_mps2(1.0) == pytest.approx(9.80665e-3, rel=1e-15)
    assert ug_per_rthz_to_mps2_per_rthz(10.0) == pytest.approx(9.80665e-5, rel=1e-15)
    assert deg_per_h_to_radps(1.0) == pytest.approx(math.pi / 180 / 3600, rel=1e-15)
    assert deg_per_h_to_radps(1.0) == pytest.approx(4.84813681109536e-06, rel=1e-12)
    assert deg_per_rth_to_radps_per_rthz(1.0) == pytest.approx(math.pi / 180 / 60, rel=1e-15)
    assert ppm_to_ratio(175.0) == pytest.approx(1.75e-4, rel=1e-15)
    assert arcsec_to_rad(1.0) == pytest.approx(4.84813681109536e-06, rel=1e-12)
    mimu, ln = IMU_GRADES["mimu"], IMU_GRADES["ln100s"]
    assert mimu.accel_bias_sigma_mps2 == pytest.approx(9.80665e-4)  # 0.1 mg
    assert ln.accel_bias_sigma_mps2 == pytest.approx(2.4516625e-4)  # 0.025 mg
    assert mimu.gyro_noise_radps_per_rthz == pytest.approx(0.01 * math.pi / 180 / 60)
    assert ln.gyro_nonorth_sigma_rad == pytest.approx(ARCSEC)


def test_nonorthogonality_matrix_matches_eq2_and_its_jacobian():
    nu = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])  # xy xz yx yz zx zy
    Y = nonorthogonality_matrix(nu)
    np.testing.assert_array_equal(Y, [[0, 2, -1], [-4, 0, 3], [6, -5, 0]])
    v = np.array([0.3, -0.7, 1.1])
    np.testing.assert_allclose(nonorthogonality_jacobian(v) @ nu, Y @ v, rtol=1e-15)


def _cube_rotations():
    """The 24 proper rotations of the cube: orientations of a multi-position test."""
    mats = []
    for perm in ((0, 1, 2), (1, 2, 0), (2, 0, 1), (1, 0, 2), (0, 2, 1), (2, 1, 0)):
        for signs in ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1), (-1, 1, 1), (1, -1, 1), (1, 1, -1),
                      (-1, -1, -1)):
            m = np.zeros((3, 3))
            for i, (j, s) in enumerate(zip(perm, signs)):
                m[i, j] = s
            if np.isclose(np.linalg.det(m), 1.0):
                mats.append(m)
    return mats


def _calibrate(y: np.ndarray, x: np.ndarray, sigma_y: float):
    """Least squares y = M x + c; returns (M, c, standard errors of M and c)."""
    A = np.hstack([x, np.ones((len(x), 1))])
    sol, *_ = np.linalg.lstsq(A, y, rcond=None)
    cov = sigma_y**2 * np.linalg.inv(A.T @ A)
    se = np.sqrt(np.diag(cov))
    return sol[:3].T, sol[3], se[:3], se[3]


def _split(M: np.ndarray):
    """I + Y + Xi -> (xi, nu) with nu = [xy, xz, yx, yz, zx, zy]."""
    D = M - np.eye(3)
    xi = np.diag(D).copy()
    nu = np.array([-D[0, 2], D[0, 1], D[1, 2], -D[1, 0], -D[2, 1], D[2, 0]])
    return xi, nu


def _imu(grade: str, **params) -> Imu:
    """An initialised IMU block with a data sheet's sigmas and ``params``."""
    imu = Imu()
    for name, value in {**IMU_GRADES[grade].values(), **params}.items():
        imu.set(name, value)
    imu.initialize(0.0)
    return imu


@pytest.mark.parametrize("grade", ["mimu", "ln100s"])
def test_imu_errors_recovered_by_multi_position_calibration(grade):
    imu = _imu(grade, seed=11)
    g = IMU_GRADES[grade]
    t_pos = 2000.0  # s per position
    f0 = np.array([0.0, 0.0, 9.80665])
    w0 = np.array([0.0, 0.0, 1.0])  # a rate table turning at 1 rad/s
    xs_f, ys_f, xs_w, ys_w = [], [], [], []
    t = 0.0
    for R in _cube_rotations():
        for f_true, w_true in ((R @ f0, R @ w0),):
            imu.set("f_ic_c_mps2", f_true)
            imu.set("omega_ic_c_radps", w_true)
            imu.do_step(t, t_pos)
            t += t_pos
            xs_f.append(f_true)
            ys_f.append(imu.value("dv_c_mps") / t_pos)
            xs_w.append(w_true)
            ys_w.append(imu.value("dtheta_c_rad") / t_pos)
    for xs, ys, noise, pre, suf in ((xs_f, ys_f, g.accel_noise_mps2_per_rthz, "accel", "_mps2"),
                                    (xs_w, ys_w, g.gyro_noise_radps_per_rthz, "gyro", "_radps")):
        M, c, se_m, se_c = _calibrate(np.array(ys), np.array(xs), noise / math.sqrt(t_pos))
        xi, nu = _split(M)
        bias = np.linalg.solve(M, c)
        true_b = imu.value(f"{pre}_bias_true{suf}")
        true_xi = imu.value(f"{pre}_scale_true")
        true_nu = imu.value(f"{pre}_nonorth_true_rad")
        se_b = se_c  # M ~ I to 1e-4: the bias error is that of c
        # scale and non-orthogonality: the standard error of an M element is se_m (same design per row)
        assert np.all(np.abs(bias - true_b) < 4.5 * se_b + 1e-3 * np.abs(true_b)), (pre, bias, true_b)
        assert np.all(np.abs(xi - true_xi) < 4.5 * se_m.max()), (pre, xi, true_xi)
        assert np.all(np.abs(nu - true_nu) < 4.5 * se_m.max()), (pre, nu, true_nu)
        # and the calibration resolves the errors (its precision is much finer than the spec)
        spec_b = getattr(g, f"{pre}_bias_sigma{suf}")
        assert se_b < 0.2 * spec_b and se_m.max() < 0.2 * getattr(g, f"{pre}_scale_sigma")


@pytest.mark.parametrize("grade", ["mimu", "ln100s"])
def test_imu_noise_density_from_std_and_allan_deviation(grade):
    imu = _imu(grade, seed=5, errors_enabled=False)
    imu.set("f_ic_c_mps2", [0.0, 0.0, 3.71])
    imu.set("omega_ic_c_radps", [0.0, 7e-5, 0.0])
    dt, n = 0.1, 20000
    dv = np.empty((n, 3))
    dth = np.empty((n, 3))
    for k in range(n):
        imu.do_step(k * dt, dt)
        dv[k] = imu.value("dv_c_mps")
        dth[k] = imu.value("dtheta_c_rad")
    g = IMU_GRADES[grade]
    # sample std of the increments: density * sqrt(dt)
    for inc, density in ((dv, g.accel_noise_mps2_per_rthz), (dth, g.gyro_noise_radps_per_rthz)):
        est = (inc - inc.mean(axis=0)).std(axis=0, ddof=1) / math.sqrt(dt)
        np.testing.assert_allclose(est, density, rtol=0.05)
        # Allan deviation of the rate at tau = m dt: white noise gives density / sqrt(tau)
        rate = inc / dt
        for m in (1, 10, 100):
            tau = m * dt
            avg = rate[: (n // m) * m].reshape(-1, m, 3).mean(axis=1)
            adev = np.sqrt(0.5 * np.mean(np.diff(avg, axis=0) ** 2, axis=0))
            np.testing.assert_allclose(adev * math.sqrt(tau), density, rtol=0.05 if m < 100 else 0.1)


def test_imu_increments_count_the_internal_samples():
    imu = Imu()
    imu.set("sample_rate_hz", 100.0)
    imu.set("errors_enabled", False)
    imu.set("noise_enabled", False)
    imu.initialize(0.0)
    imu.set("f_ic_c_mps2", [1.0, 2.0, 3.0])
    imu.do_step(0.0, 0.1)
    assert imu.value("imu_sample_count") == 10
    assert imu.value("dt_imu_s") == pytest.approx(0.1)
    np.testing.assert_allclose(imu.value("dv_c_mps"), [0.1, 0.2, 0.3], rtol=1e-14)


def test_star_camera_errors_recovered_by_least_squares():
    cam = StarSensor()
    cam.set("bias_sigma", 20 * ARCSEC)
    cam.set("scale_sigma", 1e-4)
    cam.set("nonorth_sigma_rad", 20 * ARCSEC)
    cam.set("seed", 3)
    cam.initialize(0.0)
    rng = np.random.default_rng(9)
    s = rng.standard_normal((4000, 3))
    s /= np.linalg.norm(s, axis=1)[:, None]
    y = np.array([cam.measure(v) for v in s])
    sigma = cam.param("noise_sigma_rad")
    M, c, se_m, se_c = _calibrate(y, s, sigma)
    xi, nu = _split(M)
    bias = np.linalg.solve(M, c)
    assert np.all(np.abs(bias - cam.value("star_bias_true")) < 4.5 * se_c)
    assert np.all(np.abs(xi - cam.value("star_scale_true")) < 4.5 * se_m.max())
    assert np.all(np.abs(nu - cam.value("star_nonorth_true_rad")) < 4.5 * se_m.max())
    resid = y - (s @ M.T + c)
    assert resid.std(ddof=12) == pytest.approx(sigma, rel=0.05)


def test_altimeter_noise_and_dropouts():
    alt = Altimeter()
    alt.set("sigma_m", 2.0)
    alt.set("dropout_probability", 0.2)
    alt.set("rate_hz", 10.0)
    alt.initialize(0.0)
    alt.set("h_true_m", 100.0)
    h, valid = [], []
    for k in range(20000):
        alt.do_step(k * 0.1, 0.1)
        h.append(alt.value("h_meas_m"))
        valid.append(alt.value("h_valid"))
    assert alt.value("h_count") == 20000
    assert np.std(h, ddof=1) == pytest.approx(2.0, rel=0.05)
    assert np.mean(h) == pytest.approx(100.0, abs=5 * 2.0 / math.sqrt(20000))
    assert 1.0 - np.mean(valid) == pytest.approx(0.2, abs=5 * math.sqrt(0.16 / 20000))


def test_odometer_speed_noise_and_wheels_still():
    odo = Odometer()
    odo.set("sigma_mps", 0.05)
    odo.set("rate_hz", 10.0)
    odo.initialize(0.0)
    odo.set("v_true_l_mps", [3.0, 4.0, 0.0])
    sp = []
    for k in range(5000):
        odo.do_step(k * 0.1, 0.1)
        sp.append(odo.value("speed_mps"))
        assert not odo.value("wheels_still")
    assert np.mean(sp) == pytest.approx(5.0, abs=5 * 0.05 / math.sqrt(5000))
    assert np.std(sp, ddof=1) == pytest.approx(0.05, rel=0.05)
    odo.set("v_true_l_mps", [0.0, 0.0, 0.0])
    odo.do_step(500.0, 0.1)
    assert odo.value("wheels_still")


def test_a_per_star_almanac_error_is_the_same_star_after_star_and_run_after_run():
    """almanac_error_per_star: each star's place is off by its own fixed error (a function of the seed and
    the HIP number), so a star seen in many frames, or by a restarted camera, is off the same way; the
    error's size is the 1-sigma per axis (RMS of the angle sqrt(2) sigma over many stars)."""
    def camera(seed):
        cam = StarSensor()
        cam.set("almanac_error_sigma_rad", 10 * ARCSEC)
        cam.set("almanac_error_per_star", True)
        cam.set("seed", seed)
        cam.initialize(0.0)
        return cam

    s = np.array([0.6, 0.0, 0.8])
    a, b, c = camera(4), camera(4), camera(5)
    hips = range(1, 2001)
    ea = np.array([a._almanac_error(h, s) for h in hips])
    assert np.array_equal(ea, np.array([a._almanac_error(h, s) for h in hips]))  # the next frame
    assert np.array_equal(ea, np.array([b._almanac_error(h, s) for h in hips]))  # another run, same seed
    ang = np.arccos(np.clip(ea @ s, -1.0, 1.0))
    assert np.sqrt(np.mean(ang ** 2)) / ARCSEC == pytest.approx(10 * np.sqrt(2), rel=0.05)
    assert not np.array_equal(ea[:10], np.array([c._almanac_error(h, s) for h in range(1, 11)]))
