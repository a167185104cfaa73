"""The filter's equations against consistency laws.

* The error-state transition ``expm(F dt)`` equals finite differences of the
  full nonlinear mechanization (two trajectories, the second perturbed along
  each of the 45 error directions in turn).
* The star measurement Jacobian equals finite differences of eq. (9).
* Covariance propagation at 1 s equals propagation at 0.1 s.
* The Joseph-form update keeps P symmetric and positive definite; the gate
  rejects a NaN and a 1-arcminute outlier and counts them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from sains.attitude import quat_conj, quat_mult, quat_to_mat, quat_to_rotvec, rotvec_to_quat
from sains.bodies import get_body
from sains.constants import ARCMIN, ARCSEC
from sains.ekf import (IDX, N_ERR, N_SENS, SainsEkf, difference, error_jacobian, inject, reset_rows,
                       star_prediction)
from sains.geodesy import mat_lm
from sains.gravity import GravityModel
from sains.ins import Mechanization, NavState
from sains.blocks.ekf import default_config
from sains.instruments import IMU_GRADES, TriadErrors, remove_errors


@pytest.fixture(scope="module")
def mars():
    body = get_body("mars")
    return body, GravityModel(body, "gmm3", 5)


def _nominal(rng):
    nav = NavState(math.radians(30.0), math.radians(40.0), 1500.0, np.array([5.0, -3.0, 0.2]),
                   rotvec_to_quat(np.array([0.1, -0.2, 0.7])))
    sens = rng.standard_normal(N_SENS) * 1e-4
    return nav, sens


def _correct(sens, dv, dth, dt):
    """Eqs. (3) and (6) on increments, through the instrument model's own inverse."""
    def triad(b, x, nu):
        return TriadErrors(sens[b], sens[x], sens[nu])

    acc = triad(slice(0, 3), slice(9, 12), slice(18, 24))
    gyr = triad(slice(3, 6), slice(12, 15), slice(24, 30))
    return remove_errors(dv / dt, acc) * dt, remove_errors(dth / dt, gyr) * dt


def _propagate(body, grav, nav, sens, f_meas, omega_meas, t_s, n):
    mech = Mechanization(body, grav)
    d, g = IDX["dfl"].start - 9, IDX["dgu"].start - 9  # the field's omitted part, as the filter applies it
    mech.deflection_rad, mech.dg_up_mps2 = (sens[d], sens[d + 1]), sens[g]
    dt = t_s / n
    for _ in range(n):
        dv, dth = _correct(sens, f_meas * dt, omega_meas * dt, dt)
        nav = mech.step(nav, dv, dth, dt)
    return nav


def _minus(nt, st, ne, se):
    d = np.zeros(N_ERR)
    d[0], d[1], d[2] = nt.lat_rad - ne.lat_rad, nt.lon_rad - ne.lon_rad, nt.h_m - ne.h_m
    d[3:6] = nt.v_l_mps - ne.v_l_mps
    d[6:9] = quat_to_rotvec(quat_mult(nt.q_lc, quat_conj(ne.q_lc)))
    d[9:] = st - se
    return d


def test_transition_matrix_matches_nonlinear_mechanization(mars):
    """Every column of expm(F dt) against a perturbed trajectory, to 1% of the column's change."""
    body, grav = mars
    rng = np.random.default_rng(3)
    nav, sens = _nominal(rng)
    f_meas = np.array([0.3, -0.2, 3.7])
    omega_meas = np.array([1e-3, -2e-3, 5e-3])
    t_s = 0.1
    phi = expm(error_jacobian(body, grav, nav, sens, f_meas, omega_meas) * t_s)
    ref = _propagate(body, grav, nav, sens, f_meas, omega_meas, t_s, 10)
    scale = np.full(N_ERR, 1e-6)
    scale[2], scale[3:6] = 1.0, 1e-3
    scale[9:12], scale[12:15], scale[18:27], scale[27:45] = 1e-4, 1e-7, 1e-4, 1e-5
    scale[IDX["dfl"]], scale[IDX["dgu"]] = 1e-5, 1e-4
    checked = 0
    for k in range(N_ERR):
        d0 = np.zeros(N_ERR)
        d0[k] = scale[k]
        nt0, st0 = inject(nav, sens, d0)
        d = _minus(_propagate(body, grav, nt0, st0, f_meas, omega_meas, t_s, 10), st0, ref, sens)
        change_pred = phi @ d0 - d0
        change_true = d - d0
        size = np.abs(change_pred).max()
        if size < 1e-12 * scale[k] / 1e-6:  # states that do not drive the dynamics (star camera)
            assert np.abs(change_true).max() < 1e-9 * scale[k] / 1e-6 + 1e-15, k
            continue
        checked += 1
        assert np.abs(change_true - change_pred).max() <= 1e-2 * size, (k, change_true, change_pred)
    assert checked >= 30


