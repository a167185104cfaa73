"""An independent truth: the world and the filter configured apart, and a filter that knows
what its models omit.

* Deterministic check at Gale (every sensor error and noise off, truth GMM-3 degree 120,
  filter degree 5, the same PCK, no catalogue or time-tag errors): the final north and east
  errors equal R times the deflection difference between the two fields, computed here
  with pyshtools, and each is inside 3 sigma; the altimeter is not gated out; the
  astronomic solution has no deflection error.
* A short seeded ensemble of random Mars sites is consistent (NEES); the 100-run version is
  ``python benchmarks/truth_ensemble.py``.
* The paper cases state their assumption; bad truth settings are refused in one line.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario, parse_scenario, resolve
from sains.bodies import get_body
from sains.geodesy import geodetic_to_pf, mat_lm, radii_of_curvature
from sains.gravity import load_field

pyshtools = pytest.importorskip("pyshtools")

GALE = (-4.5, 137.4)


def _pyshtools_deflection(field, degree, lat_deg, lon_deg, body):
    """(xi, eta) rad of gravity (pyshtools gravitation + centrifugal) at a geodetic site, h = 0."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    r = geodetic_to_pf(body, lat, lon, 0.0)
    rr = float(np.linalg.norm(r))
    latc, lonc = math.degrees(math.asin(r[2] / rr)), math.degrees(math.atan2(r[1], r[0]))
    cilm = np.zeros((2, degree + 1, degree + 1))
    cilm[0] = field.C[: degree + 1, : degree + 1]
    cilm[1] = field.S[: degree + 1, : degree + 1]
    g_r, g_t, g_p = pyshtools.gravmag.MakeGravGridPoint(cilm, field.gm_m3ps2, field.r_ref_m, rr, latc, lonc)
    th, la = math.radians(90.0 - latc), math.radians(lonc)
    e_r = np.array([math.sin(th) * math.cos(la), math.sin(th) * math.sin(la), math.cos(th)])
    e_t = np.array([math.cos(th) * math.cos(la), math.cos(th) * math.sin(la), -math.sin(th)])
    e_l = np.array([-math.sin(la), math.cos(la), 0.0])
    w = body.omega_radps
    g_m = g_r * e_r + g_t * e_t + g_p * e_l + w * w * np.array([r[0], r[1], 0.0])  # + centrifugal
    up_l = mat_lm(lat, lon) @ (-g_m / np.linalg.norm(g_m))
    return up_l[1], up_l[0]  # xi (north), eta (east): the plumb line's tilt, to first order


def _gale_scenario(**extra):
    d = {"scenario": {"name": "gale", "body": "mars", "imu_grade": "ln100s", "duration_s": 1000.0},
         "site": {"lat_deg": GALE[0], "lon_deg": GALE[1]},
         "truth": {"gravity_field": "gmm3", "gravity_degree": 120, "pck": "pck00008.tpc",
                   "catalogue_errors": False, "time_tag_bias_s": 0.0, "time_tag_jitter_s": 0.0},
         "imu": {"errors_enabled": False, "noise_enabled": False},
         "star_sensor": {"errors_enabled": False, "noise_enabled": False, "almanac_error_sigma_arcsec": 0.0},
         "altimeter": {"noise_enabled": False}, "odometer": {"noise_enabled": False},
         "ekf": {"init_perturb": False}}
    for sec, vals in extra.items():
        d.setdefault(sec, {}).update(vals)
    return parse_scenario(d, "gale", "test")


@pytest.fixture(scope="module")
def gale_run():
    return run_scenario(_gale_scenario(), None, backend="inprocess", plot=False)


