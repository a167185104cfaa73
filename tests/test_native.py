"""The compiled kernels (sains/native) give the bits of the Python reference they transcribe.

The reference is the Python code, run with the kernels switched off (their entry points set to None,
what ``SAINS_NATIVE=0`` does at import); the kernels must be built wherever a C compiler is (the
install compiles them), so that these comparisons compare something.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from sains import native
from sains.attitude import quat_to_mat, rotvec_to_quat
from sains.blocks.ekf import default_config
from sains.bodies import get_body
from sains.ekf import IDX, SainsEkf
from sains.geodesy import geodetic_to_pf, mat_lm
from sains.gravity import GravityModel, _coeff_rows, _sh_scalar, _sh_scalar_py, _tables, load_field
from sains.ins import NavState, specific_force_l_stationary
from sains.instruments import IMU_GRADES

pytestmark = pytest.mark.skipif(os.environ.get("SAINS_NATIVE", "1").strip() == "0",
                                reason="SAINS_NATIVE=0: the compiled kernels are off")


def test_the_kernels_are_built_and_loaded():
    """pip install compiled them (a C compiler is required by the FMU build anyway): a missing or
    stale library would leave every comparison below comparing the Python code with itself."""
    missing = [name for name, *_ in native._SIGNATURES if getattr(native, name) is None]
    assert not missing, (missing, native.describe())
    assert native.describe().startswith("compiled")
    from sains.ekf import _NATIVE_FITS
    assert _NATIVE_FITS  # the compiled update and propagation are written for this error state


def test_the_gravity_kernel_gives_the_python_bits_at_every_low_degree():
    """sains_sh_scalar against _sh_scalar_py: three fields, degrees 0-14, points from 0.6 to 3 radii,
    and the poles (where the longitude terms vanish): every component bit for bit."""
    rng = np.random.default_rng(20261222)
    for key in ("gmm3", "lp165p", "grgm1200l"):
        f = load_field(key)
        for n in range(0, native.SH_MAX_DEGREE + 1):
            rows, tab = _coeff_rows(f.C, f.S, n), _tables(n)
            pts = rng.standard_normal((40, 3))
            pts *= (f.r_ref_m * rng.uniform(0.6, 3.0, 40) / np.linalg.norm(pts, axis=1))[:, None]
            pts = np.vstack([pts, [[0.0, 0.0, 1.2 * f.r_ref_m], [0.0, 0.0, -f.r_ref_m]]])
            for x, y, z in pts.tolist():
                got = _sh_scalar(rows, tab, f.gm_m3ps2, f.r_ref_m, n, x, y, z)
                want = _sh_scalar_py(rows, tab, f.gm_m3ps2, f.r_ref_m, n, x, y, z)
                assert got == want, (key, n, (x, y, z), got, want)


def _filter(body, grav, lat, lon, h, motion_corrections=False, cov_dt_s=0.7):
    cfg = default_config(**IMU_GRADES["mimu"].values(), cov_dt_s=cov_dt_s, motion_corrections=motion_corrections,
                         deflection_sigma_rad=2e-5, gravity_disturbance_sigma_mps2=1e-4)
    ekf = SainsEkf(body, grav, cfg, lambda t, r, hips: np.tile([0.0, 0.0, 1.0], (len(hips), 1)))
    q = rotvec_to_quat(np.array([0.02, -0.01, 0.6]))
    ekf.reset(NavState(lat, lon, h, np.zeros(3), q), ekf.initial_covariance(lat, h))
    sens = ekf.sens.copy()
    d, g = IDX["dfl"].start - 9, IDX["dgu"].start - 9  # a deflection estimate and a gravity disturbance
    sens[d], sens[d + 1], sens[g] = 3e-5, -2e-5, 1e-4  # in the mechanization
    ekf.reset(ekf.nav, ekf.P, sens)
    return ekf


def _at_rest(ekf, body, grav):
    """The case-frame specific force and rate of the filter's initial state held still."""
    lat, lon, h = ekf.nav.lat_rad, ekf.nav.lon_rad, ekf.nav.h_m
    f_l = specific_force_l_stationary(body, grav.gravitation_l(lat, lon, h), lat, h)
    w_l = np.array([0.0, body.omega_radps * math.cos(lat), body.omega_radps * math.sin(lat)])
    c_lc = quat_to_mat(ekf.nav.q_lc)
    return c_lc.T @ f_l, c_lc.T @ w_l


def _step(ekf, rest, rng, k, with_updates):
    """Communication step ``k`` of 10 IMU intervals (one of them half as long): at rest with noise,
    a burst of acceleration in steps 5-7 (the gravity cache's 10 m sphere is left), a turn in step 12
    (the kernel hands it back), and updates every third step."""
    f_c, w_c = rest
    dt = np.full(10, 0.1)
    dt[3] = 0.05
    dv = np.outer(dt, f_c) + rng.standard_normal((10, 3)) * 1e-4
    dth = np.outer(dt, w_c) + rng.standard_normal((10, 3)) * 1e-7
    if 5 <= k < 8:
        dv[:, 1] += 3.0 * dt  # 3 m/s^2 along case y for 3 s: 13 m
    if k == 12:
        dth[4:7, 2] += 0.2 * dt[4:7]  # 0.2 rad/s about case z for three intervals: turning
    ekf.propagate_intervals(dv, dth, dt)
    if with_updates and k % 3 == 2:
        ekf.update_zupt()
        ekf.update_altitude(ekf.nav.h_m + 0.3)


