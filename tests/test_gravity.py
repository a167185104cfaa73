"""Gravity fields, normal gravity and deflection of the vertical against their authorities.

* Spherical-harmonic gravitation against pyshtools ``MakeGravGridPoint``
  (SHTOOLS, Wieczorek & Meschede 2018) for GMM-3 (degrees 2, 5, 20, 80),
  GRGM1200L (20) and LP165P (80, 165) in the fields' own frames, at 12 sites
  including +-89.9 deg.  pyshtools divides by sin(theta) in its latitude
  derivative: it aborts the process at exactly +-90 deg and loses ~1e-7 of
  the disturbing acceleration within 1e-5 deg of a pole, so the poles
  themselves are checked against central differences of the potential.
* Somigliana normal gravity against H&M's closed forms computed here, and
  against the published GRS80 values (Moritz 1980/2000, Geodetic Reference
  System 1980).
* Parsers: coefficients quoted in shared/data/SOURCES.md, row counts, and
  every malformed-file path raising a one-line SainsInputError.
* The DE421 PA -> ME rotation against SPICE ``pxform`` (TK frame with the
  angles of NAIF moon_080317.tf) and against the worked example printed in
  that kernel (SPICE-free).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace

import numpy as np
import pytest

from conftest import SHARED_DATA
from sains import gravity as G
from sains.bodies import get_body
from sains.constants import ARCSEC, DEG
from sains.errors import SainsInputError
from sains.geodesy import geodetic_to_pf, mat_lm

pyshtools = pytest.importorskip("pyshtools")

MARS = get_body("mars")
MOON = get_body("moon")

# (planetocentric latitude deg, east longitude deg, height above R_ref m): 12 well-spread sites.
SITES = [
    (0.0, 0.0, 0.0), (89.9, 10.0, 2.0e3), (-89.9, 200.0, 0.0), (45.0, 30.0, 10.0e3),
    (-45.0, 135.0, 50.0e3), (18.65, 226.2, 21.0e3), (-42.4, 70.5, -7.0e3), (60.0, 300.0, 400.0e3),
    (-4.5, 137.4, 1.0e3), (75.0, 95.0, 5.0e3), (-70.0, 330.0, 100.0e3), (10.0, 180.0, 0.0),
]


def _spherical_basis(lat_deg: float, lon_deg: float):
    th, la = math.radians(90.0 - lat_deg), math.radians(lon_deg)
    e_r = np.array([math.sin(th) * math.cos(la), math.sin(th) * math.sin(la), math.cos(th)])
    e_t = np.array([math.cos(th) * math.cos(la), math.cos(th) * math.sin(la), -math.sin(th)])
    e_l = np.array([-math.sin(la), math.cos(la), 0.0])
    return e_r, e_t, e_l


def _pyshtools_cartesian(field, degree, r_m, lat_deg, lon_deg):
    """pyshtools (r, theta, phi) components -> Cartesian; theta is colatitude (southward)."""
    cilm = np.zeros((2, degree + 1, degree + 1))
    cilm[0] = field.C[: degree + 1, : degree + 1]
    cilm[1] = field.S[: degree + 1, : degree + 1]
    g_r, g_t, g_p = pyshtools.gravmag.MakeGravGridPoint(cilm, field.gm_m3ps2, field.r_ref_m, r_m,
                                                       lat_deg, lon_deg)
    e_r, e_t, e_l = _spherical_basis(lat_deg, lon_deg)
    return g_r * e_r + g_t * e_t + g_p * e_l


def _check_against_pyshtools(field, degree):
    worst = worst_dist = 0.0
    for lat, lon, h in SITES:
        r = field.r_ref_m + h
        pos = r * _spherical_basis(lat, lon)[0]
        ours = G.gravitation_pf(field, pos, degree)
        ref = _pyshtools_cartesian(field, degree, r, lat, lon)
        central = -field.gm_m3ps2 * pos / r**3
        err = np.linalg.norm(ours - ref)
        worst = max(worst, err / np.linalg.norm(ref))
        if degree >= 2:
            worst_dist = max(worst_dist, err / np.linalg.norm(ref - central))
    assert worst <= 1e-10, worst
    # Stronger: relative to the non-central (disturbing) part itself.
    assert worst_dist <= 1e-9, worst_dist


@pytest.mark.parametrize("degree", [2, 5, 20, 80])
def test_gmm3_matches_pyshtools(degree):
    _check_against_pyshtools(G.load_field("gmm3"), degree)


def test_grgm1200l_matches_pyshtools_in_pa_frame():
    _check_against_pyshtools(G.load_field("grgm1200l"), 20)


@pytest.mark.parametrize("degree", [80, 165])
def test_lp165p_matches_pyshtools_in_pa_frame(degree):
    _check_against_pyshtools(G.load_field("lp165p"), degree)


def test_component_convention_of_j2_by_hand():
    """Independent of pyshtools: a pure C20 field has g_z = -GM z/r^3 (1 + ...) closed form."""
    field = G.load_field("gmm3", degree=2)
    c20 = field.C[2, 0]
    c_only = np.zeros((3, 3))
    c_only[0, 0], c_only[2, 0] = 1.0, c20
    only_c20 = replace(field, C=c_only, S=np.zeros((3, 3)))
    gm, R = field.gm_m3ps2, field.r_ref_m
    x, y, z = 2.0e6, -1.0e6, 2.5e6
    r = math.sqrt(x * x + y * y + z * z)
    j2 = -math.sqrt(5.0) * c20
    # grad of the J2 term -GM J2 R^2 / r^3 * (3 z^2/r^2 - 1)/2 plus the point mass, by hand.
    k = 1.5 * j2 * gm * R * R / r**5
    ref = np.array([-gm * x / r**3 - k * x * (1.0 - 5.0 * z * z / (r * r)),
                    -gm * y / r**3 - k * y * (1.0 - 5.0 * z * z / (r * r)),
                    -gm * z / r**3 - k * z * (3.0 - 5.0 * z * z / (r * r))])
    ours = G.gravitation_pf(only_c20, [x, y, z], 2)
    assert np.linalg.norm(ours - ref) <= 1e-15 * np.linalg.norm(ref)


def test_degree_zero_is_point_mass():
    for key in ("gmm3", "lp165p"):
        field = G.load_field(key)
        for pos in ([3.5e6, 1.0e5, -2.0e5], [0.0, 0.0, 3.4e6], [0.0, 0.0, -1.8e6], [1.0e6, -1.2e6, 1.0e6]):
            pos = np.array(pos)
            r = np.linalg.norm(pos)
            ours = G.gravitation_pf(field, pos, 0)
            ref = -field.gm_m3ps2 * pos / r**3
            assert np.linalg.norm(ours - ref) <= 1e-14 * np.linalg.norm(ref)
            assert abs(np.linalg.norm(ours) - field.gm_m3ps2 / r**2) <= 1e-14 * field.gm_m3ps2 / r**2


def test_scalar_and_numpy_kernels_agree():
    field = G.load_field("lp165p")
    for N in range(0, G._SCALAR_MAX_DEGREE + 1):
        tab = G._tables(N)
        rows = G._coeff_rows(field.C, field.S, N)
        for lat, lon, h in SITES + [(90.0, 0.0, 0.0), (-90.0, 0.0, 3.0e3)]:
            pos = (field.r_ref_m + h) * _spherical_basis(lat, lon)[0]
            a = np.array(G._sh_scalar(rows, tab, field.gm_m3ps2, field.r_ref_m, N, *pos))
            b = np.array(G._sh_numpy(field.C[: N + 1, : N + 1], field.S[: N + 1, : N + 1], field.gm_m3ps2,
                                     field.r_ref_m, N, *pos))
            assert abs(a[0] - b[0]) <= 1e-14 * abs(b[0])  # potential
            assert np.linalg.norm(a[1:] - b[1:]) <= 1e-14 * np.linalg.norm(b[1:])


def _fd_check(field, degree, pos, step_m):
    """Disturbing part (C00 removed, so no cancellation) against central differences of V."""
    no_c00 = field.C.copy()
    no_c00[0, 0] = 0.0
    dist = replace(field, C=no_c00)
    pos = np.asarray(pos, dtype=float)
    fd = np.array([(G.potential_pf(dist, pos + step_m * e, degree) - G.potential_pf(dist, pos - step_m * e, degree))
                   / (2.0 * step_m) for e in np.eye(3)])
    full_fd = fd - field.gm_m3ps2 * pos / np.linalg.norm(pos) ** 3
    g = G.gravitation_pf(field, pos, degree)
    assert np.linalg.norm(g - full_fd) <= 1e-7 * np.linalg.norm(g)
    # and the disturbing acceleration alone to 1e-6 of itself
    g_dist = G.gravitation_pf(dist, pos, degree)
    assert np.linalg.norm(g_dist - fd) <= 1e-6 * np.linalg.norm(g_dist)


@pytest.mark.parametrize("key,degree", [("gmm3", 80), ("lp165p", 165), ("grgm1200l", 20)])
def test_acceleration_is_gradient_of_potential(key, degree):
    field = G.load_field(key)
    R = field.r_ref_m
    for lat, lon, h in [(33.0, 12.0, 0.0), (-60.0, 250.0, 5.0e3), (89.9, 40.0, 0.0), (90.0, 0.0, 1.0e3),
                        (-90.0, 0.0, 0.0), (89.99999, 0.0, 2.0e3), (0.0, 180.0, 100.0e3)]:
        _fd_check(field, degree, (R + h) * _spherical_basis(lat, lon)[0], step_m=0.1)


def test_pole_is_regular():
    """At the exact pole the result is finite and continuous with points a few metres away."""
    field = G.load_field("lp165p")
    R = field.r_ref_m + 1.0e3
    pole = G.gravitation_pf(field, [0.0, 0.0, R], 165)
    assert np.all(np.isfinite(pole))
    for lon in (0.0, 90.0, 217.0):
        off = R * _spherical_basis(90.0 - 1e-7, lon)[0]  # 3 mm from the pole
        near = G.gravitation_pf(field, off, 165)
        # the gradient of g is ~2g/r: 3 mm moves g by ~6e-9 m/s^2
        assert np.linalg.norm(near - pole) < 2e-8


def test_potential_degree_zero_and_sign():
    field = G.load_field("gmm3")
    pos = np.array([3.5e6, 0.0, 0.0])
    assert G.potential_pf(field, pos, 0) == pytest.approx(field.gm_m3ps2 / 3.5e6, rel=1e-15)
    assert G.potential_pf(field, pos, 10) > 0.0


# ---------------------------------------------------------------------------------------------------
# Normal gravity
# ---------------------------------------------------------------------------------------------------

def _closed_form_equator_pole(gm, a, b, omega):
    """H&M 1967 eqs. 2-58, 2-67, 2-70, 2-73, 2-74, written out independently of sains."""
    E = math.sqrt(a * a - b * b)
    ep = E / b
    q0 = 0.5 * ((1.0 + 3.0 / ep**2) * math.atan(ep) - 3.0 / ep)
    q0p = 3.0 * (1.0 + 1.0 / ep**2) * (1.0 - math.atan(ep) / ep) - 1.0
    m = omega**2 * a**2 * b / gm
    gamma_e = gm / (a * b) * (1.0 - m - m / 6.0 * ep * q0p / q0)
    gamma_p = gm / a**2 * (1.0 + m / 3.0 * ep * q0p / q0)
    return gamma_e, gamma_p


def _body_like(template, name, gm, a, b, omega):
    """A throwaway Body (e.g. GRS80 Earth) with the given constants and spin rate."""
    rot = replace(template.rotation, pm_deg=(0.0, omega / DEG * 86400.0))
    return replace(template, name=name, gm_m3ps2=gm, a_m=a, b_m=b, rotation=rot)


def test_grs80_normal_gravity():
    earth = _body_like(MARS, "earth", 3.986005e14, 6378137.0, 6356752.3141, 7.292115e-5)
    assert earth.omega_radps == pytest.approx(7.292115e-5, rel=1e-15)
    gamma_e, gamma_p = G.normal_gravity_equator_pole(earth)
    assert abs(gamma_e - 9.7803267715) < 1e-9  # GRS80 (Moritz 1980), m/s^2
    assert abs(gamma_p - 9.8321863685) < 1e-9
    assert abs(G.normal_gravity(earth, 0.0, 0.0) - 9.7803267715) < 1e-9
    assert abs(G.normal_gravity(earth, 0.5 * math.pi, 0.0) - 9.8321863685) < 1e-9
    # GRS80 gamma at 45 deg, 9.806199203 m/s^2 (Moritz 1980 table: normal gravity at phi = 45 deg)
    assert abs(G.normal_gravity(earth, 45.0 * DEG, 0.0) - 9.806199203) < 1e-8


def test_mars_normal_gravity_matches_closed_form():
    ge_ref, gp_ref = _closed_form_equator_pole(MARS.gm_m3ps2, MARS.a_m, MARS.b_m, MARS.omega_radps)
    ge, gp = G.normal_gravity_equator_pole(MARS)
    # the closed form loses ~4 digits to cancellation in q0 at e' = 0.11 (sains uses the series), but
    # q0'/q0 enters gamma multiplied by m/6 ~ 1e-3: the two agree to ~2e-13 m/s^2
    assert abs(ge - ge_ref) < 1e-12 and abs(gp - gp_ref) < 1e-12
    assert G.normal_gravity(MARS, 0.0) == pytest.approx(ge, rel=1e-15)
    assert G.normal_gravity(MARS, 0.5 * math.pi) == pytest.approx(gp, rel=1e-15)
    assert G.normal_gravity(MARS, -0.5 * math.pi) == pytest.approx(gp, rel=1e-15)
    assert 3.70 < ge < 3.72 and gp > ge


def test_series_and_closed_form_agree_where_both_are_accurate():
    for b_over_a in (0.99, 0.97, 0.96, 0.95, 0.9, 0.8):  # e' from 0.14 (series) to 0.75 (closed form)
        body = _body_like(MARS, "x", MARS.gm_m3ps2, MARS.a_m, MARS.a_m * b_over_a, MARS.omega_radps)
        ge_ref, gp_ref = _closed_form_equator_pole(body.gm_m3ps2, body.a_m, body.b_m, body.omega_radps)
        ge, gp = G.normal_gravity_equator_pole(body)
        assert abs(ge - ge_ref) < 1e-13 * ge and abs(gp - gp_ref) < 1e-13 * gp


def test_moon_sphere_limit():
    gm, a, w = MOON.gm_m3ps2, MOON.a_m, MOON.omega_radps
    assert MOON.a_m == MOON.b_m
    m = w * w * a**3 / gm
    ge, gp = G.normal_gravity_equator_pole(MOON)
    assert ge == pytest.approx(gm / a**2 * (1.0 - 1.5 * m), rel=1e-15)
    assert gp == pytest.approx(gm / a**2 * (1.0 + m), rel=1e-15)
    # continuity: a nearly spherical ellipsoid gives nearly the same values
    near = _body_like(MOON, "x", gm, a, a * (1.0 - 1e-7), w)
    ge2, gp2 = G.normal_gravity_equator_pole(near)
    assert abs(ge2 - ge) < 1e-6 * ge and abs(gp2 - gp) < 1e-6 * gp
    assert math.isfinite(G.normal_gravity(MOON, 0.3, 1.0e3))


def test_height_correction_second_order():
    """With omega = 0 and a = b, H&M 2-124 is the Taylor series of GM/(a+h)^2 to h^2."""
    still = _body_like(MOON, "x", MOON.gm_m3ps2, MOON.a_m, MOON.a_m, 0.0)
    a = still.a_m
    for h in (0.0, 1.0e3, 10.0e3):
        exact = still.gm_m3ps2 / (a + h) ** 2
        ours = G.normal_gravity(still, 0.4, h)
        assert abs(ours - exact) <= 4.1 * (h / a) ** 3 * exact + 1e-15
    # and the Mars free-air gradient is about 2 gamma / a
    dg = G.normal_gravity(MARS, 0.3, 1.0) - G.normal_gravity(MARS, 0.3, 0.0)
    assert dg == pytest.approx(-2.0 * G.normal_gravity(MARS, 0.3) / MARS.a_m, rel=0.01)


def test_normal_gravity_vectorised_and_validated():
    lats = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 7)
    vals = G.normal_gravity(MARS, lats, 0.0)
    assert vals.shape == (7,)
    assert vals[3] == pytest.approx(G.normal_gravity(MARS, 0.0), rel=1e-15)
    with pytest.raises(SainsInputError, match="lat_rad"):
        G.normal_gravity(MARS, 2.0)
    with pytest.raises(SainsInputError, match="h_m"):
        G.normal_gravity(MARS, 0.0, float("nan"))


# ---------------------------------------------------------------------------------------------------
# Parsers
# ---------------------------------------------------------------------------------------------------

def test_gmm3_parser_spot_values():
    f = G.load_field("gmm3")
    assert f.file_rows == 7378 and f.n_max == 120 and f.header_n_max == 120
    assert f.C[2, 0] == -8.7502113235452894e-4
    assert f.C[2, 1] == 5.9031495993080755e-10 and f.S[2, 1] == -4.9433617424482412e-11
    assert f.C[2, 2] == -8.4635903869414677e-5 and f.S[2, 2] == 4.8934625860229178e-5
    assert f.C[3, 0] == -1.1896034897013901e-5
    assert f.r_ref_m == 3396.0e3 and f.gm_m3ps2 == 42828.37285418775e9
    assert f.gm_m3ps2 == MARS.gm_m3ps2
    assert f.C[0, 0] == 1.0 and not f.C[1].any() and f.frame == "body-fixed"
    assert f.file_sha256 == "c8d01d54142d9681607c201f08e385e7cfedd0f2518313c29949eb2681f9ace4"


def test_grgm1200l_parser_true_degree():
    f = G.load_field("GRGM1200L")
    assert f.header_n_max == 1199 and f.n_max == 20 and f.file_n_max == 20
    assert f.file_rows == 230  # l = 1..20
    assert f.C[2, 0] == -9.0878251047406001e-5
    assert f.C[2, 1] == -6.8601760678635e-9 and f.S[2, 1] == -2.5997279225249e-10
    assert f.C[2, 2] == 3.4676663185080e-5 and f.S[2, 2] == 6.2785944035014e-11
    assert f.r_ref_m == 1738.0e3 and f.gm_m3ps2 == 4902.8001218467998e9
    assert f.frame == "principal-axis" and f.pa_to_me == "DE421"


def test_lp165p_parser_spot_values():
    f = G.load_field("lp165p")
    assert f.file_rows == 13858 and f.n_max == 165
    assert f.C[2, 0] == -9.08901807506e-5
    assert f.C[2, 1] == -2.72203236159e-9 and f.S[2, 1] == -7.57518292083e-10
    assert f.C[2, 2] == 3.46354993722e-5 and f.S[2, 2] == 1.67294905383e-8
    assert f.C[165, 165] == 4.41278012287e-8 and f.S[165, 165] == -1.46436247594e-8
    assert f.C[165, 164] == -2.73614823408e-08 and f.S[165, 164] == 7.05863510334e-08
    assert f.gm_m3ps2 == 4.902801056e12 and f.r_ref_m == 1.738e6
    assert f.frame == "principal-axis"


def test_shared_data_copies_parse_identically():
    for key, name in (("gmm3", "gmm3_120_sha.tab"), ("lp165p", "LP165P.cof"),
                      ("grgm1200l", "gggrx_1200l_sha_20x20.tab")):
        path = SHARED_DATA / name
        if not path.exists():
            pytest.skip("shared/data not present")
        a, b = G.load_field(key), G.load_field(path)
        assert np.array_equal(a.C, b.C) and np.array_equal(a.S, b.S)
        assert b.body == a.body and b.frame == a.frame


def test_truncation_and_caching():
    full = G.load_field("gmm3")
    f5 = G.load_field("gmm3", degree=5)
    assert f5.C.shape == (6, 6) and np.array_equal(f5.C, full.C[:6, :6])
    assert G.load_field("gmm3", 5) is f5
    assert not f5.C.flags.writeable
    t0 = time.perf_counter()
    for _ in range(10):
        G.load_field("lp165p")
    assert (time.perf_counter() - t0) / 10 < 0.1


def test_degree_too_high_message():
    with pytest.raises(SainsInputError) as err:
        G.load_field("gmm3", degree=200)
    assert str(err.value) == "degree=200: allowed range is [0, 120] for gmm3_120_sha.tab"
    assert err.value.field == "degree"
    with pytest.raises(SainsInputError, match=r"degree=21: allowed range is \[0, 20\]"):
        G.load_field("grgm1200l", degree=21)
    with pytest.raises(SainsInputError, match="degree"):
        G.gravitation_pf(G.load_field("gmm3", 10), [3.4e6, 0, 0], 11)
    with pytest.raises(SainsInputError, match="degree"):
        G.gravitation_pf("gmm3", [3.4e6, 0, 0], 2.5)
    with pytest.raises(SainsInputError, match="degree"):
        G.load_field("gmm3", degree=-1)


SHADR_HEADER = (" 3.3960000000000000E+03, 0.4282837285418775E+05, 0.2380000000000000E+04,    3,    3,    1, "
                "0.0000000000000000E+00, 0.0000000000000000E+00\r\n")
SHADR_ROWS = [f"{n:5d},{m:5d}, 1.0E-06, 2.0E-07, 1.0E-12, 1.0E-12\r\n" for n in (2, 3) for m in range(n + 1)]


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, newline="")
    return p


def _assert_refused_in_one_line(tmp_path, name: str, text: str, field_part: str) -> None:
    """A malformed coefficient file is refused with one line naming the file and the place."""
    with pytest.raises(SainsInputError) as err:
        G.load_field(_write(tmp_path, name, text))
    msg = str(err.value)
    assert "\n" not in msg and name in msg and field_part in msg


def test_shadr_parser_good_minimal_file(tmp_path):
    f = G.load_field(_write(tmp_path, "ok.tab", SHADR_HEADER + "".join(SHADR_ROWS)))
    assert f.n_max == 3 and f.file_rows == 7 and f.body == "mars"
    assert f.C[3, 3] == 1.0e-6 and f.S[3, 3] == 2.0e-7 and f.S[2, 0] == 0.0


@pytest.mark.parametrize("text,field_part", [
    ("", "empty"),
    ("garbage header\r\n" + "".join(SHADR_ROWS), "line 1"),
    (SHADR_HEADER.replace("    1, 0.0", "    0, 0.0") + "".join(SHADR_ROWS), "line 1"),  # unnormalized
    (SHADR_HEADER.replace("3.3960000000000000E+03", "-3.396E+03") + "".join(SHADR_ROWS), "line 1"),
    (SHADR_HEADER + SHADR_ROWS[0].replace(" 2.0E-07,", "") + "".join(SHADR_ROWS[1:]), "line 2"),  # 5 columns
    (SHADR_HEADER + SHADR_ROWS[0] + "    2,    1, 1.0E-06, abc, 1.0E-12, 1.0E-12\r\n", "line 3"),
    (SHADR_HEADER + SHADR_ROWS[0] + "    2,    3, 1.0E-06, 0.0, 1.0E-12, 1.0E-12\r\n", "line 3"),  # m > l
    (SHADR_HEADER + SHADR_ROWS[0] + "    5,    0, 1.0E-06, 0.0, 1.0E-12, 1.0E-12\r\n", "line 3"),  # l > header
    (SHADR_HEADER + SHADR_ROWS[0] + SHADR_ROWS[0], "line 3"),  # duplicate
    (SHADR_HEADER + SHADR_ROWS[0] + "    2,    1, nan, 0.0, 1.0E-12, 1.0E-12\r\n", "line 3"),
    (SHADR_HEADER + "    2.5,    0, 1.0E-06, 0.0, 1.0E-12, 1.0E-12\r\n", "line 2"),
])
def test_shadr_parser_rejects_malformed(tmp_path, text, field_part):
    _assert_refused_in_one_line(tmp_path, "bad.tab", text, field_part)


COF_GOOD = ("COMMENT   test\r\n"
            "POTFIELD  3  3  0 4.90280105600000e+12 1.73800000000000e+06 1.00000000000000e+00\r\n"
            "RECOEF    2  0   -9.08901807506000e-05\r\n"
            "RECOEF    2  1   -2.72203236159000e-09-7.57518292083000e-10\r\n"
            "RECOEF    3  3    3.46354993722000e-05 1.67294905383000e-08\r\n"
            "END \r\n")


def test_cof_parser_good_minimal_file(tmp_path):
    f = G.load_field(_write(tmp_path, "ok.cof", COF_GOOD))
    assert f.n_max == 3 and f.file_rows == 3 and f.body == "moon" and f.frame == "principal-axis"
    assert f.C[2, 1] == -2.72203236159e-9 and f.S[2, 1] == -7.57518292083e-10
    assert f.C[3, 3] == 3.46354993722e-5


@pytest.mark.parametrize("text,field_part", [
    (COF_GOOD.replace("POTFIELD  3  3  0 4.9", "POTFIELD  x  3  0 4.9"), "line 2"),
    (COF_GOOD.replace(" 4.90280105600000e+12 1.73800000000000e+06 1.00000000000000e+00", ""), "line 2"),
    (COF_GOOD.replace("RECOEF    2  1   -2.72203236159000e-09", "RECOEF    2  1   -2.7220323615x000e-09"),
     "line 4"),
    (COF_GOOD.replace("END \r\n", ""), "no END"),
    (COF_GOOD.replace("RECOEF    3  3", "RECOEF    4  3"), "line 5"),  # l above POTFIELD degree
    (COF_GOOD.replace("RECOEF    3  3", "GARBAGE   3  3"), "line 5"),
    (COF_GOOD.replace("1.67294905383000e-08", "1.67294905383000e-08 7.0"), "line 5"),  # extra column
    ("RECOEF    2  0   -9.08901807506000e-05\r\nEND\r\n", "line 1"),
])
def test_cof_parser_rejects_malformed(tmp_path, text, field_part):
    _assert_refused_in_one_line(tmp_path, "bad.cof", text, field_part)


def test_missing_file_and_unknown_key(tmp_path):
    with pytest.raises(SainsInputError, match="gravity field") as err:
        G.load_field(tmp_path / "nope.tab")
    assert err.value.field == "gravity field" and "\n" not in str(err.value)
    with pytest.raises(SainsInputError, match="gravity field"):
        G.load_field("egm2008")
    with pytest.raises(SainsInputError, match="gravity field"):
        G.load_field(42)
    with pytest.raises(SainsInputError, match="must be a file"):
        G.load_field(tmp_path)


# ---------------------------------------------------------------------------------------------------
# PA -> ME
# ---------------------------------------------------------------------------------------------------

def _rotation_angle_arcsec(mat):
    return math.acos(max(-1.0, min(1.0, (np.trace(mat) - 1.0) / 2.0))) / ARCSEC


def test_pa_to_me_angle_and_naif_example():
    mat = G.mat_me_pa()
    assert np.allclose(mat @ mat.T, np.eye(3), atol=1e-15)
    # moon_080317.tf: "the rotation angle of this matrix is approximately 0.0288473 degrees"
    assert abs(_rotation_angle_arcsec(mat) - 0.0288473 * 3600.0) < 0.01
    # SPICE-free: the example program output in moon_080317.tf (Earth from the Moon, km).
    pa = np.array([379908.634, 33385.003, -12516.8859])
    me = np.array([379892.825, 33510.118, -12661.5278])
    assert np.linalg.norm(mat @ pa - me) < 1e-3  # km, i.e. within the printed digits
    assert np.linalg.norm(mat.T @ pa - me) > 100.0  # the opposite sense is ~400 km off


def test_pa_to_me_matches_spice_tkframe(spice, tmp_path):
    fk = tmp_path / "pa_me_test.tf"
    fk.write_text(
        "KPL/FK\n\\begindata\n"
        "FRAME_TEST_ME_DE421 = 1900007\nFRAME_1900007_NAME = 'TEST_ME_DE421'\n"
        "FRAME_1900007_CLASS = 4\nFRAME_1900007_CLASS_ID = 1900007\nFRAME_1900007_CENTER = 301\n"
        "TKFRAME_1900007_SPEC = 'ANGLES'\nTKFRAME_1900007_RELATIVE = 'J2000'\n"
        "TKFRAME_1900007_ANGLES = ( 67.92 78.56 0.30 )\nTKFRAME_1900007_AXES = ( 3, 2, 1 )\n"
        "TKFRAME_1900007_UNITS = 'ARCSECONDS'\n\\begintext\n")
    spice.furnsh(str(fk))
    try:
        # pxform(relative, defined) maps relative-frame (here: PA) vectors to the defined (ME) frame.
        ref = np.array(spice.pxform("J2000", "TEST_ME_DE421", 0.0))
    finally:
        spice.kclear()
    assert np.abs(G.mat_me_pa() - ref).max() < 1e-15


def test_lunar_fields_are_rotated_to_me():
    field = G.load_field("lp165p")
    assert np.array_equal(field.mat_mf, G.mat_me_pa())
    r_m = geodetic_to_pf(MOON, 0.3, 0.4, 1.0e3)
    g_m = G.gravitation_m(field, r_m, 165)
    manual = field.mat_mf @ G.gravitation_pf(field, field.mat_mf.T @ r_m, 165)
    assert np.linalg.norm(g_m - manual) <= 1e-15 * np.linalg.norm(g_m)
    unrotated = G.gravitation_pf(field, r_m, 165)
    assert np.linalg.norm(g_m - unrotated) > 1e-7  # the rotation is applied and matters
    # Mars: identity
    mars = G.load_field("gmm3")
    r_m = geodetic_to_pf(MARS, 0.3, 0.4, 1.0e3)
    assert np.array_equal(G.gravitation_m(mars, r_m, 20), G.gravitation_pf(mars, r_m, 20))


def test_rotation_effect_is_linear_in_angle():
    """At degree 2 the PA/ME difference is first order in the ~104" angle: half angles give half."""
    field = G.load_field("lp165p", degree=2)
    half = replace(field, mat_mf=G.mat_me_pa(tuple(0.5 * a for a in G.PA_TO_ME_ARCSEC["DE421"])))
    none = G.with_pa_to_me(field, "none")
    for lat, lon in ((0.3, 0.4), (-1.0, 3.0), (1.2, 5.5)):
        r_m = geodetic_to_pf(MOON, lat, lon, 0.0)
        g0 = G.gravitation_m(none, r_m, 2)
        d_full = G.gravitation_m(field, r_m, 2) - g0
        d_half = G.gravitation_m(half, r_m, 2) - g0
        assert np.linalg.norm(d_full - 2.0 * d_half) < 0.01 * np.linalg.norm(d_full)
        # magnitude: ~ (104" = 5e-4 rad) x the J2/C22 acceleration (~1e-3 m/s^2) ~ 5e-7 m/s^2
        assert 1e-8 < np.linalg.norm(d_full) < 5e-6