def test_star_measurement_jacobian_matches_finite_differences(mars):
    rng = np.random.default_rng(5)
    nav, sens = _nominal(rng)
    s_m = np.array([0.3, -0.5, 0.8])
    s_m /= np.linalg.norm(s_m)
    y0, H = star_prediction(nav, sens, s_m)
    for k in list(range(9)) + list(range(15, 18)) + list(range(24, 27)) + list(range(39, 45)) + list(
            range(IDX["rot"].start, IDX["rot"].stop)):
        eps = 1e-7
        d = np.zeros(N_ERR)
        d[k] = eps
        yp, _ = star_prediction(*inject(nav, sens, d), s_m)
        d[k] = -eps
        ym, _ = star_prediction(*inject(nav, sens, d), s_m)
        np.testing.assert_allclose((yp - ym) / (2 * eps), H[:, k], atol=1e-7, err_msg=f"column {k}")
    for k in list(range(9, 15)) + list(range(18, 24)) + list(range(27, 39)) + list(range(45, 48)):
        assert np.all(H[:, k] == 0.0)  # IMU errors and the gravity field do not enter the star measurement


def test_star_model_without_errors_is_the_paper_rotation(mars):
    """Eq. (9) with zero sensor errors is exactly mat_lc^T mat_lm s_m: the error terms add exact zeros
    to the two rotations, whose sums run in the prediction's written order, (a0 b0 + a1 b1) + a2 b2."""
    rng = np.random.default_rng(7)
    nav, _ = _nominal(rng)

    def turn(m, v):  # m @ v, summed in that order
        return [(m[i][0] * v[0] + m[i][1] * v[1]) + m[i][2] * v[2] for i in range(3)]

    for _ in range(20):
        s_m = rng.standard_normal(3)
        s_m /= np.linalg.norm(s_m)
        y, _ = star_prediction(nav, np.zeros(N_ERR - 9), s_m)
        c_cl = quat_to_mat(nav.q_lc).T.tolist()
        assert y.tolist() == turn(c_cl, turn(mat_lm(nav.lat_rad, nav.lon_rad).tolist(), s_m.tolist()))


def _config(**kw):
    """The EKF block's defaults with the LN-100S, model-error states switched on, and ``kw``."""
    models = dict(deflection_sigma_rad=20 * ARCSEC, gravity_disturbance_sigma_mps2=1e-3,
                  pf_rotation_sigma_rad=10 * ARCSEC, odometer_scale_sigma=2e-3,
                  turntable_home_error_sigma_rad=math.radians(0.5))
    return default_config(**{**IMU_GRADES["ln100s"].values(), **models, **kw})


def _stationary_filter(body, grav, cov_dt_s):
    ekf = SainsEkf(body, grav, _config(cov_dt_s=cov_dt_s), lambda t, r, hips: np.tile([0.0, 0.0, 1.0], (len(hips), 1)))
    nav = NavState(0.1, 0.2, 0.0)
    ekf.reset(nav, ekf.initial_covariance(0.1, 0.0))
    return ekf


