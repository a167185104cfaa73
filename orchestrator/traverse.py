"""``[[traverse.legs]]``: a scripted rover traverse, checked leg by leg, into the vehicle's leg ports.

A drive leg has ``heading_deg`` (clockwise from north), ``speed_mps`` (> 0, the horizontal
cruise speed) and either ``duration_s`` (driving time, the start and stop ramps included) or
``distance_m`` (horizontal); a stop leg has ``stop_s`` and, optionally, ``index = true`` (the IMU
indexes through the ``[vehicle]`` index schedule during the stop).  The ranges are the vehicle
ports' (:mod:`sains.blocks.vehicle`, ``leg_*``); the motion is :mod:`sains.traverse`'s.
"""

from __future__ import annotations

import math

from sains.errors import SainsInputError

__all__ = ["check_legs", "vehicle_values", "distance_table", "plot_vs_distance", "plot_study", "DRIVE_KEYS",
           "STOP_KEYS"]

DRIVE_KEYS = ("heading_deg", "speed_mps", "duration_s", "distance_m")
STOP_KEYS = ("stop_s", "index")


def _port(name: str):
    from sains.blocks.vehicle import Vehicle

    return next(p for p in Vehicle.PORTS if p.name == name)


def _number(where: str, v, lo: float, hi: float, unit: str, open_lo: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SainsInputError(where, v, "must be a finite number")
    v = float(v)
    if (v <= lo if open_lo else v < lo) or v > hi:
        raise SainsInputError(where, v, f"allowed range is {'(' if open_lo else '['}{lo:g}, {hi:g}] {unit}")
    return v


def check_legs(value) -> list[dict]:
    """The checked legs of ``[[traverse.legs]]`` (user units), or one clear error."""
    from sains.blocks.vehicle import LEGS_MAX

    where = "scenario traverse.legs"
    if not isinstance(value, list) or not value:
        raise SainsInputError(where, value, "must be a non-empty list of [[traverse.legs]] tables")
    if len(value) > LEGS_MAX:
        raise SainsInputError(where, f"{len(value)} legs", f"at most {LEGS_MAX} legs")
    speed_hi = _port("leg_speed_mps").max
    dur_hi = _port("leg_duration_s").max
    head_hi = math.degrees(_port("leg_heading_rad").max)
    out = []
    for k, leg in enumerate(value, 1):
        w = f"{where}[{k}]"
        if not isinstance(leg, dict):
            raise SainsInputError(w, leg, "must be a table (heading_deg, speed_mps, duration_s or distance_m; "
                                          "or stop_s and index)")
        known = STOP_KEYS if "stop_s" in leg else DRIVE_KEYS
        for key in leg:
            if key not in known:
                kind = "a stop leg (stop_s)" if "stop_s" in leg else "a drive leg"
                raise SainsInputError(f"{w}.{key}", leg[key], f"unknown key for {kind}; allowed keys are "
                                      + ", ".join(known))
        if "stop_s" in leg:
            index = leg.get("index", False)
            if not isinstance(index, bool):
                raise SainsInputError(f"{w}.index", index, "must be true or false")
            out.append({"stop_s": _number(f"{w}.stop_s", leg["stop_s"], 0.0, dur_hi, "s", open_lo=True),
                        "index": index})
            continue
        for key in ("heading_deg", "speed_mps"):
            if key not in leg:
                raise SainsInputError(f"{w}.{key}", None, "is required for a drive leg (a stop leg has stop_s)")
        if ("duration_s" in leg) == ("distance_m" in leg):
            raise SainsInputError(w, leg, "a drive leg needs exactly one of duration_s and distance_m")
        d = {"heading_deg": _number(f"{w}.heading_deg", leg["heading_deg"], -head_hi, head_hi, "deg"),
             "speed_mps": _number(f"{w}.speed_mps", leg["speed_mps"], 0.0, speed_hi, "m/s", open_lo=True)}
        if "duration_s" in leg:
            d["duration_s"] = _number(f"{w}.duration_s", leg["duration_s"], 0.0, dur_hi, "s", open_lo=True)
        else:
            d["distance_m"] = _number(f"{w}.distance_m", leg["distance_m"], 0.0, 1e7, "m", open_lo=True)
        out.append(d)
    return out


def vehicle_values(legs: list[dict], vehicle: dict, body_name: str) -> dict:
    """The vehicle's leg ports (SI) and its start attitude ``q_lc`` for checked ``legs``;
    ``vehicle`` holds its other resolved parameters (ramp, terrain, site, seed)."""
    from sains.attitude import quat_to_mat
    from sains.bodies import get_body
    from sains.blocks.vehicle import LEGS_MAX
    from sains.traverse import MAX_ABS_LAT_RAD, Leg, latitude_extent, start_attitude, terrain_from_params

    def get(name):
        return vehicle[name] if name in vehicle else _port(name).start

    ramp = get("ramp_s")
    rows = []
    for k, leg in enumerate(legs, 1):
        if "stop_s" in leg:
            rows.append(Leg(0.0, 0.0, leg["stop_s"], leg["index"]))
            continue
        v = leg["speed_mps"]
        dur = leg["duration_s"] if "duration_s" in leg else leg["distance_m"] / v + ramp
        if not dur > 2.0 * ramp:
            raise SainsInputError(f"scenario traverse.legs[{k}]", leg, f"is too short: a drive leg lasts more than "
                                  f"twice [vehicle] ramp_s ({2 * ramp:g} s) with its start and stop ramps")
        rows.append(Leg(math.radians(leg["heading_deg"]), v, dur, False))
    lo, hi = latitude_extent(get_body(body_name), get("lat_rad"), rows, ramp)
    if max(-lo, hi) > MAX_ABS_LAT_RAD:
        raise SainsInputError("scenario traverse.legs", f"latitudes {math.degrees(lo):.3f} to {math.degrees(hi):.3f} deg",
                              f"the traverse must stay within +-{math.degrees(MAX_ABS_LAT_RAD):g} deg latitude")
    pad = LEGS_MAX - len(rows)
    c = quat_to_mat(get("q_lc"))
    q = start_attitude(math.atan2(c[0, 1], c[1, 1]), terrain_from_params(get))
    return {"leg_count": len(rows),
            "leg_heading_rad": [r.heading_rad for r in rows] + [0.0] * pad,
            "leg_speed_mps": [r.speed_mps for r in rows] + [0.0] * pad,
            "leg_duration_s": [r.duration_s for r in rows] + [0.0] * pad,
            "leg_index": [r.index for r in rows] + [False] * pad,
            "q_lc": [float(x) for x in q]}


def distance_table(table: dict, marks_m) -> list[dict]:
    """Horizontal error and 1-sigma at the first record past each distance of ``marks_m``."""
    import numpy as np

    d = table["distance_true_m"]
    rows = []
    for m in marks_m:
        k = int(np.searchsorted(d, m))
        if k < len(d):
            rows.append({"distance_m": float(d[k]), "time_s": float(table["time_s"][k]),
                         "error_horizontal_m": float(table["error_horizontal_m"][k]),
                         "sigma_horizontal_m": float(table["sigma_horizontal_m"][k])})
    return rows


def plot_vs_distance(path, table: dict, title: str) -> None:
    """Horizontal error and its 1-sigma against the distance driven (and the error in % of it)."""
    import numpy as np

    from .results import new_figure, save_figure

    d = table["distance_true_m"]
    fig = new_figure((8, 6))
    ax, ax2 = fig.subplots(2, 1, sharex=True)
    ax.plot(d, table["error_horizontal_m"], "C0", lw=1.0, label="horizontal error")
    ax.plot(d, table["sigma_horizontal_m"], "C3--", lw=1.0, label="1-sigma (horizontal)")
    ax.set_ylabel("m")
    ax.legend(loc="upper left")
    ax.grid(True, alpha=0.3)
    with np.errstate(divide="ignore", invalid="ignore"):
        ax2.plot(d, np.where(d > 1.0, 100.0 * table["error_horizontal_m"] / d, np.nan), "C0", lw=1.0)
    ax2.set_ylabel("error (% of distance)")
    ax2.set_xlabel("distance driven (m)")
    ax2.grid(True, alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def plot_study(path, tables: dict, title: str) -> None:
    """Horizontal error (solid) and 1-sigma (dashed) against the distance driven for several runs of
    one traverse (``{label: table}``, e.g. with stars and dead reckoning), and 3-sigma of the first."""
    import numpy as np

    from .results import new_figure, save_figure

    fig = new_figure((8, 6))
    ax, ax2 = fig.subplots(2, 1, sharex=True)
    lo, hi = math.inf, 0.0  # the range while driving (the start's 10 km prior would squash the rest)
    for k, (label, t) in enumerate(tables.items()):
        d = np.asarray(t["distance_true_m"], dtype=float)
        e, s = np.asarray(t["error_horizontal_m"], dtype=float), np.asarray(t["sigma_horizontal_m"], dtype=float)
        drive = (d > 1.0) & (e > 0.0)
        if drive.any():
            lo, hi = min(lo, float(e[drive].min())), max(hi, float(e[drive].max()), float(s[drive].max()))
        ax.plot(d, e, f"C{k}", lw=1.0, label=f"{label}: horizontal error")
        ax.plot(d, s, f"C{k}--", lw=1.0, label=f"{label}: 1-sigma")
        with np.errstate(divide="ignore", invalid="ignore"):
            ax2.plot(d, np.where(d > 1.0, 100.0 * e / d, np.nan), f"C{k}", lw=1.0, label=label)
    ax.set_yscale("log")
    if hi > 0.0:
        ax.set_ylim(0.5 * lo, 2.0 * hi)
    ax.set_ylabel("m")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax2.set_yscale("log")
    ax2.set_ylabel("error (% of distance)")
    ax2.set_xlabel("distance driven (m)")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(loc="upper right", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)