def _state(ekf):
    n = ekf.nav
    return (n.lat_rad, n.lon_rad, n.h_m, n.v_l_mps.tolist(), n.q_lc.tolist(), ekf.t_nav_s, ekf._acc_dt,
            ekf._acc_dv.tolist(), ekf._acc_dth.tolist(), ekf._omega_c.tolist(), ekf.P.tobytes(),
            ekf.sens.tobytes(), dict(ekf.counts))


@pytest.mark.parametrize("site", [(0.3, 1.1, 1500.0), (-1.2, -2.5, -3000.0)])
def test_the_mechanization_kernel_gives_the_python_bits_over_rest_moves_and_turns(site, monkeypatch):
    """Two filters from one state, one with the compiled mechanization and updates and one without,
    through 20 communication steps of rest, acceleration, a turn and updates (ZUPT, altimeter): the
    navigation state, the accumulators, the covariance and the counts are identical at every step's
    end."""
    body = get_body("mars")
    grav = GravityModel(body, "gmm3", 5)
    lat, lon, h = site
    kernel = native.MECHANIZATION
    calls = []

    def counted(*a):
        calls.append(a[6])  # the intervals handed over
        return kernel(*a)

    a = _filter(body, grav, lat, lon, h)
    b = _filter(body, grav, lat, lon, h)
    rest = _at_rest(a, body, grav)
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    keys = set()
    update = native.UPDATE_SMALL
    for k in range(20):
        monkeypatch.setattr(native, "MECHANIZATION", counted)
        monkeypatch.setattr(native, "UPDATE_SMALL", update)
        _step(a, rest, rng_a, k, True)
        monkeypatch.setattr(native, "MECHANIZATION", None)
        monkeypatch.setattr(native, "UPDATE_SMALL", None)  # the updates in Python too
        _step(b, rest, rng_b, k, True)
        assert _state(a) == _state(b), f"step {k}"
        keys.add(a.mech._g.key)
    assert len(calls) >= 20 and sum(calls) >= 100  # the kernel ran (and was handed whole steps)
    assert len(keys) >= 2  # the gravity cache was refreshed on the way (the kernel handed it back)
    assert a.counts["zupt_accepted"] + a.counts["zupt_rejected"] == 6


def test_the_mechanization_kernel_gives_the_python_bits_for_random_single_intervals(monkeypatch):
    """5000 single intervals from random states (latitudes to 86 deg, heights +-5 km, velocities to
    30 m/s, any attitude, a deflection estimate, random instrument estimates to correct the increments
    with): the kernel's state is the Python step's, bit for bit.
    The stationary runs above leave many roundings unseen (a last-bit change of a radius of curvature
    is far below a latitude's last bit); large rates and velocities make them count: a kernel built
    with GCC's builtins (pow(x, 2) taken as x * x, sin and cos fused into sincos) fails here."""
    body = get_body("mars")
    grav = GravityModel(body, "gmm3", 5)
    rng = np.random.default_rng(12)
    a = _filter(body, grav, 0.3, 1.1, 0.0, cov_dt_s=100.0)
    b = _filter(body, grav, 0.3, 1.1, 0.0, cov_dt_s=100.0)
    kernel = native.MECHANIZATION
    for i in range(5000):
        lat, lon, h = rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi), rng.uniform(-5e3, 5e3)
        v = rng.uniform(-30.0, 30.0, 3)
        q = rotvec_to_quat(rng.uniform(-3.0, 3.0, 3))
        dt = np.array([rng.uniform(0.01, 0.2)])
        dv = rng.uniform(-0.5, 0.5, (1, 3))
        dth = rng.uniform(-0.9e-3, 0.9e-3, (1, 3)) * dt[0]  # below the turning rate
        sens = a.sens.copy()
        sens[:30] = rng.uniform(-2e-3, 2e-3, 30)  # biases, scale factors, nonorthogonalities: the corrections
        for ekf, kern in ((a, kernel), (b, None)):
            ekf.sens, ekf._corr = sens.copy(), None
            ekf.nav = NavState(lat, lon, h, v.copy(), q.copy())
            ekf.mech._g.components(lat, lon, h)  # the gravity key here: the interval stays in its sphere
            monkeypatch.setattr(native, "MECHANIZATION", kern)
            ekf.propagate_intervals(dv, dth, dt)
        assert _state(a) == _state(b), f"interval {i}"


def test_the_motion_corrections_keep_the_python_mechanization(monkeypatch):
    """The coning and sculling corrections are not in the kernel: a filter with them never calls it."""
    body = get_body("mars")
    grav = GravityModel(body, "gmm3", 5)

    def refuse(*a):
        raise AssertionError("the kernel was called with the motion corrections on")

    monkeypatch.setattr(native, "MECHANIZATION", refuse)
    ekf = _filter(body, grav, 0.3, 1.1, 0.0, motion_corrections=True)
    rest, rng = _at_rest(ekf, body, grav), np.random.default_rng(3)
    for k in range(3):
        _step(ekf, rest, rng, k, False)
    assert ekf.t_nav_s == pytest.approx(3 * 0.95)