def test_deterministic_gale_error_is_the_omitted_deflection(gale_run):
    body = get_body("mars")
    field = load_field("gmm3")
    xi120, eta120 = _pyshtools_deflection(field, 120, *GALE, body)
    xi5, eta5 = _pyshtools_deflection(field, 5, *GALE, body)
    rm, rp = radii_of_curvature(body, math.radians(GALE[0]))
    expect_n, expect_e = rm * (xi120 - xi5), rp * (eta120 - eta5)
    assert abs(expect_n) > 1000.0  # 80" at Gale: the case the issue measured
    f = gale_run.summary["final"]
    # the stars fix the plumb line; the filter reads it through its own field, so its
    # geodetic position is off by R times what its field omits (true minus filter)
    assert f["error_north_m"] == pytest.approx(expect_n, rel=0.15)
    assert f["error_east_m"] == pytest.approx(expect_e, rel=0.15)
    assert abs(f["error_north_m"]) <= 3.0 * f["sigma_north_m"]
    assert abs(f["error_east_m"]) <= 3.0 * f["sigma_east_m"]
    assert abs(f["error_up_m"]) <= 3.0 * f["sigma_up_m"]
    # the altimeter and the zero-velocity updates are all accepted: the filter is not over-confident
    assert f["n_alt_rejected"] == 0 and f["n_zupt_rejected"] == 0
    # the astronomic solution is what stars and gravity measure: no deflection error in it
    assert abs(f["astro_error_north_m"]) < 0.02 * abs(expect_n)
    assert abs(f["astro_error_east_m"]) < 0.02 * abs(expect_n)


def test_summary_names_both_sets_of_models(gale_run):
    s = gale_run.summary
    assert s["truth"]["gravity_field"] == "gmm3" and s["truth"]["gravity_degree"] == 120
    assert s["filter"]["gravity_field"] == "gmm3" and s["filter"]["gravity_degree"] == 5
    assert s["truth"]["pck"] == s["filter"]["pck"] == "pck00008.tpc"
    # the filter's auto prior is the RMS of GMM-3's degrees 6..120 (43.4", sains.gravity_spectrum)
    assert s["filter"]["deflection_sigma_rad"] * 206264.806 == pytest.approx(43.4, abs=0.2)


def test_paper_cases_keep_the_paper_assumption_and_twins_do_not():
    for name in ("mars_mimu", "mars_ln100s", "mars_ln100s_bias_div10", "moon_mimu", "moon_ln100s"):
        paper, twin = resolve(load_scenario(name)), resolve(load_scenario(name + "_realistic"))
        for key in ("gravity_field", "gravity_degree", "pck"):
            assert paper["vehicle"][key] == paper["ekf"][key]  # the world is the filter's models
        assert paper["ekf"]["deflection_sigma_rad"] == 0.0 and paper["ekf"]["pf_rotation_sigma_rad"] == 0.0
        assert not paper["star_sensor"]["catalogue_errors"] and paper["star_sensor"]["time_tag_bias_s"] == 0.0
        assert twin["vehicle"]["gravity_degree"] > twin["ekf"]["gravity_degree"]
        assert twin["vehicle"]["pck"] != twin["ekf"]["pck"] and twin["star_sensor"]["catalogue_errors"]
        assert twin["ekf"]["deflection_sigma_rad"] > 0.0 and twin["ekf"]["pf_rotation_sigma_rad"] > 0.0


def test_a_deflection_error_world_is_the_filters_field_plus_a_drawn_deflection():
    scn = _gale_scenario()
    d = scn.as_dict()
    d["truth"] = {"deflection_error_sigma_arcsec": 1.0}
    d["ekf"]["deflection_sigma_arcsec"] = 1.0
    p = resolve(parse_scenario(d, "t", "test"))
    assert (p["vehicle"]["gravity_field"], p["vehicle"]["gravity_degree"]) == (p["ekf"]["gravity_field"], 5)
    assert p["ekf"]["deflection_sigma_rad"] == pytest.approx(math.pi / 648000, rel=1e-15)


