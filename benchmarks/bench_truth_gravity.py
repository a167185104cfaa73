"""Cost of the high-degree truth gravity, direct and through CachedGravity (issue 9), and the
omitted-field check.

Usage::

    python benchmarks/bench_truth_gravity.py             # timings and interpolation errors
    python benchmarks/bench_truth_gravity.py --omitted   # closed form vs grid average, GMM-3 5 vs 120
    python benchmarks/bench_truth_gravity.py --moon-frame   # IAU_MOON vs DE421 ME, 2000-2050 every 12 h

Timings are medians over many calls (time.perf_counter).  "moving" is a rover
driving 1 km at 1 m per call (a 0.1 m/s rover at 10 Hz moves 1 cm per call, so
this is 100x harder than a real traverse); its per-call cost includes every
grid-node evaluation on the way.  Errors are against direct evaluation of the
same model at the same points.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from sains.bodies import get_body
from sains.constants import ARCSEC, DEG
from sains.gravity import GravityModel, load_field
from sains.gravity_cache import CachedGravity
from sains.gravity_spectrum import (field_with_tail, make_tail, omitted_deflection_rms_rad,
                                    quadrature_omitted_deflection_rms_arcsec)


def _median_s(fn, n: int) -> float:
    fn()
    t = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        t[i] = time.perf_counter() - t0
    return float(np.median(t))


def _path(body, lat0, lon0, n, step_m):
    R = body.a_m
    return [(lat0 + 0.6 * k * step_m / R, lon0 + 0.8 * k * step_m / (R * math.cos(lat0)), -30.0 + 0.01 * k)
            for k in range(n)]


def timings() -> None:
    mars, moon = get_body("mars"), get_body("moon")
    gale = (-4.5 * DEG, 137.4 * DEG)
    cases = [
        ("GMM-3 degree 120", mars, load_field("gmm3"), gale),
        ("LP165P degree 165", moon, load_field("lp165p"), (0.67 * DEG, 23.47 * DEG)),
        ("GMM-3 + tail to 360 (seed 0)", mars, field_with_tail(load_field("gmm3"), make_tail("gmm3", 360, 0)), gale),
    ]
    print(f"{'model':32s} {'direct':>10s} {'stationary':>11s} {'moving':>10s} {'grid':>6s} "
          f"{'max err m/s^2':>14s} {'max err arcsec':>15s} {'model calls':>11s}")
    for name, body, fld, (lat, lon) in cases:
        model = GravityModel(body, fld)
        t_direct = _median_s(lambda: model.gravitation_l(lat, lon, -30.0), 200)
        cached = CachedGravity(model)
        t_stat = _median_s(lambda: cached.gravitation_l(lat, lon, -30.0), 2000)
        for spacing in (100.0, 500.0):
            path = _path(body, lat, lon, 1000, 1.0)
            c = CachedGravity(model, max_move_m=spacing)
            t0 = time.perf_counter()
            for p in path:
                c.gravitation_l(*p)
            t_move = (time.perf_counter() - t0) / len(path)
            calls = c.n_model_calls
            check = _path(body, lat, lon, 60, 170.0)  # a 10 km traverse for the errors
            c2 = CachedGravity(model, max_move_m=spacing)
            eg = ed = 0.0
            for p in check:
                eg = max(eg, float(np.abs(c2.gravitation_l(*p) - model.gravitation_l(*p)).max()))
                a, b = c2.deflection(*p), model.deflection(*p)
                ed = max(ed, abs(a[0] - b[0]), abs(a[1] - b[1]))
            print(f"{name:32s} {t_direct * 1e3:8.3f}ms {t_stat * 1e6:9.1f}us {t_move * 1e6:8.1f}us {spacing:5.0f}m "
                  f"{eg:14.2e} {ed:15.2e} {calls:11d}")


def omitted() -> None:
    mars = get_body("mars")
    fld = load_field("gmm3")
    lf, lt = 5, 120
    nlon = 2 * lt + 2
    t0 = time.perf_counter()
    n_as, e_as = quadrature_omitted_deflection_rms_arcsec(mars, "gmm3", lf, lt)
    o = omitted_deflection_rms_rad(fld, lf, lt)
    print(f"GMM-3 degree {lf} vs {lt}, Gauss-Legendre grid {lt + 1} x {nlon} on r = R_ref "
          f"({time.perf_counter() - t0:.0f} s)")
    print(f"  grid average (GravityModel.deflection): north {n_as:.2f}\"  east {e_as:.2f}\"  "
          f"total {math.hypot(n_as, e_as):.2f}\"")
    print(f"  closed form (degree variances):         north {o.north_rad / ARCSEC:.2f}\"  east "
          f"{o.east_rad / ARCSEC:.2f}\"  total {o.total_rad / ARCSEC:.2f}\"")


def moon_frame() -> None:
    from sains.orientation import MoonOrientationDE421
    from sains.rotation import load_rotation_model
    moon = MoonOrientationDE421()
    iau = load_rotation_model(301, "pck00008.tpc")
    days = np.arange(0.0, 50.0 * 365.25, 0.5)
    ang = np.array([np.linalg.norm(moon.offset_from_iau_m(iau, d * 86400.0)) for d in days]) / ARCSEC
    print(f"IAU_MOON (pck00008) vs MOON_ME_DE421, 2000-2050 every 12 h ({len(days)} epochs): "
          f"max {ang.max():.2f}\"  mean {ang.mean():.2f}\"  rms {np.sqrt(np.mean(ang ** 2)):.2f}\"")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--omitted", action="store_true", help="closed form vs grid average, GMM-3 5 vs 120")
    ap.add_argument("--moon-frame", action="store_true", help="IAU_MOON vs DE421 ME over 2000-2050")
    args = ap.parse_args()
    if args.omitted:
        omitted()
    elif args.moon_frame:
        moon_frame()
    else:
        timings()