def test_sains_native_0_turns_the_kernels_off_and_the_record_says_so():
    code = ("import sains.native as n; print(all(k is None for k in (n.MECHANIZATION, n.SH_SCALAR, n.UPDATE_SMALL, "
            "n.INJECT_RESET, n.PROPAGATE, n.SENSE_STATIC, n.APPARENT)), n.describe())")
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "SAINS_NATIVE": "0"},
                         capture_output=True, text=True, check=True).stdout.split(" ", 1)
    assert out[0] == "True" and out[1].startswith("off (SAINS_NATIVE=0)")


def _counting(kernel):
    """``kernel`` wrapped to count its calls (so that a comparison is known to have used it), and the count."""
    calls = []

    def counted(*args):
        calls.append(1)
        return kernel(*args)

    return counted, calls


def _random_covariance(rng, n=53):
    """A covariance of the filter's size with the spread of its scales (1e-12 to 1e2) and correlations."""
    a = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-6, 1, n)[:, None]
    return a @ a.T / n + np.diag(10.0 ** rng.uniform(-12, 0, n))


def _random_nav(rng, v_max_mps: float) -> NavState:
    """An estimate anywhere to 86 deg of latitude, heights +-5 km, velocities to ``v_max_mps``, any attitude."""
    return NavState(rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi), rng.uniform(-5e3, 5e3),
                    rng.uniform(-v_max_mps, v_max_mps, 3), rotvec_to_quat(rng.uniform(-3.0, 3.0, 3)))


def _copy_nav(nav: NavState) -> NavState:
    return NavState(nav.lat_rad, nav.lon_rad, nav.h_m, nav.v_l_mps.copy(), nav.q_lc.copy())


def _update_case(rng, kind):
    """(H, R, innovation) of one update: the altimeter's and the ZUPT's selections, and dense rows as
    the odometer's and a star's, of 1-3 rows."""
    n = 53
    if kind == "alt":
        H = np.zeros((1, n))
        H[0, 2] = 1.0
        return H, np.array([[rng.uniform(0.1, 100.0)]]), rng.normal(0.0, 30.0, 1)
    if kind == "zupt":
        H = np.zeros((3, n))
        H[:, 3:6] = np.eye(3)
        return H, rng.uniform(1e-6, 1e-2) * np.eye(3), rng.normal(0.0, 0.05, 3)
    m = int(rng.integers(1, 4))
    H = np.zeros((m, n))
    cols = rng.choice(n, size=int(rng.integers(2, 20)), replace=False)
    H[:, cols] = rng.standard_normal((m, len(cols))) * 10.0 ** rng.uniform(-3, 3, len(cols))
    L = rng.standard_normal((m, m)) * 1e-3
    return H, L @ L.T + 1e-6 * np.eye(m), rng.normal(0.0, 1e-3, m) * 10.0 ** rng.uniform(-1, 3)


def test_the_update_kernel_gives_the_python_bits_for_random_updates(monkeypatch):
    """3000 updates of 1-3 rows (the altimeter's and the ZUPT's selections, dense rows as the odometer's
    and a star's) from random states: latitudes to 86 deg, any longitude and attitude, random instrument
    estimates and covariances, innovations that move the estimate by up to kilometres (the position-
    attitude turn and the reset at their largest), gates that pass and that reject: whether the update
    is taken, its NIS, and the state and covariance after it are the Python reference's, bit for bit."""
    body = get_body("mars")
    grav = GravityModel(body, "gmm3", 5)
    rng = np.random.default_rng(20261222)
    a = _filter(body, grav, 0.3, 1.1, 0.0)
    b = _filter(body, grav, 0.3, 1.1, 0.0)
    kernel, taken = native.UPDATE_SMALL, 0
    for i in range(3000):
        kind = ("alt", "zupt", "dense")[i % 3]
        H, R, innov = _update_case(rng, kind)
        P = _random_covariance(rng)
        nav = _random_nav(rng, 3.0)
        sens = rng.uniform(-1e-3, 1e-3, a.sens.shape)
        gate = float(rng.choice([np.inf, 3.0, 30.0]))
        got = []
        for ekf, kern in ((a, kernel), (b, None)):
            ekf.nav, ekf.sens, ekf.P = _copy_nav(nav), sens.copy(), P.copy()
            monkeypatch.setattr(native, "UPDATE_SMALL", kern)
            ok, nis = ekf._apply(innov, H, R, gate, kind)
            got.append((ok, np.float64(nis).tobytes(), _state(ekf)))
        assert got[0] == got[1], f"update {i} ({kind})"
        taken += got[0][0]
    assert 1000 < taken < 2900  # both outcomes were compared


def test_the_inject_reset_kernel_gives_the_python_bits_for_a_star_frames_correction(monkeypatch):
    """The injection and reset that a star frame's stacked update ends with (any size of correction,
    with and without a position change): the kernel's state and covariance are the Python's."""
    body = get_body("mars")
    grav = GravityModel(body, "gmm3", 5)
    rng = np.random.default_rng(5)
    a = _filter(body, grav, 0.3, 1.1, 0.0)
    b = _filter(body, grav, 0.3, 1.1, 0.0)
    kernel = native.INJECT_RESET
    for i in range(1000):
        P = _random_covariance(rng)
        nav = _random_nav(rng, 3.0)
        dx = rng.standard_normal(53) * 10.0 ** rng.uniform(-9, -2, 53)
        if i % 4 == 0:
            dx[0:2] = 0.0  # no position change: the attitude turn alone
        for ekf, kern in ((a, kernel), (b, None)):
            ekf.nav, ekf.sens, ekf.P = _copy_nav(nav), a.sens * 0.0 + 1e-4, P.copy()
            monkeypatch.setattr(native, "INJECT_RESET", kern)
            ekf._inject_and_reset(dx)
        assert _state(a) == _state(b), f"correction {i}"


