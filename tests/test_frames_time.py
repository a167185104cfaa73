"""Time scales, IAU rotations and ellipsoid geometry against their authorities.

* UTC -> TDB and back against SPICE ``str2et``/``et2utc`` with naif0012.tls.
* J2000 -> IAU_MARS / IAU_MOON against SPICE ``pxform`` with pck00008.tpc
  (IAU 2000, the paper's model), pck00010.tpc (IAU 2009) and pck00011.tpc
  (IAU 2015, Mars with nutation terms) at 25 epochs over 1990-2050.
* The paper's equations (13), (14), (15), (18), (19) against closed forms.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import shared_or_packaged
from sains.bodies import get_body
from sains.constants import ARCSEC
from sains.errors import SainsInputError
from sains.geodesy import (cross3, cross_rows, geodetic_to_pf, mat_lm, omega_im_l, omega_ml_l, pf_to_geodetic,
                           position_rate, r_l, radii_of_curvature)
from sains.timescales import load_leap_seconds, tdb_s_to_utc, utc_to_tdb_s

UTC_CASES = [
    "1990-01-01T00:00:00", "1997-06-30T23:59:60.5", "2000-01-01T12:00:00", "2005-12-31T23:59:59.999",
    "2016-12-31T23:59:60", "2017-01-01T00:00:00", "2030-01-01T00:00:00", "2050-06-15T07:08:09.25",
]
ET_EPOCHS = np.linspace(-315_576_000.0, 1_577_880_000.0, 25)  # 1990-01-01 to 2050-01-01, TDB s


def _rotation_angle_rad(a: np.ndarray, b: np.ndarray) -> float:
    """Angle of the rotation a @ b.T (exact for small angles)."""
    d = a @ b.T
    return float(np.linalg.norm([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]]) / 2.0)


@pytest.fixture(scope="module")
def lsk_path():
    return shared_or_packaged("naif0012.tls")


def test_utc_to_tdb_matches_spice(spice, lsk_path):
    spice.kclear()
    spice.furnsh(str(lsk_path))
    lsk = load_leap_seconds(lsk_path)
    for utc in UTC_CASES:
        ours = utc_to_tdb_s(utc, lsk)
        assert abs(ours - spice.str2et(utc)) < 1e-6, utc
        assert tdb_s_to_utc(ours, lsk) == spice.et2utc(ours, "ISOC", 3), utc
    spice.kclear()


def test_leap_second_count_is_37_after_2017(lsk_path):
    lsk = load_leap_seconds(lsk_path)
    a = utc_to_tdb_s("2016-12-31T23:59:59", lsk)
    b = utc_to_tdb_s("2017-01-01T00:00:00", lsk)
    assert b - a == pytest.approx(2.0, abs=1e-6)  # 23:59:60 was inserted
    assert lsk.delta_at_s((2020 - 2000) * 366) == 37.0


@pytest.mark.parametrize("pck", ["pck00008.tpc", "pck00010.tpc", "pck00011.tpc"])
@pytest.mark.parametrize("body_name, frame", [("mars", "IAU_MARS"), ("moon", "IAU_MOON")])
def test_rotation_matches_spice_pxform(spice, pck, body_name, frame):
    spice.kclear()
    spice.furnsh(str(shared_or_packaged("naif0012.tls")))
    spice.furnsh(str(shared_or_packaged(pck)))
    body = get_body(body_name, shared_or_packaged(pck))
    worst = 0.0
    for et in ET_EPOCHS:
        ours = body.rotation.mat_mj(et)
        ref = np.array(spice.pxform("J2000", frame, et))
        worst = max(worst, _rotation_angle_rad(ours, ref), float(np.abs(ours - ref).max()))
    spice.kclear()
    assert worst <= 1e-9, f"{body_name} {pck}: {worst:.3e} rad"


@pytest.mark.parametrize("body_name, frame", [("mars", "IAU_MARS"), ("moon", "IAU_MOON")])
def test_angular_velocity_matches_spice_sxform(spice, body_name, frame):
    """omega of m relative to j from the analytic angle rates, against SPICE's state transform."""
    spice.kclear()
    spice.furnsh(str(shared_or_packaged("pck00008.tpc")))
    body = get_body(body_name)
    for et in ET_EPOCHS[::5]:
        mat, omega_m = body.rotation.mat_mj_and_omega(et)
        xf = np.array(spice.sxform("J2000", frame, et))
        dmat = xf[3:, :3]  # d(mat_mj)/dt = -skew(omega_m) mat_mj
        w = -dmat @ mat.T
        omega_ref = np.array([w[2, 1], w[0, 2], w[1, 0]])
        assert np.linalg.norm(omega_m - omega_ref) < 1e-15 + 1e-9 * np.linalg.norm(omega_ref)
    spice.kclear()