def test_covariance_at_one_second_equals_tenth_of_a_second(mars):
    """Propagating P every 1 s (the default) matches every 0.1 s to 1e-4 relative over 600 s."""
    body, grav = mars
    from sains.ins import specific_force_l_stationary
    results = []
    for cov_dt in (0.1, 1.0):
        ekf = _stationary_filter(body, grav, cov_dt)
        f_l = specific_force_l_stationary(body, grav.gravitation_l(0.1, 0.2, 0.0), 0.1, 0.0)
        w_l = np.array([0.0, body.omega_radps * math.cos(0.1), body.omega_radps * math.sin(0.1)])
        for k in range(6000):
            ekf.propagate(f_l * 0.1, w_l * 0.1, 0.1)
            if (k + 1) % 20 == 0:  # a zero-velocity update every 2 s keeps the covariance bounded
                ekf.update_zupt()
        ekf.propagate_covariance()
        results.append(np.sqrt(np.diag(ekf.P)))
    np.testing.assert_allclose(results[1], results[0], rtol=1e-4)


def test_joseph_update_keeps_covariance_symmetric_positive(mars):
    body, grav = mars
    ekf = _stationary_filter(body, grav, 1.0)
    for _ in range(50):
        ekf.update_zupt()
        ekf.update_altitude(0.0)
    assert np.array_equal(ekf.P, ekf.P.T)
    assert np.linalg.eigvalsh(ekf.P).min() > 0.0
    assert ekf.healthy()


def _converged_filter(mars):
    """A filter that has seen a few error-free star frames (sigma well below an arcminute)."""
    body, grav = mars
    stars = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 0.995], [0.0, -0.12, 0.99], [-0.08, 0.07, 0.994]])
    stars /= np.linalg.norm(stars, axis=1)[:, None]
    ekf = SainsEkf(body, grav, _config(), lambda t, r, hips: stars[np.asarray(hips) - 1])
    nav = NavState(0.0, 0.0, 0.0)
    ekf.reset(nav, ekf.initial_covariance(0.0, 0.0))
    hips = [1, 2, 3, 4]
    for _ in range(10):
        ekf.update_stars(0.0, hips, [star_prediction(ekf.nav, ekf.sens, s)[0] for s in stars])
    return ekf, stars, hips


def test_gate_rejects_nan_and_one_arcminute_outlier_and_counts(mars):
    ekf, stars, hips = _converged_filter(mars)
    base = dict(ekf.counts)
    y = np.array([star_prediction(ekf.nav, ekf.sens, s)[0] for s in stars])
    y_bad = y.copy()
    y_bad[1, 0] += ARCMIN  # a 1' outlier in star 2
    y_bad[2, 1] = np.nan  # a NaN in star 3
    nav_before = ekf.nav.as_vector()
    acc, rej = ekf.update_stars(0.0, hips, y_bad)
    assert (acc, rej) == (2, 2)
    assert ekf.counts["star_rejected"] - base["star_rejected"] == 2
    assert ekf.counts["star_invalid"] - base["star_invalid"] == 1
    # the two good stars agree with the state: the estimate barely moves
    assert np.abs(ekf.nav.as_vector() - nav_before)[:2].max() < 1e-9
    assert ekf.healthy()
    # and the filter goes on
    acc, rej = ekf.update_stars(0.0, hips, y)
    assert (acc, rej) == (4, 0)


def test_initial_attitude_is_correlated_with_position(mars):
    """The attitude prior is a star fix relative to m: it must not act as a tilt prior."""
    body, grav = mars
    ekf = _stationary_filter(body, grav, 1.0)
    P0 = ekf.initial_covariance(0.1, 0.0)
    # the attitude about east follows the latitude error one for one
    assert P0[6, 0] == pytest.approx(P0[0, 0])
    assert math.sqrt(P0[6, 6]) > 0.9 * math.sqrt(P0[0, 0])
    assert np.linalg.eigvalsh(P0).min() > 0.0



# -- the error state about a moving estimate ---------------------------------------------------------
def _site_62n():
    """A lunar-like high-latitude estimate, where the position-heading coupling (sin lat) is large."""
    return NavState(math.radians(62.6), math.radians(258.8), 100.0, np.array([0.01, 0.02, 0.0]),
                    rotvec_to_quat(np.array([0.1, -0.3, 1.2])))


def test_inject_and_difference_are_exact_inverses_for_kilometre_errors():
    rng = np.random.default_rng(11)
    nav, sens = _site_62n(), rng.standard_normal(N_SENS) * 1e-5
    for scale in (1e-6, 1e-3, 1e-2):  # up to 0.01 rad: 17 km of position and 34' of attitude on the Moon
        d = rng.standard_normal(N_ERR) * scale
        np.testing.assert_allclose(difference(nav, sens, *inject(nav, sens, d)), d, rtol=0, atol=1e-13)


