"""Timing of sains.gravity, and the two studies quoted in its docstring.

Usage::

    python benchmarks/bench_gravity.py              # timings
    python benchmarks/bench_gravity.py --pa-bound   # lunar PA->ME residual on the deflection
    python benchmarks/bench_gravity.py --table      # deflection-of-the-vertical table

Timings are medians over many calls on one point (time.perf_counter).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import numpy as np

from sains import gravity as G
from sains.bodies import get_body
from sains.constants import DEG

MARS_SITES = [  # name, planetodetic lat deg, east lon deg
    ("0N 0E", 0.0, 0.0), ("Olympus Mons", 18.65, 226.2), ("Hellas", -42.4, 70.5),
    ("Gale", -4.5, 137.4), ("Jezero", 18.4, 77.5), ("60N 0E", 60.0, 0.0),
]
MOON_SITES = [
    ("0N 0E", 0.0, 0.0), ("Apollo 11", 0.67, 23.47), ("Mare Imbrium", 32.8, 344.4),
    ("Tycho", -43.3, 348.8), ("85S 0E", -85.0, 0.0), ("far side 0N 180E", 0.0, 180.0),
]


def _median_s(fn, n: int) -> float:
    fn()
    times = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times))


def timings() -> None:
    mars, moon = get_body("mars"), get_body("moon")
    print("field load (cold = parse the file; warm = cached):")
    for key in ("gmm3", "grgm1200l", "lp165p"):
        G._parse_file_cached.cache_clear()
        G._load_field_cached.cache_clear()
        t0 = time.perf_counter()
        G.load_field(key)
        cold = time.perf_counter() - t0
        warm = _median_s(lambda: G.load_field(key), 200)
        print(f"  {key:10s} cold {cold * 1e3:8.1f} ms   warm {warm * 1e6:8.1f} us")
    print("gravitation_pf(field, r_m, degree), one point, median:")
    for key, degree_list, r in (("gmm3", (5, 20, 80, 120), [2.0e6, 1.5e6, 2.2e6]),
                                ("lp165p", (5, 20, 80, 165), [1.0e6, 0.8e6, 1.2e6])):
        field = G.load_field(key)
        for d in degree_list:
            t = _median_s(lambda: G.gravitation_pf(field, r, d), 300 if d > 80 else 1000)
            print(f"  {key:10s} degree {d:4d}: {t * 1e6:8.1f} us")
    print("GravityModel.gravitation_l(lat, lon, h), median:")
    for body, key, degree_list in ((mars, "gmm3", (5, 20, 80)), (moon, "lp165p", (5, 20, 80, 165)),
                                   (moon, "grgm1200l", (5, 20))):
        for d in degree_list:
            model = G.GravityModel(body, key, d)
            t = _median_s(lambda: model.gravitation_l(0.3, 1.0, 100.0), 300 if d > 80 else 2000)
            print(f"  {body.name:4s} {key:10s} degree {d:4d}: {t * 1e6:8.1f} us")
    model = G.GravityModel(mars, "normal")
    t = _median_s(lambda: model.gravity_l(0.3, 1.0, 100.0), 5000)
    print(f"  mars normal (Somigliana):       {t * 1e6:8.1f} us")


def pa_bound(seed: int = 20240611, n_random: int = 500) -> None:
    """Deflection change when the lunar PA realization changes (DE421 -> DE430, DE403, none).

    At the ten named sites, and at ``n_random`` sites uniform on the sphere
    (numpy default_rng(seed)), h = 0.
    """
    moon = get_body("moon")
    sites = MOON_SITES + [("60N 90E", 60.0, 90.0), ("30S 120E", -30.0, 120.0),
                          ("45N 250E", 45.0, 250.0), ("70S 200E", -70.0, 200.0)]
    rng = np.random.default_rng(seed)
    lat_r = np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, n_random)))
    lon_r = rng.uniform(0.0, 360.0, n_random)
    random_sites = [(f"r{i}", float(a), float(b)) for i, (a, b) in enumerate(zip(lat_r, lon_r))]
    print(f"random sites: numpy default_rng({seed}), {n_random} points uniform on the sphere")
    for key, degree in (("lp165p", 165), ("grgm1200l", 20)):
        base = G.load_field(key)
        model = G.GravityModel(moon, base, degree)
        ref = {name: model.deflection(lat * DEG, lon * DEG, 0.0) for name, lat, lon in sites + random_sites}
        print(f"{key} degree {degree}: |change| of xi, eta in arcsec "
              f"(max at {len(sites)} named sites; max and rms at the random sites)")
        # An extra 0.0051 deg (18.4") about z or x on top of DE421: the peak IAU_MOON - ME_DE421
        # difference that NAIF quotes in moon_080317.tf (2000-2020).
        extra = 0.0051 * 3600.0
        tilted = {"+18.4\" z": replace(base, mat_mf=G.mat_me_pa((extra, 0.0, 0.0)) @ base.mat_mf),
                  "+18.4\" x": replace(base, mat_mf=G.mat_me_pa((0.0, 0.0, extra)) @ base.mat_mf)}
        for other in ("DE430", "DE403", "none", "+18.4\" z", "+18.4\" x"):
            fld = tilted[other] if other in tilted else G.with_pa_to_me(base, other)
            m2 = G.GravityModel(moon, fld, degree)
            d_named, d_rand = [], []
            for group, out in ((sites, d_named), (random_sites, d_rand)):
                for name, lat, lon in group:
                    xi, eta = m2.deflection(lat * DEG, lon * DEG, 0.0)
                    out += [xi - ref[name][0], eta - ref[name][1]]
            angle = _angle_arcsec(G.mat_me_pa() @ fld.mat_mf.T)
            d_rand = np.abs(d_rand)
            print(f"   DE421 -> {other:9s} (frames differ by {angle:7.3f}\"): named max {max(map(abs, d_named)):7.4f}"
                  f"   random max {d_rand.max():7.4f}  rms {np.sqrt(np.mean(d_rand**2)):7.4f}")


def _angle_arcsec(mat: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(mat) - 1.0) / 2.0)))) * 3600.0


def table() -> None:
    """Deflection of the vertical on the ellipsoid (h = 0), low degree against high degree."""
    mars, moon = get_body("mars"), get_body("moon")
    rows = [(mars, "gmm3", MARS_SITES, (5, 80)), (moon, "lp165p", MOON_SITES, (5, 165)),
            (moon, "grgm1200l", MOON_SITES, (5, 20))]
    for body, key, sites, (lo, hi) in rows:
        m_lo, m_hi = G.GravityModel(body, key, lo), G.GravityModel(body, key, hi)
        print(f"\n{body.name} {key}: deflection (xi north, eta east) in arcsec at h = 0")
        print(f"  {'site':18s} {'lat':>7s} {'lon':>7s} | {'xi d' + str(lo):>9s} {'eta d' + str(lo):>9s} | "
              f"{'xi d' + str(hi):>9s} {'eta d' + str(hi):>9s} | {'|g| d' + str(hi) + ' m/s^2':>14s}")
        for name, lat, lon in sites:
            a = m_lo.deflection(lat * DEG, lon * DEG, 0.0)
            b = m_hi.deflection(lat * DEG, lon * DEG, 0.0)
            g = np.linalg.norm(m_hi.gravity_l(lat * DEG, lon * DEG, 0.0))
            print(f"  {name:18s} {lat:7.2f} {lon:7.2f} | {a[0]:9.2f} {a[1]:9.2f} | {b[0]:9.2f} {b[1]:9.2f} | "
                  f"{g:14.6f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pa-bound", action="store_true", help="lunar PA->ME residual study")
    ap.add_argument("--table", action="store_true", help="deflection-of-the-vertical table")
    args = ap.parse_args()
    if args.pa_bound:
        pa_bound()
    if args.table:
        table()
    if not (args.pa_bound or args.table):
        timings()


if __name__ == "__main__":
    main()