@pytest.mark.parametrize("field", [("gmm3", 5), ("gmm3", 14)])
def test_the_propagation_kernel_gives_the_python_bits_for_random_intervals(field, monkeypatch):
    """1000 covariance intervals from random states (latitudes to 86 deg, heights +-5 km, velocities to
    30 m/s, any attitude, random instrument estimates, mean force and rate, covariances and interval
    lengths): the covariance after the compiled propagation is the Python reference's
    (error_jacobian, transition_rows, propagate_blocked), bit for bit."""
    body = get_body("mars")
    grav = GravityModel(body, *field)
    rng = np.random.default_rng(99)
    a = _filter(body, grav, 0.3, 1.1, 0.0)
    b = _filter(body, grav, 0.3, 1.1, 0.0)
    counted, calls = _counting(native.PROPAGATE)

    for i in range(500):
        P = _random_covariance(rng)
        nav = _random_nav(rng, 30.0)
        sens = rng.uniform(-2e-3, 2e-3, a.sens.shape)
        dt = rng.uniform(0.05, 2.0)
        dv, dth = rng.uniform(-5.0, 5.0, 3) * dt, rng.uniform(-1e-3, 1e-3, 3) * dt
        for ekf, kern in ((a, counted), (b, None)):
            ekf.nav, ekf.sens, ekf.P = _copy_nav(nav), sens.copy(), P.copy()
            ekf._acc_dt, ekf._acc_dv, ekf._acc_dth = dt, dv.copy(), dth.copy()
            monkeypatch.setattr(native, "PROPAGATE", kern)
            ekf.propagate_covariance()
        assert a.P.tobytes() == b.P.tobytes(), f"interval {i}"
        assert _state(a) == _state(b)
    assert len(calls) == 500


def test_the_propagation_kernel_forms_the_python_error_dynamics_bit_for_bit():
    """The rows of F that the compiled propagation forms (handed back for this test) against
    dynamics_rows, at 5000 random states with random instrument estimates and mean force and rate:
    identical.  The covariance comparison above cannot see every last bit of F (a last-bit change of
    one entry is often lost in Phi = I + F dt); this one can: a kernel with RM * RM in place of the
    reference's RM ** 2 (glibc's pow) fails it."""
    from sains.ekf import GRADIENT_STEPS, N_DYN, dynamics_rows, gravity_samples

    body = get_body("mars")
    grav = GravityModel(body, "gmm3", 5)
    rng = np.random.default_rng(4)
    a = _filter(body, grav, 0.3, 1.1, 0.0)
    for i in range(5000):
        nav = _random_nav(rng, 30.0)
        sens = rng.uniform(-2e-3, 2e-3, a.sens.shape)
        f, w = rng.uniform(-5.0, 5.0, 3), rng.uniform(-1e-3, 1e-3, 3)
        g = gravity_samples(body, grav, nav)
        want = dynamics_rows(body, nav, sens, f, w, g)
        prm = np.array([body.a_m, body.e2, body.omega_radps, nav.lat_rad, nav.h_m, *nav.v_l_mps.tolist(),
                        *nav.q_lc.tolist(), 1.0, *GRADIENT_STEPS])
        P, got = _random_covariance(rng), np.empty((N_DYN, 53))
        native.PROPAGATE(P.ctypes.data, prm.ctypes.data, sens.ctypes.data, f.ctypes.data, w.ctypes.data,
                         np.array(g).ctypes.data, a._qc_diag.ctypes.data, got.ctypes.data)
        assert got.tobytes() == want.tobytes(), f"state {i}"


@pytest.mark.parametrize("body", ["mars", "moon"])
def test_the_sensing_kernel_gives_the_vehicles_python_bits_at_rest(body, monkeypatch):
    """The simulated vehicle at rest (the truth, not the filter): its step's sub-interval means of the
    specific force and rate with the kernel and with the Python, at random sites, attitudes and times
    (10 sub-intervals in one second of the planet's rate nodes), identical."""
    from sains.blocks.vehicle import Vehicle

    rng = np.random.default_rng(8 if body == "mars" else 9)
    counted, calls = _counting(native.SENSE_STATIC)

    for i in range(40):
        v = Vehicle("vehicle")
        v.set("body", body)
        v.set("lat_rad", float(rng.uniform(-1.5, 1.5)))
        v.set("lon_rad", float(rng.uniform(-np.pi, np.pi)))
        v.set("h_m", float(rng.uniform(-3e3, 3e3)))
        v.set("q_lc", rotvec_to_quat(rng.uniform(-3.0, 3.0, 3)).tolist())
        v.initialize(0.0)
        assert v._static_frames is not None
        for _ in range(20):
            t0 = float(rng.integers(0, 10**6)) + rng.uniform(0.0, 0.05)
            t = t0 + (np.arange(10) + 0.5) * 0.095
            got = []
            for kern in (counted, None):
                monkeypatch.setattr(native, "SENSE_STATIC", kern)
                v._w_nodes = None
                f, w = v._sense_static(t)
                got.append((f.tobytes(), w.tobytes()))
            assert got[0] == got[1], f"site {i}, t {t0}"
    assert len(calls) == 800