def test_a_position_change_the_stars_cannot_see_keeps_the_planet_fixed_attitude_exactly():
    """A 20 km move with dtheta = -eps(dr) (the direction of the initial transform T): mat_mc and
    every star prediction unchanged to 1e-12 rad, where turning in the old level frame moves them
    by arcseconds (what shifted the lunar ensemble's levelling updates)."""
    nav, sens = _site_62n(), np.zeros(N_SENS)
    ekf = SainsEkf(get_body("moon"), None, _config())
    T = ekf.initial_transform(nav.lat_rad)
    R = get_body("moon").a_m
    rng = np.random.default_rng(2)
    for dn, de in ((20e3, 0.0), (0.0, 20e3), (-14e3, 14e3)):
        z = np.zeros(N_ERR)
        z[0], z[1] = dn / R, de / (R * math.cos(nav.lat_rad))
        d = T @ z  # position error with the attitude relative to m unchanged (to first order)
        moved, _ = inject(nav, sens, d)
        c_mc0 = mat_lm(nav.lat_rad, nav.lon_rad).T @ quat_to_mat(nav.q_lc)
        c_mc1 = mat_lm(moved.lat_rad, moved.lon_rad).T @ quat_to_mat(moved.q_lc)
        assert np.abs(c_mc1 @ c_mc0.T - np.eye(3)).max() < 1e-12
        for _ in range(5):
            s_m = rng.standard_normal(3)
            s_m /= np.linalg.norm(s_m)
            y0, _ = star_prediction(nav, sens, s_m)
            y1, _ = star_prediction(moved, sens, s_m)
            assert np.abs(y1 - y0).max() < 1e-12


def test_reset_jacobian_matches_finite_differences():
    """``J = d dx1/d dx0`` when an update moves the estimate by 30-50 km and 10' of attitude."""
    nav, sens = _site_62n(), np.zeros(N_SENS)
    step = np.zeros(N_ERR)
    step[0], step[1], step[3:6], step[6:9] = 5e-3, -8e-3, 0.01, [3e-3, -2e-3, 4e-3]
    moved, s1 = inject(nav, sens, step)
    rows = reset_rows(nav, moved, step)
    J = np.zeros((N_ERR, 9))
    for k in range(9):
        e = np.zeros(N_ERR)
        e[k] = 1e-7
        J[:, k] = (difference(moved, s1, *inject(nav, sens, step + e))
                   - difference(moved, s1, *inject(nav, sens, step - e))) / 2e-7
    np.testing.assert_allclose(J[6:9], rows, rtol=0, atol=1e-8)
    # the rest is additive (h is 100 m: its central difference carries ~1e-7 of rounding)
    np.testing.assert_allclose(J[:6], np.eye(N_ERR)[:6, :9], rtol=0, atol=1e-6)
    assert np.abs(rows[:, 6:9] - np.eye(3)).max() > 1e-3  # and the terms are not negligible at this size


def test_lunar_start_from_ten_kilometres_keeps_position_and_deflection_apart():
    """At a high lunar latitude (62.6 N, 258.8 E, the site of seed 1312145866811086733), from the
    10 km start, 20 s: the geodetic east sigma stays above the omitted-deflection sigma (a vehicle at
    rest cannot tell a position error from a deflection), the astronomic east sigma falls below it,
    and the errors are inside 3 sigma.  Before the reset Jacobian and the exact retraction the
    levelling update moved the estimate by 10 km with the star-fixed attitude turning by 3" against
    a 0.5" sigma; the geodetic east sigma then fell to 317 m against the 810 m deflection prior and
    the run ended 12 sigma off."""
    from orchestrator.run import run_scenario
    from orchestrator.scenario import load_scenario

    scn = load_scenario("moon_sites_ln100s_div10").with_overrides(seed=1312145866811086733, duration_s=20.0)
    s = run_scenario(scn, None, backend="inprocess", plot=False).summary
    f, R = s["final"], get_body("moon").a_m
    sigma_dfl_m = R * s["filter"]["deflection_sigma_rad"]
    assert f["sigma_east_m"] >= 0.98 * sigma_dfl_m, (f["sigma_east_m"], sigma_dfl_m)
    assert f["sigma_astro_east_m"] < 0.5 * sigma_dfl_m
    for axis in ("north", "east"):
        assert abs(f[f"error_{axis}_m"]) < 3.0 * f[f"sigma_{axis}_m"]
        assert abs(f[f"astro_error_{axis}_m"]) < 3.0 * f[f"sigma_astro_{axis}_m"]