def test_with_pa_to_me_choices():
    f = G.load_field("grgm1200l")
    assert G.with_pa_to_me(f, "DE430").pa_to_me == "DE430"
    with pytest.raises(SainsInputError, match="realization"):
        G.with_pa_to_me(f, "DE999")
    with pytest.raises(SainsInputError, match="principal-axis"):
        G.with_pa_to_me(G.load_field("gmm3"), "DE421")


# ---------------------------------------------------------------------------------------------------
# GravityModel, deflection, gravity_at
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("body,key,degree", [(MARS, "gmm3", 5), (MARS, "gmm3", 80), (MOON, "lp165p", 5),
                                             (MOON, "lp165p", 30), (MOON, "grgm1200l", 20)])
def test_model_matches_module_functions(body, key, degree):
    model = G.GravityModel(body, key, degree)
    for lat, lon, h in ((0.1, 0.2, 0.0), (-1.2, 4.0, 3.0e3), (0.5 * math.pi, 0.0, 0.0), (1.5, 2.0, 1.0e5)):
        r_m = geodetic_to_pf(body, lat, lon, h)
        ref_m = G.gravitation_m(key, r_m, degree)
        ref_l = mat_lm(lat, lon) @ ref_m
        ours = model.gravitation_l(lat, lon, h)
        assert np.linalg.norm(ours - ref_l) <= 1e-14 * np.linalg.norm(ref_l)
        grav_l = model.gravity_l(lat, lon, h)
        cf_l = mat_lm(lat, lon) @ G.centrifugal_pf(body, r_m)
        assert np.linalg.norm(grav_l - ours - cf_l) <= 1e-15 * np.linalg.norm(ref_l)
        assert np.linalg.norm(model.gravity_pf(r_m) - G.gravity_m(body, key, r_m, degree)) <= 1e-14 * 4.0
        assert np.linalg.norm(model.gravitation_pf(r_m) - ref_m) <= 1e-14 * 4.0