@pytest.mark.parametrize("body", ["mars", "moon"])
def test_the_apparent_places_kernel_gives_the_almanacs_python_bits(body, monkeypatch):
    """sains_apparent against apparent_directions_j: the catalogue's stars of every magnitude (Proxima's
    parallax and Barnard's proper motion among them) at random epochs over +-10 years and sites to 20 km
    up, with each correction switched on and off, with and without the deflectors and the turn into the
    planet-fixed frame, and through the almanac's own paths: every component bit for bit."""
    from sains import almanac as A

    alm = A.Almanac(get_body(body), mag_max=6.0)
    rng = np.random.default_rng(20 if body == "mars" else 21)
    special = alm.index_of([70890, 87937])  # Proxima Centauri, Barnard's star
    counted, calls = _counting(native.APPARENT)

    for trial in range(60):
        t = float(rng.uniform(-3e8, 3e8))
        r = geodetic_to_pf(alm.body, rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi), rng.uniform(-5e3, 2e4))
        rows = np.concatenate([special, rng.choice(len(alm.catalogue), size=int(rng.integers(1, 30)), replace=False)])
        st = alm._state(t)
        pos, vel = alm._observer(st, r)
        T = alm._table[rows]
        for pm, plx, ab in ((1, 1, 1), (0, 1, 1), (1, 0, 1), (1, 1, 0), (0, 0, 0)):
            for defl in (st.deflectors, None):
                for mat in (st.mat_mj, None):
                    kw = {"proper_motion": bool(pm), "parallax": bool(plx), "aberration": bool(ab), "mat": mat}
                    args = (T[:, :3], T[:, 3], T[:, 4:], t - alm.epoch_tdb_s, pos, vel, defl)
                    monkeypatch.setattr(native, "APPARENT", counted)
                    got = A.apparent_directions(*args, **kw)
                    monkeypatch.setattr(native, "APPARENT", None)
                    want = A.apparent_directions(*args, **kw)
                    assert got.tobytes() == want.tobytes(), (trial, pm, plx, ab, defl is None, mat is None)
        for kern in (counted, None):
            monkeypatch.setattr(native, "APPARENT", kern)
            out = (alm.star_directions_pf(t, r, index=rows), alm.star_directions_j(t, r, index=rows))
            if kern is not None:
                got = out
        assert all(a.tobytes() == b.tobytes() for a, b in zip(got, out)), trial
    assert len(calls) == 60 * 20 + 60 * 2


def test_more_deflectors_than_the_kernel_takes_go_to_the_python(monkeypatch):
    """An almanac asked for more deflectors than apparent.c's MAX_DEFLECTORS (the same body named
    nine times) gets the Python reference's places, not an error nor a read past the kernel's arrays."""
    from sains import almanac as A

    many = ("sun",) * (native.APPARENT_MAX_DEFLECTORS + 1)
    alm = A.Almanac(get_body("mars"), mag_max=6.0, deflectors=many)
    rows = np.arange(40)
    r = geodetic_to_pf(alm.body, 0.3, 1.0, 0.0)
    got = alm.star_directions_pf(1e8, r, index=rows)
    monkeypatch.setattr(native, "APPARENT", None)
    assert got.tobytes() == alm.star_directions_pf(1e8, r, index=rows).tobytes()


def _star_frame_case(rng, ekf, n):
    """A frame of ``n`` stars at the filter's estimate: random directions about the zenith and their
    measurements, the prediction (star_predictions) plus innovations of a few arcseconds, some stars off
    by arcminutes (which the gate rejects)."""
    from sains.ekf import star_predictions

    s_m = rng.standard_normal((n, 3)) * 0.15 + mat_lm(ekf.nav.lat_rad, ekf.nav.lon_rad)[2]  # about the zenith
    s_m /= np.linalg.norm(s_m, axis=1)[:, None]
    y, _ = star_predictions(ekf.nav, ekf.sens, s_m)
    r = rng.standard_normal((n, 3)) * 1e-5 * 10.0 ** rng.uniform(-1, 0.5)
    r[rng.random(n) < 0.2] *= 30.0
    return s_m, y + r