def test_state_round_trip_keeps_the_gravity_gradient_of_a_moving_filter(mars):
    """A filter with motion corrections follows the horizontal gravity gradient between field
    evaluations; a fresh filter restored from its state continues bit for bit (the gradient is
    part of the state: without it the restored filter's gravity was off by the gradient times
    the move, ~1e-8 m/s^2 per metre)."""
    body, grav = mars
    cfg = default_config(motion_corrections=True)

    def filt():
        f = SainsEkf(body, grav, cfg)
        f.reset(NavState(math.radians(10.0), math.radians(20.0), -1000.0, np.array([0.3, 0.4, 0.0])),
                np.eye(N_ERR) * 1e-6)
        return f

    dt, g_up = 0.1, 3.71
    dv, dth = np.array([0.0, 0.0, g_up * dt]), np.zeros(3)
    a = filt()
    for _ in range(30):  # 3 s at 0.5 m/s: inside the 10 m of one evaluation
        a.propagate(dv, dth, dt)
    assert np.any(a.mech._g.grad_ne != 0.0)
    b = filt()
    b.set_state(a.get_state())
    for _ in range(30):
        a.propagate(dv, dth, dt)
        b.propagate(dv, dth, dt)
    np.testing.assert_array_equal(a.nav.as_vector(), b.nav.as_vector())
    np.testing.assert_array_equal(a.P, b.P)


def test_psi_is_the_rotation_of_the_level_frame_per_unit_lat_and_lon():
    """``Psi`` (the closed form that ``sains.ekf._psi_times`` multiplies by) against its definition
    ``vee(d mat_lm^T mat_lm)`` by central differences of ``mat_lm``: a rotation rate per radian, to 1e-9."""
    from sains.ekf import _psi_times

    rng = np.random.default_rng(7)
    for lat, lon in zip(rng.uniform(-1.5, 1.5, 20), rng.uniform(-math.pi, math.pi, 20)):
        c = mat_lm(lat, lon)
        eps = 1e-6
        for j, (dlat, dlon) in enumerate(((eps, 0.0), (0.0, eps))):
            d = (mat_lm(lat + dlat, lon + dlon) - mat_lm(lat - dlat, lon - dlon)).T / (2 * eps)
            a = d @ c
            vee = 0.5 * np.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])
            np.testing.assert_allclose(_psi_times(lon, dlat / eps, dlon / eps), vee, atol=1e-9)


def test_the_small_update_is_the_textbook_update_to_rounding():
    """``small_update`` (every sum written out, the order the compiled kernel follows) against the
    update in matrix form: ``K = P H^T S^-1`` with LAPACK's inverse, the Joseph form with its products,
    for 1-3 rows of selections and dense rows: the gain, the correction and the covariance agree to
    1e-12 of their scale, the NIS to 1e-12 relative, and a gate between two NIS values decides
    as the NIS says."""
    from sains.ekf import CONSIDER, joseph_update, small_update

    rng = np.random.default_rng(3)
    for i in range(300):
        m = 1 + i % 3
        a = rng.standard_normal((N_ERR, N_ERR)) * 10.0 ** rng.uniform(-4, 1, N_ERR)[:, None]
        P = a @ a.T / N_ERR + 1e-9 * np.eye(N_ERR)
        H = np.zeros((m, N_ERR))
        if i % 2:
            H[:, rng.choice(N_ERR, 12, replace=False)] = rng.standard_normal((m, 12))
        else:
            H[np.arange(m), rng.choice(9, m, replace=False)] = 1.0
        R = np.diag(rng.uniform(0.1, 2.0, m)) * float(np.trace(H @ P @ H.T)) / m
        innov = rng.standard_normal(m) * math.sqrt(float(np.trace(R)))
        ok, nis, P1, K, dx = small_update(P, H, R, innov, math.inf)
        S = H @ P @ H.T + R
        K0 = P @ H.T @ np.linalg.inv(S)
        K0[CONSIDER] = 0.0
        nis0 = float(innov @ np.linalg.solve(S, innov))
        P0 = joseph_update(P, K0, H, R, P @ H.T, S)
        assert ok and nis == pytest.approx(nis0, rel=1e-12)
        np.testing.assert_allclose(K, K0, rtol=0, atol=1e-12 * np.abs(K0).max())
        np.testing.assert_allclose(dx, K0 @ innov, rtol=0, atol=1e-12 * np.abs(K0 @ innov).max())
        np.testing.assert_allclose(P1, P0, rtol=0, atol=1e-12 * np.abs(P).max())
        ok_gated, nis_gated, *_ = small_update(P, H, R, innov, 0.5 * nis0)
        assert not ok_gated and nis_gated == nis