def test_moon_nutation_terms_are_about_ten_arcmin():
    """The 13 E-terms of the IAU 2000 lunar model move the pole and W by ~10'."""
    moon = get_body("moon")
    rot = moon.rotation
    assert len(rot.angles_deg) == 13
    from dataclasses import replace
    mean = replace(rot, nut_ra_deg=(), nut_dec_deg=(), nut_pm_deg=())
    angles = [_rotation_angle_rad(rot.mat_mj(t), mean.mat_mj(t)) for t in ET_EPOCHS]
    assert 5 * 60 * ARCSEC < max(angles) < 4 * 3600 * ARCSEC


def test_mars_models_differ_by_tens_to_hundreds_of_metres():
    """IAU 2000 (pck00008) against IAU 2015 (pck00011) for Mars.

    The printed W0 differs by 0.58 deg (34 km of arc at the equator) and the
    printed pole by 1.5 deg in declination, but pck00011's slow nutation term
    (period ~7e4 years) nearly cancels both: the planet-fixed point moves in
    inertial space by only 10-300 m over 1990-2050 (SPICE gives the same, as
    the pxform test above shows for each model).  Every result therefore names
    the model it used, but the model choice is a ~0.1 km effect, not 14 km.
    """
    b8 = get_body("mars", "pck00008.tpc")
    b11 = get_body("mars", "pck00011.tpc")
    assert b8.rotation.pm_deg[0] - b11.rotation.pm_deg[0] == pytest.approx(0.580137, abs=1e-6)
    shifts = []
    for lat in (0.0, 0.8, np.pi / 2):
        r = geodetic_to_pf(b8, lat, 0.0, 0.0)
        shifts += [np.linalg.norm(b8.rotation.mat_mj(t).T @ r - b11.rotation.mat_mj(t).T @ r) for t in ET_EPOCHS]
    assert 1.0 < min(shifts) and max(shifts) < 300.0
    assert b8.model != b11.model and "2000" in b8.model and "2015" in b11.model


def test_radii_of_curvature_closed_form():
    mars = get_body("mars")
    a, b = mars.a_m, mars.b_m
    r_m, r_p = radii_of_curvature(mars, 0.0)
    assert r_p == pytest.approx(a, rel=1e-15)
    assert r_m == pytest.approx(b * b / a, rel=1e-14)
    r_m, r_p = radii_of_curvature(mars, np.pi / 2)
    assert r_m == pytest.approx(a * a / b, rel=1e-14)
    assert r_p == pytest.approx(a * a / b, rel=1e-14)
    assert mars.e2 == pytest.approx((a * a - b * b) / (a * a), rel=1e-15)


def test_radii_of_curvature_against_numerical_geometry():
    """R_m is the meridian arc per radian of latitude; R_p cos(phi) is the parallel's radius."""
    mars = get_body("mars")
    lat, dlat = np.radians(37.0), 1e-6
    p0 = geodetic_to_pf(mars, lat - dlat, 0.0, 0.0)
    p1 = geodetic_to_pf(mars, lat + dlat, 0.0, 0.0)
    r_m, r_p = radii_of_curvature(mars, lat)
    assert np.linalg.norm(p1 - p0) / (2 * dlat) == pytest.approx(r_m, rel=1e-8)
    assert np.hypot(*geodetic_to_pf(mars, lat, 0.0, 0.0)[:2]) == pytest.approx(r_p * np.cos(lat), rel=1e-14)


def test_position_rate_eq13_by_finite_motion():
    """Moving with ENU velocity v for dt changes (lat, lon, h) by eq. (13) * dt."""
    mars = get_body("mars")
    lat, lon, h = np.radians(-23.0), np.radians(140.0), 1200.0
    v = np.array([3.0, -4.0, 0.5])
    dt = 1e-2
    r0 = geodetic_to_pf(mars, lat, lon, h)
    r1 = r0 + mat_lm(lat, lon).T @ v * dt
    lat1, lon1, h1 = pf_to_geodetic(mars, r1)
    rate = position_rate(mars, lat, h, v)
    np.testing.assert_allclose([(lat1 - lat) / dt, (lon1 - lon) / dt, (h1 - h) / dt], rate, rtol=1e-6)


def test_r_l_eq19_is_the_position_in_enu():
    mars = get_body("mars")
    for lat_deg, h in [(0.0, 0.0), (30.0, 500.0), (-75.0, -3000.0)]:
        lat = np.radians(lat_deg)
        r = geodetic_to_pf(mars, lat, 0.7, h)
        np.testing.assert_allclose(r_l(mars, lat, h), mat_lm(lat, 0.7) @ r, atol=1e-6)