def test_gravity_pf_field_frame_consistent_with_m():
    field = G.load_field("lp165p", 20)
    r_m = geodetic_to_pf(MOON, 0.7, -2.0, 500.0)
    g_field = G.gravity_pf(MOON, field, field.mat_mf.T @ r_m, 20)
    assert np.linalg.norm(field.mat_mf @ g_field - G.gravity_m(MOON, field, r_m, 20)) < 1e-15


def test_normal_model():
    model = G.GravityModel(MARS, "normal")
    lat, lon, h = 0.6, 1.0, 2.0e3
    g = model.gravity_l(lat, lon, h)
    assert g[0] == 0.0 and g[1] == 0.0 and g[2] == pytest.approx(-G.normal_gravity(MARS, lat, h), rel=1e-15)
    r_m = geodetic_to_pf(MARS, lat, lon, h)
    cf_l = mat_lm(lat, lon) @ G.centrifugal_pf(MARS, r_m)
    assert np.linalg.norm(model.gravitation_l(lat, lon, h) - (g - cf_l)) < 1e-15
    assert np.linalg.norm(model.gravity_pf(r_m) - mat_lm(lat, lon).T @ g) < 1e-12
    assert model.describe()["field"] == "normal" and model.describe()["degree"] is None
    assert G.deflection_of_vertical(MARS, "normal", lat, lon, h) == (0.0, 0.0)
    with pytest.raises(SainsInputError, match="degree"):
        G.GravityModel(MARS, "normal", 5)