def test_the_star_frame_kernel_gives_the_python_bits_for_random_frames(monkeypatch):
    """600 star frames of 1-10 stars from random states and covariances (the filter's initial one
    grown and correlated), random noise variances, a turning camera's smear in a third of them: the
    innovations, H and R (star_frame_setup), each star's gate at the prior (some rejected), the stacked
    update of those that pass (one star alone goes to the small update), and the state and covariance
    after it, with the kernels and in pure Python (every kernel off), bit for bit; frames whose S is not
    positive definite (a negative noise) apply nothing either way."""
    import dataclasses

    body = get_body("mars")
    grav = GravityModel(body, "gmm3", 5)
    rng = np.random.default_rng(20261223)
    a = _filter(body, grav, 0.3, 1.1, 0.0)
    b = _filter(body, grav, 0.3, 1.1, 0.0)
    P0 = a.P.copy()
    kernels = {k: getattr(native, k) for k in ("UPDATE_STARS", "UPDATE_SMALL", "INJECT_RESET", "STAR_FRAME_SETUP")}
    cfg0 = a.cfg
    outcomes = {"stacked": 0, "single": 0, "none": 0}
    for i in range(600):
        nav = _random_nav(rng, 0.0)
        sens = rng.uniform(-1e-4, 1e-4, a.sens.shape)
        a.nav, a.sens = nav, sens
        n = int(rng.integers(1, 11))
        s_m, s_meas = _star_frame_case(rng, a, n)
        r_star = -1.0 if i % 50 == 7 else rng.uniform(1e-12, 1e-10)  # -1: S not positive definite
        r_alm = rng.uniform(0.0, 4e-11)
        cfg = dataclasses.replace(cfg0, star_exposure_s=0.5 if i % 3 == 0 else 0.0)
        omega_c = rng.uniform(-0.05, 0.05, 3)
        G = rng.standard_normal((53, 53)) * 1e-3
        P = P0 * rng.uniform(0.5, 4.0) + G @ G.T * 1e-6
        got = []
        for ekf, on in ((a, True), (b, False)):
            for k, f in kernels.items():
                monkeypatch.setattr(native, k, f if on else None)
            ekf.nav, ekf.sens, ekf.P = _copy_nav(nav), sens.copy(), P.copy()
            ekf._r_star, ekf._r_almanac, ekf.cfg, ekf._omega_c = r_star, r_alm, cfg, omega_c.copy()
            r, H, R, ok, nis = ekf._star_frame(s_m, s_meas)
            got.append((r.tobytes(), H.tobytes(), R.tobytes(), ok.tolist(), nis.tobytes(), _state(ekf)))
        assert got[0] == got[1], f"frame {i} ({n} stars)"
        n_ok = sum(got[0][3])
        outcomes["stacked" if n_ok >= 2 else "single" if n_ok == 1 else "none"] += 1
    assert min(outcomes.values()) >= 10, outcomes  # every path was compared


def test_the_star_prediction_kernel_gives_the_python_bits(monkeypatch):
    """star_predictions_fast against star_predictions: 2000 frames of 1-10 directions (any direction,
    not only unit ones) from random estimates anywhere, with random camera errors and frame rotations
    (zero in a quarter of them: the rotation is then skipped, as in the Python): y and H bit for bit."""
    from sains.ekf import star_predictions, star_predictions_fast

    rng = np.random.default_rng(20261224)
    counted, calls = _counting(native.STAR_PREDICTIONS)

    monkeypatch.setattr(native, "STAR_PREDICTIONS", counted)
    for i in range(2000):
        nav = _random_nav(rng, 3.0)
        sens = rng.uniform(-1e-3, 1e-3, 44) * 10.0 ** rng.uniform(-3, 0, 44)
        if i % 4 == 0:
            sens[IDX["rot"].start - 9:IDX["rot"].stop - 9] = 0.0
        s_m = rng.standard_normal((int(rng.integers(1, 11)), 3))
        got = star_predictions_fast(nav, sens, s_m)
        want = star_predictions(nav, sens, s_m)
        assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes(), i
    assert len(calls) == 2000


@pytest.mark.parametrize("grade", ["mimu", "ln100s"])
def test_the_imu_kernel_gives_the_imus_python_bits(grade, monkeypatch):
    """The simulated IMU (the truth, not the filter) stepped with the compiled increments and with the
    Python: sample rates that fill the sub-intervals evenly, unevenly and not at all (3 Hz over 0.1 s
    sub-intervals), 0-10 sub-intervals (0: the arrays not connected), steps on and off the grid, the
    noise on and off, random forces and rates: every output, the truth outputs and the generator's
    state after each step are the same."""
    from sains.blocks.imu import Imu
    from sains.blocks.perfect_imu import PerfectImu

    rng = np.random.default_rng(30 if grade == "mimu" else 31)
    counted, calls = _counting(native.IMU_INCREMENTS)

    for case in range(24):
        rate = float(rng.choice([100.0, 64.0, 200.0, 3.0, 1000.0]))
        params = {**IMU_GRADES[grade].values(), "sample_rate_hz": rate, "seed": int(rng.integers(1 << 30)),
                  "noise_enabled": bool(case % 5 != 4)}
        blocks = []
        for kern in (counted, None):
            b = (PerfectImu if case % 7 == 6 else Imu)("imu")
            for name, value in params.items():
                b.set(name, value)
            b.initialize(0.0 if case % 3 else 0.0371)
            blocks.append((b, kern))
        t = blocks[0][0].time_s
        for step in range(30):
            dt_s = float(rng.choice([1.0, 0.1, 0.37, 2.0]))
            n_sub = int(rng.integers(0, 11))
            f = rng.standard_normal((10, 3)) * 4.0
            w = rng.standard_normal((10, 3)) * 1e-3
            got = []
            for b, kern in blocks:
                monkeypatch.setattr(native, "IMU_INCREMENTS", kern)
                b.set("sub_count", n_sub)
                b.set("f_sub_ic_c_mps2", f)
                b.set("omega_sub_ic_c_radps", w)
                b.set("f_ic_c_mps2", f[0])
                b.set("omega_ic_c_radps", w[0])
                b.do_step(t, dt_s)
                got.append((b.r.tobytes(), b.i.tobytes(), b.samples_done, str(b.rng.bit_generator.state)))
            assert got[0] == got[1], (case, step, rate, n_sub)
            t += dt_s
    assert len(calls) == 24 * 30