def test_transport_rate_eq18_rotates_the_frame():
    """The ENU frame's rate relative to m from the finite change of mat_lm along the motion."""
    mars = get_body("mars")
    lat, lon, h = np.radians(12.0), np.radians(-60.0), 100.0
    v = np.array([20.0, 15.0, 0.0])
    dt = 1e-3
    d = position_rate(mars, lat, h, v) * dt
    c0, c1 = mat_lm(lat, lon), mat_lm(lat + d[0], lon + d[1])
    w = (c1 @ c0.T - np.eye(3)) / dt  # = -skew(omega_ml_l)
    np.testing.assert_allclose([-w[2, 1], -w[0, 2], -w[1, 0]], omega_ml_l(mars, lat, h, v), rtol=1e-5, atol=1e-12)
    om = omega_im_l(mars, lat)
    assert np.linalg.norm(om) == pytest.approx(mars.omega_radps)
    np.testing.assert_allclose(mat_lm(lat, lon).T @ om, [0, 0, mars.omega_radps], atol=1e-18)


def test_geodetic_round_trip():
    mars = get_body("mars")
    for lat_deg in (-89.999, -45.0, 0.0, 33.3, 89.999):
        for h in (-8000.0, 0.0, 21000.0):
            r = geodetic_to_pf(mars, np.radians(lat_deg), np.radians(77.0), h)
            lat, lon, hh = pf_to_geodetic(mars, r)
            assert abs(lat - np.radians(lat_deg)) < 1e-12
            assert abs(lon - np.radians(77.0)) < 1e-12
            assert abs(hh - h) < 1e-6


def test_the_fast_cross_products_give_np_cross_bit_for_bit():
    """cross3 and cross_rows replace np.cross in hot paths on the promise of the same bits (the
    results of the runs are compared byte for byte across such changes): every shape they take."""
    rng = np.random.default_rng(7)
    rows_a, rows_b = rng.normal(size=(9, 3)) * 1e3, rng.normal(size=(9, 3)) * 1e-3
    one_a, one_b = rng.normal(size=3), rng.normal(size=3) * 7e6
    for a, b in ((rows_a, rows_b), (rows_a, one_b), (one_a, rows_b), (one_a, one_b)):
        got, want = cross_rows(a, b), np.cross(a, b)
        assert got.shape == want.shape
        assert got.tobytes() == want.tobytes()
    assert cross3(one_a, one_b).tobytes() == np.cross(one_a, one_b).tobytes()
    assert cross3(one_a.tolist(), tuple(one_b)).tobytes() == np.cross(one_a, one_b).tobytes()


@pytest.mark.parametrize("bad", ["2030-13-01T00:00:00", "yesterday", "2030-01-01T25:00:00", "", "2030-02-30"])
def test_bad_utc_is_one_clear_line(bad):
    with pytest.raises(SainsInputError) as exc:
        utc_to_tdb_s(bad)
    assert str(exc.value).startswith("utc=") and "\n" not in str(exc.value)


def test_unknown_body_and_bad_kernels(tmp_path):
    with pytest.raises(SainsInputError, match="^body='venus': allowed values are mars, moon$"):
        get_body("venus")
    with pytest.raises(SainsInputError, match="kernel file=.*does not exist"):
        get_body("mars", tmp_path / "nope.tpc")
    for name, text, match in (
            ("bad.tpc", "\\begindata\nBODY499_POLE_RA = ( 317.68 -0.1061 \n", "kernel file=.*malformed"),
            ("empty.tpc", "just words\n", "not a NAIF text kernel"),
            ("partial.tpc", "\\begindata\nBODY499_RADII = ( 3396.19 3396.19 3376.20 )\n\\begintext\n",
             "does not define BODY499_POLE_RA")):
        (tmp_path / name).write_text(text)
        with pytest.raises(SainsInputError, match=match):
            get_body("mars", tmp_path / name)
    bad_lsk = tmp_path / "bad.tls"
    bad_lsk.write_text("\\begindata\nDELTET/DELTA_T_A = 32.184\n\\begintext\n")
    with pytest.raises(SainsInputError, match="leap-second kernel"):
        load_leap_seconds(bad_lsk)