def test_random_sites_come_from_the_seed():
    base = load_scenario("mars_sites_ln100s_div10")
    sites = [(resolve(base.with_overrides(seed=k))["vehicle"]["lat_rad"],
              resolve(base.with_overrides(seed=k))["vehicle"]["lon_rad"]) for k in range(200)]
    lat = np.array([s[0] for s in sites])
    assert len(set(sites)) == 200 and np.all(np.abs(lat) <= math.radians(80.0))
    # uniform over the area: sin(lat) uniform on [-sin 80, sin 80] (mean 0, variance s^2/3)
    s80 = math.sin(math.radians(80.0))
    assert abs(np.mean(np.sin(lat))) < 3 * s80 / math.sqrt(3 * 200)
    assert np.var(np.sin(lat)) == pytest.approx(s80**2 / 3, rel=0.25)
    assert sites[7] == (resolve(base.with_overrides(seed=7))["vehicle"]["lat_rad"],
                        resolve(base.with_overrides(seed=7))["vehicle"]["lon_rad"])


def test_a_short_ensemble_of_random_mars_sites_is_consistent():
    """12 seeded runs of 300 s at random sites: position NEES inside its 99% band.

    A short version of ``benchmarks/truth_ensemble.py`` (100 runs x 1000 s, Mars and Moon)."""
    from scipy.stats import chi2

    base = load_scenario("mars_sites_ln100s_div10").with_overrides(duration_s=300.0)
    nees, z = [], []
    for k in range(12):
        f = run_scenario(base.with_overrides(seed=100 + k), None, backend="inprocess", plot=False).summary["final"]
        nees.append(f["nees_pos"])
        z += [f["error_north_m"] / f["sigma_north_m"], f["error_east_m"] / f["sigma_east_m"]]
    n = len(nees)
    lo, hi = chi2.ppf([0.005, 0.995], 3 * n) / n
    assert lo <= np.mean(nees) <= hi, (np.mean(nees), lo, hi)
    assert np.max(np.abs(z)) < 4.0


@pytest.mark.parametrize("extra,field_part", [
    ({"truth": {"pck": "pck99999.tpc"}}, "truth.pck"),
    ({"ekf": {"pck": "nope.tpc"}}, "ekf.pck"),
    ({"truth": {"gravity_degree": 121}}, "truth.gravity_degree"),
    ({"ekf": {"gravity_field": "gmm3", "gravity_degree": 150}}, "ekf.gravity_degree"),
    ({"ekf": {"deflection_sigma_arcsec": -1.0}}, "ekf.deflection_sigma_arcsec"),
    ({"truth": {"deflection_error_sigma_arcsec": -2.0}}, "truth.deflection_error_sigma_arcsec"),
    ({"truth": {"mode": "perfect"}}, "truth.mode"),
    ({"site": {"random": "sphere", "lat_deg": 1.0}}, "site.lat_deg"),
    ({"site": {"lat_range_deg": [0.0, 10.0]}}, "site.lat_range_deg"),
    ({"gravity": {"truth_degree": 20}}, "[gravity]"),
    ({"scenario": {"pck": "pck00011.tpc"}}, "scenario.pck"),
])
def test_bad_truth_settings_are_refused_in_one_line(tmp_path, capsys, extra, field_part):
    import tomllib  # noqa: F401  (the file below is TOML)

    lines = ['[scenario]\nname = "bad"\nbody = "mars"\n']
    base = {"site": {"lat_deg": 1.0}}
    for sec, vals in {**base, **extra}.items():
        if sec == "scenario":
            lines[0] += "".join(f"{k} = {_toml(v)}\n" for k, v in vals.items())
            continue
        lines.append(f"[{sec}]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in vals.items()))
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines))
    out = tmp_path / "out"
    assert main([str(path), "--backend", "inprocess", "--duration-s", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field_part in err[0], err
    assert not out.exists()  # refused before anything ran or was written


def _toml(v) -> str:
    return f'"{v}"' if isinstance(v, str) else repr(v)


def test_a_random_site_scenario_survives_the_round_trip_a_monte_carlo_worker_makes():
    """Workers rebuild the scenario from its values: the drawn site must be the same."""
    scn = load_scenario("mars_sites_ln100s_div10").with_overrides(seed=5)
    again = parse_scenario(scn.as_dict(), scn.name, scn.source)
    assert resolve(again)["vehicle"]["lat_rad"] == resolve(scn)["vehicle"]["lat_rad"]
    assert resolve(again)["vehicle"]["lon_rad"] == resolve(scn)["vehicle"]["lon_rad"]