@pytest.mark.parametrize("key", ["gmm3", "lp165p", "grgm1200l"])
def test_the_gravity_samples_kernel_gives_the_filters_python_bits(key, monkeypatch):
    """sains_gravity_samples against gravity_samples in Python: the filter's seven gravity samples of a
    covariance interval (the gradient's points and the point itself, gravitation plus centrifugal) for
    the three fields at degrees 0-14 (the lunar ones with their PA -> ME rotation), at random estimates
    to 86 deg of latitude and heights -5 to +20 km: the 21 numbers bit for bit."""
    from sains.ekf import gravity_samples

    body = get_body("moon" if key != "gmm3" else "mars")
    rng = np.random.default_rng({"gmm3": 40, "lp165p": 41, "grgm1200l": 42}[key])
    counted, calls = _counting(native.GRAVITY_SAMPLES)

    for degree in range(native.SH_MAX_DEGREE + 1):
        grav = GravityModel(body, key, degree)
        for _ in range(20):
            nav = NavState(rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi), rng.uniform(-5e3, 2e4))
            monkeypatch.setattr(native, "GRAVITY_SAMPLES", counted)
            got = gravity_samples(body, grav, nav)
            monkeypatch.setattr(native, "GRAVITY_SAMPLES", None)
            want = gravity_samples(body, grav, nav)
            assert got == want, (degree, nav)
    assert len(calls) == 20 * (native.SH_MAX_DEGREE + 1)


def test_the_ephemeris_kernel_gives_the_python_bits_over_the_span(monkeypatch):
    """sains_ephemeris against Ephemeris.states in Python: the almanac's bodies (the Sun twice, as the
    deflectors name it, and chains of two segments) at random instants over DE421's span, its first and
    last instants and record boundaries, every component of position and velocity bit for bit; a time
    outside the span is refused the same way with the kernel."""
    from sains.ephemeris import load_ephemeris
    from sains.errors import SainsInputError

    eph = load_ephemeris()
    targets = ("mars", "sun", "sun", "jupiter barycenter", "saturn barycenter", "moon", "earth")
    rng = np.random.default_rng(63)
    seg = eph._segments[(0, 10)]
    bounds = seg.init_s + seg.intlen_s * rng.integers(1, seg.n_records, 20)
    times = np.concatenate([rng.uniform(eph.start_tdb_s, eph.end_tdb_s, 200), bounds, bounds - 1e-3,
                            [eph.start_tdb_s, eph.end_tdb_s, 0.0]])
    counted, calls = _counting(native.EPHEMERIS)
    for t in times.tolist():
        got = []
        for kern in (counted, None):
            monkeypatch.setattr(native, "EPHEMERIS", kern)
            eph._last = None
            got.append(eph.states(targets, t))
        (p1, v1), (p0, v0) = got
        assert p1.tobytes() == p0.tobytes() and v1.tobytes() == v0.tobytes(), t
    assert len(calls) == len(times)
    monkeypatch.setattr(native, "EPHEMERIS", counted)
    with pytest.raises(SainsInputError, match="outside the span"):
        eph.states(targets, eph.end_tdb_s + 1.0)


def test_the_ephemeris_reads_the_kernels_records_in_place_and_copies_another_byte_order():
    """The segments' coefficients are jplephem's map of the kernel, read in place with the record stride
    (3 n_coef + 2: a record's midpoint and radius first), not a copy; a kernel of the other byte order is
    copied to native contiguous doubles of the same values."""
    from sains.ephemeris import _records, load_ephemeris

    eph = load_ephemeris()
    for seg in eph._kernel.segments:
        _, _, coef = seg.load_array()
        g = eph._segments[(seg.center, seg.target)]
        assert np.shares_memory(g.coef_km, coef)
        stride = eph._seg_table[eph._seg_index[(seg.center, seg.target)], 4]
        assert stride * 8 == g.coef_km.strides[0]
        if g.n_records > 1:  # (a segment of one record has any stride: its record 0 is all that is read)
            assert stride == 3 * g.coef_km.shape[2] + 2
    other = coef.astype(coef.dtype.newbyteorder())
    copied = _records(other)
    assert copied.dtype.isnative and copied.flags.c_contiguous and not np.shares_memory(copied, other)
    assert np.array_equal(copied, np.transpose(coef, (1, 0, 2)))