def test_a_kernels_lists_of_numbers_read_at_once_are_what_the_token_reader_gives(tmp_path, monkeypatch):
    """sains.kernels reads a list of numbers only in one pass (_number_list) and everything else token by
    token: the shipped kernels and lists written every way NAIF allows (D exponents, commas, signs, numbers
    written together, strings, dates) give the same names and values, of the same types, either way."""
    import sains.kernels as K

    cases = [K.data_path(n) for n in ("naif0012.tls", "pck00008.tpc", "pck00010.tpc", "pck00011.tpc")]
    odd = tmp_path / "odd.tpc"
    odd.write_text("\\begindata\nA = ( 1.5D3, -2d-1 ,,+.5E+2 7. )\nB = ( 1.0-2.0 3+4 )\nC = ( 'x' 1 )\n"
                   "D = ( @2000-JAN-01 2 )\nE = 3D0\nF += ( 1 2 )\nF += ( 3 )\nG = (\n  1\n  2\n)\n\\begintext\n")
    cases.append(odd)

    def read(path):
        text = Path(path).read_text(encoding="latin-1")
        out: dict = {}
        for first, body in K._data_sections(text):
            K._parse_section(Path(path), first, body, out)
        return out

    at_once = [read(p) for p in cases]
    monkeypatch.setattr(K, "_number_list", lambda text, start: None)
    for p, fast in zip(cases, at_once):
        slow = read(p)
        assert fast.keys() == slow.keys(), p.name
        for k in fast:
            assert [(type(x), x) for x in fast[k]] == [(type(x), x) for x in slow[k]], (p.name, k)
    assert at_once[-1]["A"] == [1500.0, -0.2, 50.0, 7.0] and at_once[-1]["B"] == [1.0, -2.0, 3.0, 4.0]
    assert at_once[-1]["F"] == [1.0, 2.0, 3.0] and at_once[-1]["C"] == ["x", 1.0]


def test_a_kernels_parse_is_kept_by_its_content_and_read_back_to_the_bit(tmp_path, monkeypatch):
    """sains.kernels keeps each kernel's parse on disk under the sha256 of its bytes (JSON): read back, the
    shipped kernels and one with strings, dates and CR LF line ends give the parse's names, values (to the
    bit) and types, with no parse; the same file changed in one digit, its size and time stamps kept, is
    parsed again; a damaged cache, or one written for other bytes, is not trusted."""
    import json
    import os
    import shutil
    import struct

    import sains.kernels as K

    monkeypatch.setenv("SAINS_CACHE_DIR", str(tmp_path / "cache"))
    odd = tmp_path / "odd.tpc"
    odd.write_bytes(b"\\begindata\r\nA = ( 1.5D3, -2d-1 ,,+.5E+2 7. -0.0 1D-320 )\r\nC = ( 'x''y' 1 )\r\n"
                    b"D = ( @2000-JAN-01 2 )\r\n\\begintext\r\n")
    cases = [K.data_path(n) for n in ("naif0012.tls", "pck00008.tpc", "pck00010.tpc", "pck00011.tpc")] + [odd]

    def read(path):  # the parse itself, of the file read in text mode (no cache)
        text = Path(path).read_text(encoding="latin-1")
        out: dict = {}
        for first, body in K._data_sections(text):
            K._parse_section(Path(path), first, body, out)
        return {k: tuple(v) for k, v in out.items()}

    def exact(d):
        return {k: [(type(x), struct.pack("<d", x) if isinstance(x, float) else x) for x in v] for k, v in d.items()}

    parsed = [read(p) for p in cases]
    first = [K._read_cached.__wrapped__(str(p), 0, 0) for p in cases]  # parses and writes the cache
    assert len(list((tmp_path / "cache").glob("kernel-*.json"))) == len(cases)
    real_parse = K._parse_section
    monkeypatch.setattr(K, "_parse_section", lambda *a: pytest.fail("parsed again"))
    for p, ref, one in zip(cases, parsed, first):
        again = K._read_cached.__wrapped__(str(p), 0, 0)
        assert exact(one) == exact(ref) == exact(again), p.name
    assert parsed[-1]["C"] == ("x'y", 1.0) and parsed[-1]["D"] == ("@2000-JAN-01", 2.0)
    monkeypatch.setattr(K, "_parse_section", real_parse)
    # the same bytes count: a digit changed, size and times kept, is another content
    copy = tmp_path / "pck00008.tpc"
    shutil.copy(cases[1], copy)
    st = copy.stat()
    text = copy.read_bytes()
    assert text.count(b"317.68143   -0.1061") == 1
    copy.write_bytes(text.replace(b"317.68143   -0.1061", b"317.68144   -0.1061"))
    os.utime(copy, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert K._read_cached.__wrapped__(str(copy), 0, 0)["BODY499_POLE_RA"][0] == 317.68144
    # a damaged cache, and one holding another file's parse under this file's name, are parsed past
    import hashlib

    digest = hashlib.sha256(cases[1].read_bytes()).hexdigest()
    cache = K._kernel_cache_file(digest)
    for bad in ("{not json", json.dumps({"sha256": "0" * 64, "variables": {"BODY499_POLE_RA": [0.0]}}),
                json.dumps({"sha256": digest, "variables": {"BODY499_POLE_RA": [{"x": 1}]}})):
        cache.write_text(bad)
        assert exact(K._read_cached.__wrapped__(str(cases[1]), 0, 0)) == exact(parsed[1])