def test_model_validation():
    with pytest.raises(SainsInputError, match="field"):
        G.GravityModel(MARS, "lp165p", 5)  # a lunar field on Mars
    with pytest.raises(SainsInputError, match="degree"):
        G.GravityModel(MOON, "grgm1200l", 21)
    model = G.GravityModel(MARS, "gmm3", 5)
    with pytest.raises(SainsInputError, match="lat_rad"):
        model.gravitation_l(1.6, 0.0, 0.0)
    with pytest.raises(SainsInputError, match="lon_rad"):
        model.gravitation_l(0.0, float("inf"), 0.0)
    with pytest.raises(SainsInputError, match="h_m"):
        model.gravity_l(0.0, 0.0, float("nan"))
    with pytest.raises(SainsInputError, match="r_m"):
        model.gravity_pf([1.0, 2.0])
    with pytest.raises(SainsInputError, match=r"\|r_m\|"):
        G.gravitation_pf("gmm3", [1.0e3, 0.0, 0.0], 5)
    with pytest.raises(SainsInputError, match="body"):
        G.GravityModel("mars", "gmm3", 5)


def test_describe_names_field_degree_source():
    d = G.GravityModel(MOON, "lp165p", 50).describe()
    assert d["field"] == "lp165p" and d["degree"] == 50 and "Konopliv" in d["source"]
    assert d["pa_to_me"] == "DE421" and d["frame"] == "principal-axis"
    json.dumps(d)


