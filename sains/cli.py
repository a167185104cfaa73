"""The ``sains`` command: almanac, gravity and frames at the command line.

Every user error prints one line naming the field, the value and what is
allowed, and exits with status 2 (no traceback).  JSON keys carry units.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from .argtypes import EXIT_USAGE, OneLineParser, finite_float, integer
from .errors import SainsInputError, check_range



_Parser = OneLineParser
_float = finite_float
_int = integer


def _site_args(p: argparse.ArgumentParser, need_site: bool = True) -> None:
    p.add_argument("--body", required=True, help="mars or moon")
    p.add_argument("--pck", default="pck00008.tpc",
                   help="NAIF text PCK with the rotation model: pck00008.tpc (IAU 2000, default), "
                        "pck00010.tpc (IAU 2009), pck00011.tpc (IAU 2015) or a path")
    if need_site:
        p.add_argument("--lat-deg", type=_float("lat-deg"), required=True, help="planetodetic latitude, degrees")
        p.add_argument("--lon-deg", type=_float("lon-deg"), required=True, help="east longitude, degrees")
        p.add_argument("--h-m", type=_float("h-m"), default=0.0, help="height above the ellipsoid, m (default 0)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="sains", description="Stellar-aided inertial navigation for the Moon and Mars: "
                                          "the planetary environment and the star almanac.")
    sub = p.add_subparsers(dest="command", metavar="{almanac,gravity,frames}", parser_class=_Parser)
    a = sub.add_parser("almanac", help="apparent star directions in the planet-fixed frame at a site",
                       description="The Arenautical Almanac: apparent unit vectors of the stars in the "
                                   "planet-fixed frame for an observer at a surface site (Hipparcos 2; proper "
                                   "motion, parallax, light deflection, annual and diurnal aberration).")
    _site_args(a)
    a.add_argument("--utc", required=True, help="epoch, ISO 8601 UTC, e.g. 2030-01-01T00:00:00")
    a.add_argument("--mag-max", type=_float("mag-max"), default=4.0,
                   help="faintest Hipparcos Hp magnitude listed (default 4)")
    a.add_argument("--hip", type=_int("hip"), action="append", default=None,
                   help="list only this HIP number (repeatable); shown above the horizon or not")
    g = sub.add_parser("gravity", help="gravity vector and deflection of the vertical at a site",
                       description="Gravity (mass attraction + centrifugal) in east-north-up, its magnitude, and "
                                   "the deflection of the vertical from the ellipsoid normal.")
    _site_args(g)
    g.add_argument("--degree", type=_int("degree"), default=5, help="spherical-harmonic degree and order (default 5)")
    g.add_argument("--field", default=None,
                   help="gmm3 (Mars), grgm1200l or lp165p (Moon), normal (Somigliana), or a file path "
                        "(default: the body's field, GMM-3 or GRGM1200L)")
    f = sub.add_parser("frames", help="J2000 to planet-fixed rotation, pole and prime meridian at an epoch",
                       description="The IAU rotation model at an epoch: the J2000-to-planet-fixed rotation "
                                   "matrix, the pole's right ascension and declination and the angle W.")
    _site_args(f, need_site=False)
    f.add_argument("--utc", required=True, help="epoch, ISO 8601 UTC")
    return p


def _check_site(args) -> tuple[float, float, float]:
    lat = check_range("lat-deg", args.lat_deg, -90.0, 90.0)
    lon = check_range("lon-deg", args.lon_deg, -360.0, 360.0)
    return math.radians(lat), math.radians(lon), args.h_m


def cmd_almanac(args) -> int:
    import numpy as np

    from .almanac import Almanac
    from .bodies import get_body
    from .timescales import utc_to_tdb_s

    body = get_body(args.body, args.pck)
    lat, lon, h = _check_site(args)
    t = utc_to_tdb_s(args.utc)
    alm = Almanac(body, mag_max=args.mag_max)
    res = alm.stars_pf(t, lat, lon, h, hip=args.hip)
    order = np.arange(len(res.hip)) if args.hip else np.argsort(res.mag, kind="stable")
    rows = [{
        "hip": int(res.hip[k]),
        "mag": round(float(res.mag[k]), 4),
        "s_pf": [float(x) for x in res.s_m[k]],
        "azimuth_deg": float(np.degrees(res.azimuth_rad[k])),
        "elevation_deg": float(np.degrees(res.elevation_rad[k])),
    } for k in order]
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    sun = alm.sun_pf(t, lat, lon, h)
    print(f"# {body.name} almanac at {args.utc} UTC (TDB {t:.3f} s past J2000), site {args.lat_deg:g} N "
          f"{args.lon_deg:g} E {h:g} m")
    print(f"# rotation model: {body.model}; catalogue: Hipparcos 2 (Hp magnitudes); ephemeris DE421")
    print(f"# Sun: azimuth {math.degrees(sun.azimuth_rad):.3f} deg, elevation {math.degrees(sun.elevation_rad):.3f} deg")
    print(f"{'HIP':>7} {'Hp':>6} {'az_deg':>10} {'el_deg':>10}   s_pf (planet-fixed unit vector)")
    for r in rows:
        s = r["s_pf"]
        print(f"{r['hip']:>7d} {r['mag']:>6.2f} {r['azimuth_deg']:>10.5f} {r['elevation_deg']:>10.5f}   "
              f"[{s[0]: .12f}, {s[1]: .12f}, {s[2]: .12f}]")
    print(f"# {len(rows)} stars")
    return 0


def cmd_gravity(args) -> int:
    from .bodies import get_body
    from .gravity import gravity_at

    body = get_body(args.body, args.pck)
    lat, lon, h = _check_site(args)
    res = gravity_at(body, lat, lon, h, args.degree, field=args.field)
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    g = res["gravity_l_mps2"]
    print(f"# {body.name} gravity at {args.lat_deg:g} N {args.lon_deg:g} E {h:g} m, "
          f"field {res['field']} degree {res['degree']}")
    print(f"gravity ENU (m/s^2):       [{g[0]: .9e}, {g[1]: .9e}, {g[2]: .9e}]")
    print(f"magnitude (m/s^2):          {res['magnitude_mps2']:.9f}")
    print(f"deflection north (arcsec):  {res['deflection_north_arcsec']:.4f}")
    print(f"deflection east (arcsec):   {res['deflection_east_arcsec']:.4f}")
    return 0


def cmd_frames(args) -> int:
    from .bodies import get_body
    from .timescales import utc_to_tdb_s

    body = get_body(args.body, args.pck)
    t = utc_to_tdb_s(args.utc)
    mat = body.rotation.mat_mj(t)
    ra, dec, w = body.rotation.pole_and_w_deg(t)
    _, omega = body.rotation.mat_mj_and_omega(t)
    out = {
        "body": body.name, "utc": args.utc, "t_tdb_s": t, "rotation_model": body.model, "pck": body.rotation.source,
        "mat_pf_j2000": [[float(x) for x in row] for row in mat],
        "pole_ra_deg": ra, "pole_dec_deg": dec, "w_deg": w,
        "omega_pf_radps": [float(x) for x in omega],
    }
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"# {body.name} at {args.utc} UTC (TDB {t:.3f} s past J2000); {body.model}")
    print("rotation J2000 -> planet-fixed (x_pf = M x_j2000):")
    for row in mat:
        print("  [" + ", ".join(f"{x: .15f}" for x in row) + "]")
    print(f"pole RA (deg):  {ra:.9f}")
    print(f"pole Dec (deg): {dec:.9f}")
    print(f"W (deg):        {w:.9f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return EXIT_USAGE
    try:
        return {"almanac": cmd_almanac, "gravity": cmd_gravity, "frames": cmd_frames}[args.command](args)
    except SainsInputError as exc:
        print(f"sains {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