@pytest.mark.parametrize("mode", ["white", "per_star", "none"])
def test_the_camera_kernel_gives_the_star_cameras_python_bits(mode, monkeypatch):
    """sains_star_measure against StarSensor._measurements in Python: random frames of 1 to 10 stars over
    the whole sky (rows with |s_x| >= 0.9 among them, the other tangent basis), random attitudes,
    smears on some stars, the almanac error white, per star or off: every component bit for bit."""
    from sains.blocks.star_sensor import StarSensor

    cam = StarSensor()
    cam.set("almanac_error_sigma_rad", 0.0 if mode == "none" else 5e-6)
    cam.set("almanac_error_per_star", mode == "per_star")
    cam.initialize(0.0)
    rng = np.random.default_rng(64)
    counted, calls = _counting(native.STAR_MEASURE)
    sig, per_star = cam.param("almanac_error_sigma_rad"), cam.param("almanac_error_per_star")
    for trial in range(100):
        n = int(rng.integers(1, 11))
        s = rng.standard_normal((n, 3))
        s[0] = [0.95, 0.1, -0.2] if trial % 2 else s[0]
        s /= np.linalg.norm(s, axis=1)[:, None]
        c_cm = quat_to_mat(rotvec_to_quat(rng.uniform(-3, 3, 3)))
        smear = np.where(rng.random(n) < 0.5, rng.uniform(0, 1e-10, n), 0.0)
        hips = rng.integers(1, 100000, n)
        alm = sig != 0.0 and not per_star
        z = rng.standard_normal((n, 5 if alm else 3))
        args = (hips, s, c_cm, smear, sig, per_star, z[:, :2] if alm else None, z[:, 2:] if alm else z)
        monkeypatch.setattr(native, "STAR_MEASURE", counted)
        got = cam._measurements(*args)
        monkeypatch.setattr(native, "STAR_MEASURE", None)
        want = cam._measurements(*args)
        assert got.tobytes() == want.tobytes(), trial
    assert len(calls) == 100


def test_the_outputs_kernel_writes_the_filter_blocks_python_outputs(monkeypatch):
    """sains_filter_outputs against SainsEkfBlock._write in Python, on the block of a short run given random
    covariances and estimates (a negative variance, a NaN, an infinite estimate among them): every output
    of the block's stores, and its health code, bit for bit."""
    from orchestrator.run import make_adapters, run_scenario
    from orchestrator.scenario import load_scenario

    cap = {}

    def factory(system):
        cap.update(make_adapters(system, "inprocess"))
        return cap

    run_scenario(load_scenario("mars_mimu").with_overrides(duration_s=20.0), None, write=False, plot=False,
                 adapters_factory=factory)
    blk = cap["ekf"].block
    f = blk.filter
    rng = np.random.default_rng(65)
    counted, calls = _counting(native.FILTER_OUTPUTS)
    for trial in range(60):
        P = _random_covariance(rng)
        nav = _random_nav(rng, 2.0)
        sens = rng.standard_normal(f.sens.shape) * 1e-4
        if trial % 10 == 3:
            P[7, 7] = -1e-9
        if trial % 10 == 5:
            P[4, 11] = math.nan
        if trial % 10 == 7:
            sens[2] = math.inf
        stores = []
        for kern in (counted, None):
            monkeypatch.setattr(native, "FILTER_OUTPUTS", kern)
            f.P, f.nav, f.sens = P.copy(), _copy_nav(nav), sens.copy()
            f.p_version += 1
            blk._write()
            stores.append((blk.r.tobytes(), blk.i.tobytes()))
        assert stores[0] == stores[1], trial
    assert len(calls) == 60


def test_the_avx2_build_gives_the_baseline_builds_bits(tmp_path):
    """Where the CPU has AVX2 the loader takes _kernels_avx2 (the same sources with -mavx2, no fused
    multiply-adds): a whole run, its timeseries byte for byte that of the baseline library
    (SAINS_NATIVE=baseline), and each run's record names the library it used."""
    import json

    libs = sorted(p.name for p in (native._HERE).glob("_kernels*.so"))
    if not any(n.startswith("_kernels_avx2") for n in libs) or "avx2" not in native.describe():
        pytest.skip(f"no AVX2 library in use here ({native.describe()}; built: {libs})")
    out = {}
    for choice in ("1", "baseline"):
        d = tmp_path / choice
        subprocess.run([sys.executable, "-m", "orchestrator.cli", "mars_mimu", "--duration-s", "120", "--backend",
                        "inprocess", "--no-plot", "--out", str(d)], env={**os.environ, "SAINS_NATIVE": choice},
                       capture_output=True, text=True, check=True, cwd=tmp_path)
        out[choice] = ((d / "timeseries.csv").read_bytes(), json.dumps(json.loads((d / "summary.json").read_text())))
    assert out["1"][0] == out["baseline"][0]
    assert "_kernels_avx2" in out["1"][1] and "_kernels_avx2" not in out["baseline"][1]


def test_the_baseline_and_avx2_builds_compile_the_same_sources():
    """pyproject.toml declares the kernels twice (TOML has no shared lists): the AVX2 build must compile the
    baseline's sources, headers and flags, with -mavx2 added and nothing else, or the two would differ."""
    import tomllib
    from pathlib import Path

    ext = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["tool"]["setuptools"][
        "ext-modules"]
    by_name = {e["name"]: e for e in ext}
    base, wide = by_name["sains.native._kernels"], by_name["sains.native._kernels_avx2"]
    assert wide["sources"] == base["sources"] and wide["depends"] == base["depends"]
    assert wide["libraries"] == base["libraries"] and wide["optional"] and base["optional"]
    assert wide["extra-compile-args"] == [*base["extra-compile-args"], "-mavx2"]
    on_disk = sorted(str(p.relative_to(Path(__file__).resolve().parents[1]))
                     for p in (Path(__file__).resolve().parents[1] / "sains" / "native").glob("*.c"))
    assert sorted(base["sources"]) == on_disk  # every C file is built