def test_deflection_sign_convention():
    """Degree 0 on Mars: the zenith of a point mass + spin, computed here from the vector."""
    lat, lon = 45.0 * DEG, 30.0 * DEG
    xi, eta = G.deflection_of_vertical(MARS, "gmm3", lat, lon, 0.0, 0)
    r_m = geodetic_to_pf(MARS, lat, lon, 0.0)
    g = -MARS.gm_m3ps2 * r_m / np.linalg.norm(r_m) ** 3 + MARS.omega_radps**2 * np.array([r_m[0], r_m[1], 0.0])
    up = -g / np.linalg.norm(g)
    lat_astro = math.atan2(up[2], math.hypot(up[0], up[1]))
    assert xi == pytest.approx((lat_astro - lat) / ARCSEC, abs=1e-6)
    assert abs(eta) < 1e-6
    # First order: the point-mass zenith is at the geocentric latitude psi (south of phi); the
    # centrifugal term tilts it north by omega^2 rho sin(psi) / (GM/r^2).
    r = np.linalg.norm(r_m)
    psi = math.atan2(r_m[2], math.hypot(r_m[0], r_m[1]))
    tilt = MARS.omega_radps**2 * math.hypot(r_m[0], r_m[1]) * math.sin(psi) / (MARS.gm_m3ps2 / r**2)
    assert xi == pytest.approx((psi - lat + tilt) / ARCSEC, abs=5.0)
    assert xi < -700.0  # ~ -1214" + 475"
    # an east-west asymmetric field gives an eta equal (to first order) to the east tilt
    xi5, eta5 = G.deflection_of_vertical(MARS, "gmm3", 18.65 * DEG, 226.2 * DEG, 0.0, 80)
    g_l = G.GravityModel(MARS, "gmm3", 80).gravity_l(18.65 * DEG, 226.2 * DEG, 0.0)
    up_l = -g_l / np.linalg.norm(g_l)
    assert eta5 == pytest.approx(up_l[0] / ARCSEC, abs=0.01 * abs(eta5) + 0.01)
    assert xi5 == pytest.approx(up_l[1] / ARCSEC, abs=0.01 * abs(xi5) + 0.01)