def test_the_stacked_star_update_is_the_textbook_update_to_rounding():
    """``star_frame_products``, ``_star_gates`` and ``stacked_update`` (every sum in order, Cholesky and
    substitution: the order the compiled star frame follows) against the matrix form with LAPACK: for
    2-10 stars of dense 3-row blocks with the block-diagonal R of a frame, the products, each star's NIS,
    the gain, the correction and the covariance agree to 1e-12 of their scale; an S
    that is not positive definite is refused."""
    from sains.ekf import CONSIDER, _star_gates, joseph_update, stacked_update, star_frame_products

    rng = np.random.default_rng(4)
    for i in range(200):
        n = 2 + i % 9
        m = 3 * n
        a = rng.standard_normal((N_ERR, N_ERR)) * 10.0 ** rng.uniform(-4, 1, N_ERR)[:, None]
        P = a @ a.T / N_ERR + 1e-9 * np.eye(N_ERR)
        cols = rng.choice(N_ERR, 20, replace=False)
        H = np.zeros((m, N_ERR))
        H[:, cols] = rng.standard_normal((m, 20))
        R = np.zeros((m, m))
        for j in range(n):
            L = rng.standard_normal((3, 3))
            R[3 * j:3 * j + 3, 3 * j:3 * j + 3] = (L @ L.T + np.eye(3)) * float(np.trace(H @ P @ H.T)) / m
        innov = rng.standard_normal(m) * math.sqrt(float(np.trace(R)) / m)
        PHt, S = star_frame_products(P, H, R)
        S0 = H @ P @ H.T + R
        np.testing.assert_allclose(PHt, P @ H.T, rtol=0, atol=1e-12 * np.abs(P @ H.T).max())
        np.testing.assert_allclose(S, S0, rtol=0, atol=1e-12 * np.abs(S0).max())
        nis = _star_gates(S, innov)
        blocks = [slice(3 * j, 3 * j + 3) for j in range(n)]
        nis0 = [float(innov[b] @ np.linalg.solve(S0[b, b], innov[b])) for b in blocks]
        np.testing.assert_allclose(nis, nis0, rtol=1e-12)
        ok, nis_all, P1, K, dx = stacked_update(P, H, R, PHt, S, innov, math.inf)
        assert nis_all == pytest.approx(float(innov @ np.linalg.solve(S0, innov)), rel=1e-12)
        K0 = P @ H.T @ np.linalg.inv(S0)
        K0[CONSIDER] = 0.0
        P0 = joseph_update(P, K0, H, R, P @ H.T, S0)
        assert ok
        np.testing.assert_allclose(K, K0, rtol=0, atol=1e-12 * np.abs(K0).max())
        np.testing.assert_allclose(dx, K0 @ innov, rtol=0, atol=1e-12 * np.abs(K0 @ innov).max())
        np.testing.assert_allclose(P1, P0, rtol=0, atol=1e-12 * np.abs(P).max())
        bad = S.copy()
        bad[m - 1, m - 1] = -abs(bad[m - 1, m - 1])
        assert stacked_update(P, H, R, PHt, bad, innov, math.inf)[0] is False
        assert stacked_update(P, H, R, PHt, S, innov, 0.5 * nis_all)[0] is False  # gated out
