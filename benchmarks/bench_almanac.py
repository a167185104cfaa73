"""Timings of the Arenautical Almanac (sains.almanac).

Run:  python benchmarks/bench_almanac.py [--repeat N]

Prints: catalogue cold build (parse hip2.dat, write the cache) and load from
the cache; Almanac construction; the almanac of all stars to Hp 6 at one
epoch (median); the few-star fast path used by the navigation filter
(8 stars); sun_pf; the coarse directions.  Per-call times are medians (the
minimum is shown too for the microsecond paths: on a shared VM the median
carries scheduler noise).  Targets: almanac <= 50 ms,
catalogue from cache <= 1 s, fast path < 300 us.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings

warnings.filterwarnings("ignore", message=".*finals2000A.all has expired.*", category=RuntimeWarning)

from sains.almanac import Almanac, load_catalogue  # noqa: E402
from sains.bodies import get_body  # noqa: E402
from sains.geodesy import geodetic_to_pf  # noqa: E402
from sains.timescales import utc_to_tdb_s  # noqa: E402

FAST_HIP = [32349, 30438, 69673, 71683, 91262, 24436, 37279, 24608]  # eight bright stars


def per_call_s(fn, repeat: int, number: int = 1) -> tuple[float, float]:
    """Median and minimum over ``repeat`` runs of the time per call (each run ``number`` calls)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times), min(times)


def median_s(fn, repeat: int, number: int = 1) -> float:
    return per_call_s(fn, repeat, number)[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        load_catalogue(cache_dir=tmp)
        cold = time.perf_counter() - t0
        warm = median_s(lambda: load_catalogue(cache_dir=tmp), 10)
    t0 = time.perf_counter()
    cat = load_catalogue()  # the user's cache (built if absent)
    first_default = time.perf_counter() - t0
    print(f"catalogue: cold build {cold * 1e3:8.1f} ms, from cache {warm * 1e3:6.1f} ms "
          f"(default cache dir, first call in this process {first_default * 1e3:.1f} ms), {len(cat)} stars")

    t_tdb_s = utc_to_tdb_s("2030-01-01T00:00:00")
    lat, lon, h = 0.3, 1.2, -2000.0
    for name in ("mars", "moon"):
        body = get_body(name)
        t0 = time.perf_counter()
        alm = Almanac(body, cat, mag_max=6.0)
        build = time.perf_counter() - t0
        k = [0]

        def next_t() -> float:  # a new epoch each call, so nothing is reused between calls
            k[0] += 1
            return t_tdb_s + 2.0 * k[0]

        res = alm.stars_pf(next_t(), lat, lon, h)
        full = median_s(lambda: alm.stars_pf(next_t(), lat, lon, h, above_horizon=False), args.repeat)
        above = median_s(lambda: alm.stars_pf(next_t(), lat, lon, h), args.repeat)
        r_m = geodetic_to_pf(body, lat, lon, h)
        idx = alm.index_of(FAST_HIP)
        fast_idx = per_call_s(lambda: alm.star_directions_pf(next_t(), r_m, index=idx), args.repeat, 200)
        fast_hip = per_call_s(lambda: alm.star_directions_pf(next_t(), r_m, FAST_HIP), args.repeat, 200)
        sun = per_call_s(lambda: alm.sun_pf(next_t(), lat, lon, h), args.repeat, 200)
        coarse = median_s(lambda: alm.coarse_pf(next_t()), args.repeat, 20)
        print(f"{name}: Almanac() {build * 1e3:.1f} ms; {alm.n_stars} stars Hp <= 6 "
              f"({len(res.hip)} above the horizon)")
        print(f"  stars_pf, all {alm.n_stars} stars      {full * 1e3:8.2f} ms (median)")
        print(f"  stars_pf, above the horizon     {above * 1e3:8.2f} ms")
        print(f"  star_directions_pf, 8 stars     {fast_idx[0] * 1e6:8.1f} us (index=; min "
              f"{fast_idx[1] * 1e6:.1f}), {fast_hip[0] * 1e6:.1f} us (HIP numbers; min {fast_hip[1] * 1e6:.1f})")
        print(f"  sun_pf                          {sun[0] * 1e6:8.1f} us (min {sun[1] * 1e6:.1f})")
        print(f"  coarse_pf, all {alm.n_stars} stars     {coarse * 1e6:8.1f} us")


if __name__ == "__main__":
    main()