def test_gravity_at_record():
    rec = G.gravity_at(MOON, 0.67 * DEG, 23.47 * DEG, 0.0, 20)
    assert rec["field"] == "grgm1200l" and rec["degree"] == 20
    for key in ("gravity_l_mps2", "gravitation_l_mps2"):
        assert isinstance(rec[key], list) and len(rec[key]) == 3
    assert 1.60 < rec["magnitude_mps2"] < 1.64
    assert rec["r_ref_m"] == 1738.0e3 and rec["gm_m3ps2"] == MOON.gm_m3ps2
    for key in ("deflection_north_arcsec", "deflection_east_arcsec"):
        assert isinstance(rec[key], float)
    json.dumps(rec)
    normal = G.gravity_at(MARS, 0.1, 0.2, 0.0, None, field="normal")
    assert normal["field"] == "normal" and normal["deflection_north_arcsec"] == 0.0


def test_low_degree_model_is_cheap():
    model = G.GravityModel(MARS, "gmm3", 5)
    model.gravitation_l(0.3, 1.0, 100.0)
    times = []
    for _ in range(300):
        t0 = time.perf_counter()
        model.gravitation_l(0.3, 1.0, 100.0)
        times.append(time.perf_counter() - t0)
    assert float(np.median(times)) < 60e-6


def test_a_point_deep_inside_the_body_is_refused_directly_and_through_the_cache():
    """Below half the reference radius the series is meaningless: gravitation_pf refuses the point in
    one line naming |r_m| and the allowed range, and CachedGravity (whose reference takes the float
    path of the same check) does too."""
    from sains.gravity_cache import CachedGravity

    mars = get_body("mars")
    model = G.GravityModel(mars, "gmm3", 20)
    half = 0.5 * model.field.r_ref_m
    for f in (model.gravitation_pf, CachedGravity(G.GravityModel(mars, "gmm3", 20)).gravitation_pf):
        with pytest.raises(SainsInputError) as err:
            f([0.6 * half, 0.0, 0.0])
        assert err.value.field == "|r_m|"
        assert str(err.value) == (f"|r_m|={0.6 * half!r}: allowed range is [{half:g}, inf) for gmm3 "
                                  "(the series is meaningless deep inside the body)")
