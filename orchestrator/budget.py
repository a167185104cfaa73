"""The position error budget (the paper's Tables 3 and 4) by linear covariance analysis.

    orchestrate budget SCENARIO [--out DIR] [--duration-s T] [--seed N]

As in the paper, the filter is run once (in-process) and its operation
sequence is stored: every covariance propagation's ``Phi``, continuous
process-noise diagonal ``Qc`` and ``dt``, and every accepted update's ``H``,
``R`` and the gain ``K`` actually used, in order (rejected measurements are
not applied, so they are not stored).  Each error source is then propagated
alone through that stored-gain filter,

    P- = Phi P+ Phi^T + Qd,   Qd = (Phi Qc Phi^T + Qc) dt / 2
    P+ = (I - K H) P- (I - K H)^T + K R K^T,

starting from the source's part of ``P0`` (``P0 = T D T^T`` with ``D``
diagonal, so the part of source ``s`` is ``T D_s T^T``), its part of ``Qc``,
or its part of ``R``.  The recursion is linear in ``(P0, Qc, R)`` jointly, so
the rows sum to the filter's own final covariance (to rounding): that is the
check.  The paper's Table 3 sums to within 11% of its total; here the
difference is ~1e-13 relative.

Rows: the velocity and attitude white noise (Q), the instrument-error random
walks (their own row, ``Q_e``: the small process noise the filter gives its
constant parameters), the star noise R_s (camera noise and almanac term), the
altimeter R_h, the zero-velocity and speed updates R_v, the six IMU
instrument errors and three star-sensor errors (their parts of ``P0``), the
initial position, velocity and attitude errors, and the truth-minus-filter
gravity model.  The last is not in the filter's covariance: when ``[gravity]``
truth and filter differ, ``delta g = g_truth - g_filter`` along the
trajectory forces the same stored-gain error dynamics as a deterministic
error ``e- = Phi e+ + (Phi + I)/2 B delta g dt``, ``e+ = (I - K H) e-``, and
its square is the row's variance.  It is reported beside, not inside, the
sum that is checked against the filter's total.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from sains.errors import SainsInputError

__all__ = ["run_budget", "cmd_budget", "compute_budget", "record_run", "analyse", "PAPER_TABLE3", "PAPER_TABLE4",
           "SOURCES", "budget_blocks", "budget_markdown", "render_markdown", "render_html"]

#: the paper's Table 3 (Mars, LN-100S, 1000 s): variances lat rad^2, lon rad^2, h m^2
PAPER_TABLE3 = {
    "Q": (2.7169e-11, 1.2151e-10, 1.8394e-4),
    "R_s": (8.1780e-10, 8.0183e-10, 3.4554e-6),
    "R_h": (8.7556e-13, 4.7900e-12, 7.0243e-4),
    "IMU": (1.0388e-11, 1.4292e-11, 1.2419e-7),
    "Sum": (8.5631e-10, 9.4251e-10, 8.9002e-4),
    "Total": (9.5905e-10, 1.0425e-9, 8.8977e-4),  # printed "1.0425e x 10^-9"
}
#: the paper's Table 4: percentages of the total, lat, lon, h
PAPER_TABLE4 = {
    "Q": (2.8, 11.7, 20.7),
    "R_s": (85.3, 76.9, 0.4),
    "R_h": (0.1, 0.5, 78.9),
    "IMU": (1.1, 1.4, 0.0),
}

# error-state slices (sains.ekf.IDX), spelled out to keep the table below readable
_POS, _VEL, _ATT = slice(0, 3), slice(3, 6), slice(6, 9)
_I = {"ba": slice(9, 12), "bg": slice(12, 15), "bs": slice(15, 18), "xa": slice(18, 21), "xg": slice(21, 24),
      "xs": slice(24, 27), "na": slice(27, 33), "ng": slice(33, 39), "ns": slice(39, 45)}

#: (key, label, paper group, kind, what): kind "p0" -> slice of D; "q" -> slice of Qc; "r" -> update kinds
SOURCES = (
    ("q_vel", "Q: velocity white noise (accelerometer)", "Q", "q", _VEL),
    ("q_att", "Q: attitude white noise (gyro)", "Q", "q", _ATT),
    ("q_instr", "Q_e: instrument-error random walks", "Q", "q", slice(9, 45)),
    ("r_star", "R_s: star measurement noise (camera + almanac)", "R_s", "r", ("star",)),
    ("r_alt", "R_h: altimeter noise", "R_h", "r", ("alt",)),
    ("r_vel", "R_v: zero-velocity and speed updates", "R_v", "r", ("zupt", "speed")),
    ("imu_ba", "IMU: accelerometer bias", "IMU", "p0", _I["ba"]),
    ("imu_bg", "IMU: gyro bias", "IMU", "p0", _I["bg"]),
    ("imu_xa", "IMU: accelerometer scale factor", "IMU", "p0", _I["xa"]),
    ("imu_xg", "IMU: gyro scale factor", "IMU", "p0", _I["xg"]),
    ("imu_na", "IMU: accelerometer non-orthogonality", "IMU", "p0", _I["na"]),
    ("imu_ng", "IMU: gyro non-orthogonality", "IMU", "p0", _I["ng"]),
    ("star_bs", "Star sensor: bias", "star sensor", "p0", _I["bs"]),
    ("star_xs", "Star sensor: scale factor", "star sensor", "p0", _I["xs"]),
    ("star_ns", "Star sensor: non-orthogonality", "star sensor", "p0", _I["ns"]),
    ("ic_pos", "Initial position error", "initial conditions", "p0", _POS),
    ("ic_vel", "Initial velocity error", "initial conditions", "p0", _VEL),
    ("ic_att", "Initial attitude error", "initial conditions", "p0", _ATT),
)
#: the deterministic, unmodelled row (not part of the filter's covariance)
GRAVITY_ROW = ("gravity", "Gravity model: truth minus filter (deterministic, unmodelled)", "gravity")
_KINDS = ("star", "alt", "zupt", "speed")


# -- the run ------------------------------------------------------------------------------------------
def _load(scenario):
    from .scenario import Scenario, load_scenario

    return scenario if isinstance(scenario, Scenario) else load_scenario(str(scenario))


def record_run(scn) -> dict:
    """Run ``scn`` in-process with the filter's recorder on; the operations and what the analysis needs."""
    from .master import terminating
    from .run import ScenarioRun

    if scn["components"]:
        name = next(iter(scn["components"]))
        raise SainsInputError(f"scenario components.{name}", scn["components"][name],
                              "the error budget runs the in-process filter; remove the component swap")
    run = ScenarioRun(scn, None, backend="inprocess", write=False, plot=False)
    try:
        with terminating(run.adapters):
            run.start()
            if run.status.error is not None:
                raise SainsInputError("scenario", scn.name, f"failed to initialise: {run.status.error}")
            blk = run.adapters["ekf"].block
            f = blk.filter
            lat0, h0 = float(blk.param("lat0_rad")), float(blk.param("h0_m"))
            T = f.initial_transform(lat0)
            D = f.initial_sigmas(lat0, h0) ** 2
            P0 = (T * D) @ T.T
            if not np.allclose(P0, f.P, rtol=1e-12, atol=0.0):  # the block's P0 must be T D T^T
                raise RuntimeError("the filter's initial covariance is not initial_transform diag(sigma^2) T^T")
            P0 = f.P.copy()
            ops: list = []
            f.recorder = ops
            run.advance()
    finally:
        if "ekf" in run.adapters:
            run.adapters["ekf"].block.filter.recorder = None
    res = run.finish()
    if res.summary["error"] is not None:
        e = res.summary["error"]
        raise SainsInputError("scenario", scn.name, f"run stopped at t = {res.summary['duration_s']:g} s: "
                              f"component {e['component']}: {e['message']}")
    return {"ops": ops, "T": T, "D": D, "P0": P0, "P_final": f.P.copy(), "filter": f,
            "gravity_truth": run.adapters["vehicle"].block.gravity, "gravity_filter": f.gravity,
            "summary": res.summary, "lat0_rad": lat0, "h0_m": h0, "t_final_s": float(f.t_nav_s)}


# -- the linear covariance analysis ---------------------------------------------------------------
def analyse(rec: dict) -> dict:
    """Propagate each source alone through the stored-gain filter.

    Returns ``{"P": (n_sources, 45, 45) final covariances in SOURCES order, "P_details": {...},
    "e_gravity": (45,) deterministic error, "n_prop", "n_update"}``.
    """
    n = 45
    ops = rec["ops"]
    T, D = rec["T"], rec["D"]
    f = rec["filter"]
    star_noise_var = f.cfg.star_noise_sigma_rad ** 2
    # sources: the 18 rows, then two details (the R_s split into camera noise and almanac)
    keys = [s[0] for s in SOURCES] + ["r_star_camera", "r_star_almanac"]
    S = len(keys)
    P = np.zeros((S, n, n))
    q_masks: list[tuple[int, np.ndarray]] = []
    r_of_kind: dict[str, int] = {}
    for j, (key, _, _, kind, what) in enumerate(SOURCES):
        if kind == "p0":
            Ds = np.zeros(n)
            Ds[what] = D[what]
            P[j] = (T * Ds) @ T.T
        elif kind == "q":
            q_masks.append((j, np.zeros(n, dtype=bool)))
            q_masks[-1][1][what] = True
        else:
            for k in what:
                r_of_kind[k] = j
    j_cam, j_alm = S - 2, S - 1
    gt, gf = rec["gravity_truth"], rec["gravity_filter"]
    same_gravity = gt.describe() == gf.describe()
    e = np.zeros(n)
    eye = np.eye(n)
    n_prop = n_upd = 0
    for op in ops:
        if op[0] == "propagate":
            _, phi, qc, dt, _t, (lat, lon, h) = op
            P = phi @ P @ phi.T
            for j, mask in q_masks:
                qs = np.where(mask, qc, 0.0)
                P[j] += 0.5 * ((phi * qs) @ phi.T + np.diag(qs)) * dt
            e = phi @ e
            if not same_gravity:
                dg = np.asarray(gt.gravitation_l(lat, lon, h), dtype=float) - np.asarray(
                    gf.gravitation_l(lat, lon, h), dtype=float)
                e += 0.5 * ((phi[:, 3:6] @ dg) + eye[:, 3:6] @ dg) * dt
            n_prop += 1
        elif op[0] == "update":
            _, kind, H, R, K = op
            if kind not in r_of_kind:
                raise RuntimeError(f"update of unknown kind {kind!r} in the filter's recording")
            HP = H @ P                         # (S, m, n)
            KHP = K @ HP                       # (S, n, n)
            P = P - KHP - KHP.transpose(0, 2, 1) + K @ (HP @ H.T) @ K.T  # (I-KH) P (I-KH)^T
            KRK = K @ R @ K.T
            P[r_of_kind[kind]] += KRK
            if kind == "star":
                Kc = star_noise_var * (K @ K.T)
                P[j_cam] += Kc
                P[j_alm] += KRK - Kc
            P = 0.5 * (P + P.transpose(0, 2, 1))
            e = e - K @ (H @ e)
            n_upd += 1
        else:
            raise RuntimeError(f"unknown operation {op[0]!r} in the filter's recording")
    return {"P": P[:len(SOURCES)], "P_details": {"r_star_camera": P[j_cam], "r_star_almanac": P[j_alm]},
            "e_gravity": e, "same_gravity": same_gravity, "n_prop": n_prop, "n_update": n_upd}


# -- outputs ---------------------------------------------------------------------------------------
def _pos_vars(M: np.ndarray) -> dict:
    return {"var_lat_rad2": float(M[0, 0]), "var_lon_rad2": float(M[1, 1]), "var_h_m2": float(M[2, 2])}


_VKEYS = ("var_lat_rad2", "var_lon_rad2", "var_h_m2")
_PKEYS = ("pct_lat", "pct_lon", "pct_h")


def _row(key: str, label: str, group: str, v: dict, total: dict, modelled: bool, radii) -> dict:
    out = {"source": label, "key": key, "group": group, "modelled": modelled, **v}
    for vk, pk in zip(_VKEYS, _PKEYS):
        out[pk] = 100.0 * v[vk] / total[vk] if total[vk] > 0 else float("nan")
    rn, re = radii
    out["sigma_north_m"] = math.sqrt(max(v["var_lat_rad2"], 0.0)) * rn
    out["sigma_east_m"] = math.sqrt(max(v["var_lon_rad2"], 0.0)) * re
    out["sigma_up_m"] = math.sqrt(max(v["var_h_m2"], 0.0))
    return out


def compute_budget(scn) -> dict:
    """Run, record and analyse ``scn``; the budget as a dict (what budget.json holds)."""
    from sains.geodesy import radii_of_curvature

    from .results import versions

    t0 = time.perf_counter()
    rec = record_run(scn)
    t_run = time.perf_counter() - t0
    t1 = time.perf_counter()
    an = analyse(rec)
    t_an = time.perf_counter() - t1
    f = rec["filter"]
    lat, h = f.nav.lat_rad, f.nav.h_m
    rm, rp = radii_of_curvature(f.body, lat)
    radii = (rm + h, (rp + h) * math.cos(lat))
    total = _pos_vars(rec["P_final"])
    rows = [_row(key, label, group, _pos_vars(an["P"][j]), total, True, radii)
            for j, (key, label, group, _, _) in enumerate(SOURCES)]
    eg = an["e_gravity"]
    grav = _row(GRAVITY_ROW[0], GRAVITY_ROW[1], GRAVITY_ROW[2],
                {"var_lat_rad2": float(eg[0] ** 2), "var_lon_rad2": float(eg[1] ** 2), "var_h_m2": float(eg[2] ** 2)},
                total, False, radii)
    grav["deterministic_error"] = {"d_lat_rad": float(eg[0]), "d_lon_rad": float(eg[1]), "d_h_m": float(eg[2]),
                                   "north_m": float(eg[0] * radii[0]), "east_m": float(eg[1] * radii[1])}
    rows.append(grav)
    P_sum = an["P"].sum(axis=0)
    ssum = _pos_vars(P_sum)
    check = {k: (ssum[k] / total[k] - 1.0) if total[k] > 0 else float("nan") for k in _VKEYS}
    pf = rec["P_final"]
    check["max_abs_matrix_diff_over_max_abs"] = float(np.max(np.abs(P_sum - pf)) / np.max(np.abs(pf)))
    # the paper's grouping (Tables 3, 4): Q = all process noise, IMU = all six IMU instrument errors
    groups = {}
    for g in ("Q", "R_s", "R_h", "IMU", "R_v", "star sensor", "initial conditions"):
        v = {k: sum(r[k] for r in rows if r["group"] == g and r["modelled"]) for k in _VKEYS}
        groups[g] = _row(g, g, g, v, total, True, radii)
    details = [_row(k, lab, "R_s", _pos_vars(an["P_details"][k]), total, True, radii)
               for k, lab in (("r_star_camera", "R_s part: star-camera noise"),
                              ("r_star_almanac", "R_s part: almanac error"))]
    s = rec["summary"]
    fl = s["analytic_floor"]
    tilt = fl["north_m"] / radii[0] if radii[0] > 0 else float("nan")
    floor = {"var_lat_rad2": (fl["north_m"] / radii[0]) ** 2, "var_lon_rad2": (fl["east_m"] / radii[1]) ** 2,
             "north_m": fl["north_m"], "east_m": fl["east_m"], "tilt_rad": tilt,
             "specific_force_mps2": fl["specific_force_mps2"]}
    ba = rows[[r["key"] for r in rows].index("imu_ba")]
    floor["accel_bias_row_over_floor_lat"] = ba["var_lat_rad2"] / floor["var_lat_rad2"]
    floor["accel_bias_row_over_floor_lon"] = ba["var_lon_rad2"] / floor["var_lon_rad2"]
    return {
        "scenario": scn.name, "scenario_source": scn.source, "seed": scn.seed,
        "description": scn["scenario"].get("description", ""),
        "duration_s": rec["t_final_s"], "body": scn["scenario"]["body"], "imu": s["imu"],
        "gravity": {"truth": rec["gravity_truth"].describe(), "filter": rec["gravity_filter"].describe(),
                    "same": an["same_gravity"]},
        "rows": rows, "total": total, "sum": ssum, "sum_minus_total_relative": check,
        "sum_note": "sum of the modelled rows (every row but the gravity-model row, which the filter's "
                    "covariance does not contain); by linearity it equals the total to rounding",
        "sum_including_unmodelled": {k: ssum[k] + grav[k] for k in _VKEYS},
        "paper_groups": groups, "details": details,
        "paper": {"table3": {k: dict(zip(_VKEYS, v)) for k, v in PAPER_TABLE3.items()},
                  "table4": {k: dict(zip(_PKEYS, v)) for k, v in PAPER_TABLE4.items()}},
        "accel_bias_floor": floor,
        "radii_m": {"north": radii[0], "east": radii[1]},
        "run_final_error_m": {"north": s["final"].get("error_north_m"), "east": s["final"].get("error_east_m"),
                              "up": s["final"].get("error_up_m"), "note": "estimate minus truth, the run's own"},
        "star_noise": {"noise_arcsec": scn["star_sensor"]["noise_arcsec"],
                       "almanac_error_arcsec": scn["star_sensor"]["almanac_error_arcsec"]},
        "final_sigma_m": {"north": math.sqrt(total["var_lat_rad2"]) * radii[0],
                          "east": math.sqrt(total["var_lon_rad2"]) * radii[1], "up": math.sqrt(total["var_h_m2"])},
        "operations": {"propagations": an["n_prop"], "updates": an["n_update"],
                       "accepted": {k: sum(1 for o in rec["ops"] if o[0] == "update" and o[1] == k) for k in _KINDS},
                       "rejected": {k: int(f.counts.get(f"{k}_rejected", 0)) for k in _KINDS}},
        "notes": {
            "Q": "process noise is split into the velocity white noise (accelerometer), the attitude white "
                 "noise (gyro), and Q_e, the small random walks the filter gives its 36 instrument "
                 "parameters (instrument_q_fraction_per_s of their prior variance per second); the paper-form "
                 "group Q is all three",
            "IMU": "the six IMU rows are the parts of P0 of the accelerometer and gyro biases, scale factors "
                   "and non-orthogonalities; the paper-form group IMU is their sum",
            "R_s": "includes the almanac term of R (details: camera noise and almanac parts)",
        },
        "wall_s": {"run": t_run, "analysis": t_an},
        "versions": versions(),
    }


# -- documents: a few block types rendered to Markdown and to self-contained HTML ----------------------
#: blocks: ("h", level, text), ("p", text), ("table", header, rows), ("img", path, alt), ("pre", text);
#: text may use **bold** and `code`


def render_markdown(blocks: list, base: Path | None = None) -> str:
    """Markdown; images are links relative to ``base`` (the directory the file is written to)."""
    out = []
    for b in blocks:
        if b[0] == "h":
            out.append("#" * b[1] + " " + b[2])
        elif b[0] == "p":
            out.append(b[1])
        elif b[0] == "table":
            out.append("| " + " | ".join(b[1]) + " |")
            out.append("|" + "---|" * len(b[1]))
            out.extend("| " + " | ".join(str(c) for c in row) + " |" for row in b[2])
        elif b[0] == "img":
            path = Path(b[1])
            if base is not None:
                try:
                    path = path.resolve().relative_to(Path(base).resolve())
                except ValueError:
                    pass
            out.append(f"![{b[2]}]({path.as_posix()})")
        elif b[0] == "pre":
            out.append("```\n" + b[1].rstrip("\n") + "\n```")
        else:
            raise ValueError(f"unknown block {b[0]!r}")
        out.append("")
    return "\n".join(out)


def _inline_html(text: str) -> str:
    import html
    import re

    t = html.escape(str(text), quote=False)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


_CSS = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em;line-height:1.45;color:#222}"
        "table{border-collapse:collapse;margin:0.6em 0}td,th{border:1px solid #bbb;padding:0.2em 0.5em;"
        "text-align:left;font-size:0.92em}th{background:#eee}code,pre{background:#f4f4f4}pre{padding:0.6em;"
        "overflow-x:auto}img{max-width:100%;border:1px solid #ddd}")


def render_html(blocks: list, title: str) -> str:
    """One self-contained HTML page: every image embedded as a base64 PNG."""
    import base64
    import html

    out = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
           f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    for b in blocks:
        if b[0] == "h":
            out.append(f"<h{b[1]}>{_inline_html(b[2])}</h{b[1]}>")
        elif b[0] == "p":
            out.append(f"<p>{_inline_html(b[1])}</p>")
        elif b[0] == "table":
            out.append("<table><tr>" + "".join(f"<th>{_inline_html(c)}</th>" for c in b[1]) + "</tr>")
            out.extend("<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in row) + "</tr>" for row in b[2])
            out.append("</table>")
        elif b[0] == "img":
            data = base64.b64encode(Path(b[1]).read_bytes()).decode("ascii")
            out.append(f"<p><img alt=\"{html.escape(b[2])}\" src=\"data:image/png;base64,{data}\"></p>")
        elif b[0] == "pre":
            out.append(f"<pre>{html.escape(b[1])}</pre>")
        else:
            raise ValueError(f"unknown block {b[0]!r}")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _e(x: float) -> str:
    return f"{x:.4e}" if x != 0.0 else "0"


def _pct(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "—"
    if x == 0.0:
        return "0 %"
    return f"{x:.1f} %" if abs(x) >= 0.05 else f"{x:.1g} %"


def _gdesc(d) -> str:
    if not isinstance(d, dict):
        return str(d)
    name = d.get("field") or d.get("name") or ""
    deg = d.get("degree")
    return f"{name} {deg}×{deg}" if deg is not None else str(name)


def budget_blocks(b: dict, level: int = 1, command: str | None = None) -> list:
    """The budget in the form of the paper's Tables 3 and 4, beside the paper's values."""
    B: list = [("h", level, f"Position error budget: {b['scenario']}")]
    ops = b["operations"]
    B.append(("p", f"{b['description'] or b['scenario']}. Seed {b['seed']}, {b['duration_s']:g} s, IMU "
                   f"{b['imu']}; gravity truth {_gdesc(b['gravity']['truth'])}, filter "
                   f"{_gdesc(b['gravity']['filter'])}. Linear covariance analysis of one in-process run through "
                   f"its stored gains ({ops['propagations']} covariance propagations, {ops['updates']} accepted "
                   f"updates: {', '.join(f'{v} {k}' for k, v in ops['accepted'].items() if v)}; rejected "
                   f"measurements are not applied)."))
    if command:
        B.append(("p", f"Command: `{command}`"))
    paper_case = b["scenario"] == "mars_ln100s" and abs(b["duration_s"] - 1000.0) < 1e-6
    g = b["paper_groups"]
    t3, t4 = b["paper"]["table3"], b["paper"]["table4"]
    B.append(("h", level + 1, f"Table 3 form: variances at {b['duration_s']:g} s"
              + ("" if paper_case else " (the paper's values are for mars_ln100s at 1000 s)")))
    rows = []
    for k in ("Q", "R_s", "R_h", "IMU"):
        r, p = g[k], t3[k]
        rows.append([k, _e(r["var_lat_rad2"]), _e(r["var_lon_rad2"]), _e(r["var_h_m2"]),
                     _e(p["var_lat_rad2"]), _e(p["var_lon_rad2"]), _e(p["var_h_m2"])])
    for k in ("R_v", "star sensor", "initial conditions"):
        r = g[k]
        rows.append([f"{k} (not in the paper's budget)", _e(r["var_lat_rad2"]), _e(r["var_lon_rad2"]),
                     _e(r["var_h_m2"]), "—", "—", "—"])
    s, t = b["sum"], b["total"]
    rows.append(["**Sum**", _e(s["var_lat_rad2"]), _e(s["var_lon_rad2"]), _e(s["var_h_m2"]),
                 _e(t3["Sum"]["var_lat_rad2"]), _e(t3["Sum"]["var_lon_rad2"]), _e(t3["Sum"]["var_h_m2"])])
    rows.append(["**Total** (the filter's P)", _e(t["var_lat_rad2"]), _e(t["var_lon_rad2"]), _e(t["var_h_m2"]),
                 _e(t3["Total"]["var_lat_rad2"]), _e(t3["Total"]["var_lon_rad2"]), _e(t3["Total"]["var_h_m2"])])
    gr = b["rows"][-1]
    rows.append(["Gravity model, truth − filter (unmodelled; not in sum or total)", _e(gr["var_lat_rad2"]),
                 _e(gr["var_lon_rad2"]), _e(gr["var_h_m2"]), "—", "—", "—"])
    B.append(("table", ["Source", "σφ² (rad²)", "σλ² (rad²)", "σh² (m²)", "paper σφ²", "paper σλ²",
                        "paper σh²"], rows))
    c = b["sum_minus_total_relative"]
    fs = b["final_sigma_m"]
    B.append(("p", f"**Check** — sum of the rows minus the total, relative: φ {c['var_lat_rad2']:+.1e}, λ "
                   f"{c['var_lon_rad2']:+.1e}, h {c['var_h_m2']:+.1e}; over the whole 45×45 covariance "
                   f"{c['max_abs_matrix_diff_over_max_abs']:.1e} of its largest element (the paper's Table 3: φ "
                   f"{t3['Sum']['var_lat_rad2'] / t3['Total']['var_lat_rad2'] - 1:+.1%}, λ "
                   f"{t3['Sum']['var_lon_rad2'] / t3['Total']['var_lon_rad2'] - 1:+.1%}, h "
                   f"{t3['Sum']['var_h_m2'] / t3['Total']['var_h_m2'] - 1:+.2%}). Final 1σ: north "
                   f"{fs['north']:.1f} m, east {fs['east']:.1f} m, up {fs['up']:.3f} m."))
    B.append(("h", level + 1, "Table 4 form: percentages of the total"))
    rows = []
    for k in ("Q", "R_s", "R_h", "IMU"):
        r, p = g[k], t4[k]
        rows.append([k, _pct(r["pct_lat"]), _pct(r["pct_lon"]), _pct(r["pct_h"]),
                     f"{p['pct_lat']:.1f} %", f"{p['pct_lon']:.1f} %", f"{p['pct_h']:.1f} %"])
    for k in ("R_v", "star sensor", "initial conditions"):
        r = g[k]
        rows.append([k, _pct(r["pct_lat"]), _pct(r["pct_lon"]), _pct(r["pct_h"]), "—", "—", "—"])
    rows.append(["gravity model (unmodelled)", _pct(gr["pct_lat"]), _pct(gr["pct_lon"]), _pct(gr["pct_h"]),
                 "—", "—", "—"])
    B.append(("table", ["Source", "φ", "λ", "h", "paper φ", "paper λ", "paper h"], rows))
    B.append(("h", level + 1, "Every row"))
    rows = []
    for r in b["rows"] + b["details"]:
        name = r["source"] if r["key"] not in ("r_star_camera", "r_star_almanac") else f"↳ {r['source']}"
        rows.append([name, _e(r["var_lat_rad2"]), _e(r["var_lon_rad2"]), _e(r["var_h_m2"]), _pct(r["pct_lat"]),
                     _pct(r["pct_lon"]), _pct(r["pct_h"]),
                     f"{r['sigma_north_m']:.3g} / {r['sigma_east_m']:.3g} / {r['sigma_up_m']:.3g}"])
    B.append(("table", ["Source", "σφ² (rad²)", "σλ² (rad²)", "σh² (m²)", "φ", "λ", "h", "1σ N / E / U (m)"],
              rows))
    B.append(("p", "Grouping: Q (Tables 3 and 4) is all process noise — the velocity and the attitude white "
                   "noise (the IMU's accelerometer and gyro white noise, Tables 1–2) and Q_e, the "
                   "instrument-error random walks (the small process noise that keeps the instrument gains from "
                   "vanishing), which is a row of its own here. IMU is the six IMU instrument errors' parts of P0 "
                   "(accelerometer and gyro bias, scale factor, non-orthogonality). R_s includes the almanac term "
                   "(its two parts are the ↳ rows, not counted again in the sum). The gravity row is a "
                   "deterministic error, truth minus filter field along the trajectory; it is zero when the two "
                   "models agree, and since the filter's covariance does not contain it, it is kept out of the "
                   "sum that is checked against the total."))
    fl = b["accel_bias_floor"]
    B.append(("p", f"Accelerometer-bias row against the floor (R σ_b/g)²: φ "
                   f"{fl['accel_bias_row_over_floor_lat']:.3f}, λ {fl['accel_bias_row_over_floor_lon']:.3f} of it "
                   f"(floor {fl['north_m']:.0f} m north, "
                   f"{fl['east_m']:.0f} m east; g = {fl['specific_force_mps2']:.4f} m/s²)."))
    B.append(("h", level + 1, "Why this differs from the paper's Table 4"))
    B.extend(("p", t) for t in _explanation(b, paper_case))
    return B


def budget_markdown(b: dict, heading_level: int = 1, command: str | None = None) -> str:
    return render_markdown(budget_blocks(b, heading_level, command))


def _explanation(b: dict, paper_case: bool) -> list[str]:
    g = b["paper_groups"]
    rows = {r["key"]: r for r in b["rows"]}
    ba = rows["imu_ba"]
    t3, t4 = b["paper"]["table3"], b["paper"]["table4"]
    fl = b["accel_bias_floor"]
    total = b["total"]
    rn, re = b["radii_m"]["north"], b["radii_m"]["east"]
    pt = t3["Total"]
    sn = b["star_noise"]
    p_n, p_e = math.sqrt(pt["var_lat_rad2"]) * rn, math.sqrt(pt["var_lon_rad2"]) * re
    out = []
    if not paper_case:
        out.append(f"The paper's budget is for mars_ln100s at 1000 s; this one is {b['scenario']} at "
                   f"{b['duration_s']:g} s, so the comparison below is of kind, not of value.")
    h_rank = sorted((r for r in b["rows"] if r["modelled"]), key=lambda r: -r["var_h_m2"])
    out.append(
        f"**What we find.** The accelerometer bias — an IMU instrument error entering through P0 — is "
        f"{_pct(ba['pct_lat'])} of the latitude and {_pct(ba['pct_lon'])} of the longitude variance, and the IMU "
        f"group {_pct(g['IMU']['pct_lat'])} / {_pct(g['IMU']['pct_lon'])}, where the paper's Table 4 has "
        f"{t4['IMU']['pct_lat']:.1f} % / {t4['IMU']['pct_lon']:.1f} %. The star noise R_s is "
        f"{_pct(g['R_s']['pct_lat'])} / {_pct(g['R_s']['pct_lon'])} (paper {t4['R_s']['pct_lat']:.1f} % / "
        f"{t4['R_s']['pct_lon']:.1f} %) and Q {_pct(g['Q']['pct_lat'])} / {_pct(g['Q']['pct_lon'])} (paper "
        f"{t4['Q']['pct_lat']:.1f} % / {t4['Q']['pct_lon']:.1f} %). In height the largest row is "
        f"{h_rank[0]['source']} ({_pct(h_rank[0]['pct_h'])}), then {h_rank[1]['source']} "
        f"({_pct(h_rank[1]['pct_h'])}); the paper has R_h {t4['R_h']['pct_h']:.1f} % and Q {t4['Q']['pct_h']:.1f} %.")
    out.append(
        "**Why the accelerometer bias dominates the horizontal position.** For a stationary vehicle a horizontal "
        "accelerometer bias b is indistinguishable from a tilt b/g: both put a part of g on the horizontal "
        "accelerometers. The star fix measures the case attitude relative to the planet, so a tilt of the "
        "locally level frame is a position error of R b/g. No measurement of a stationary star + altimeter + "
        "zero-velocity system separates the two, so the P0 part of the bias survives as position variance "
        f"(R σ_b/g)²; the accelerometer-bias row is {fl['accel_bias_row_over_floor_lat']:.3f} (φ) and "
        f"{fl['accel_bias_row_over_floor_lon']:.3f} (λ) of that floor. This is what the paper's headline numbers "
        "follow — 300 m for Mars with the LN-100S, 400 m on the Moon (smaller g), 50 m with the bias divided by "
        "10 — and what its text concludes ('accelerometer bias … is by far the largest source of error in a "
        "SAINS').")
    out.append(
        f"**Why the paper's Table 4 says star noise instead.** Its Table 3 total, σφ² = {pt['var_lat_rad2']:.3e} "
        f"and σλ² = {pt['var_lon_rad2']:.3e} rad², is {p_n:.0f} m north and {p_e:.0f} m east, "
        f"{math.hypot(p_n, p_e):.0f} m horizontal: half the 300 m the paper reports for the same case, and "
        f"{pt['var_lat_rad2'] / fl['var_lat_rad2']:.2f} of the variance the LN-100S bias prior alone forces "
        f"(R σ_b/g = {fl['north_m']:.0f} m per axis). So the run behind Table 3 cannot have carried the 0.025 mg "
        "bias as an unobservable prior; the paper calls the budget one of 'each non-IMU error source' and gives "
        "the whole IMU 1 %, which reads as an analysis in which the IMU instrument errors did not enter through "
        "their P0 (only their small random walks, say, or the errors held known) — with the bias gone, what is "
        "left is mostly star noise. Its rows also miss its total by "
        f"{t3['Sum']['var_lat_rad2'] / pt['var_lat_rad2'] - 1:+.0%} (φ) and "
        f"{t3['Sum']['var_lon_rad2'] / pt['var_lon_rad2'] - 1:+.0%} (λ), which a linear analysis through stored "
        "gains cannot do (ours closes to rounding), so it was not quite that; the paper attributes the gap to "
        "nonlinearity and correlations.")
    out.append(
        f"Even so, our star-noise row is far smaller than the paper's: {g['R_s']['var_lat_rad2']:.2e} rad² in φ "
        f"({g['R_s']['sigma_north_m']:.1f} m) against {t3['R_s']['var_lat_rad2']:.2e} rad² "
        f"({math.sqrt(t3['R_s']['var_lat_rad2']) * rn:.0f} m). With {sn['noise_arcsec']:g}″ camera noise and a "
        f"{sn['almanac_error_arcsec']:g}″ almanac term on each of {b['operations']['accepted'].get('star', 0)} "
        "star vectors, the filter averages the noise down to a fraction of an arcsecond of tilt; the paper's R_s "
        f"row is {math.sqrt(t3['R_s']['var_lat_rad2']) * 648000 / math.pi:.1f}″ of position-equivalent angle, "
        "more than one arcsecond-class star's noise, which an averaging filter does not produce. The paper does "
        "not give the star noise its budget used (it quotes noise as an intensity V/Δt, so a step-size scaling "
        "is one possibility); we cannot reproduce that row and do not tune to it. Q is likewise far smaller "
        "here: the IMU white noise (" + ("Table 2's 5 µg/√Hz and 0.0006°/√h" if paper_case else
                                         "the scenario's accelerometer and gyro noise")
        + ") integrates to metres over 1000 s and is corrected by the star fixes.")
    second = h_rank[1]
    txt = (f"**Height.** Total σh² {total['var_h_m2']:.2e} m² against the paper's {pt['var_h_m2']:.2e} m²; R_h "
           f"{_pct(g['R_h']['pct_h'])} against {t4['R_h']['pct_h']:.1f} %. Our second height source is "
           f"{second['source']} ({_pct(second['pct_h'])}); the paper's is Q ({t4['Q']['pct_h']:.1f} %).")
    if second["key"] == "r_vel":
        txt += (" The paper's budget lists no velocity-update row; with a zero-velocity update every second the "
                "vertical velocity is pinned by the update, so its noise, not the accelerometer white noise "
                f"(Q here: {_pct(g['Q']['pct_h'])}), is what remains.")
    out.append(txt)
    return out


def run_budget(scenario, out_dir: Path | None, command: str | None = None) -> dict:
    """The error budget of ``scenario`` (a name, path or Scenario); writes DIR/budget.json and DIR/budget.md."""
    from .results import write_json

    scn = _load(scenario)
    b = compute_budget(scn)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        if command:
            b["command"] = command
        write_json(out_dir / "budget.json", b)
        (out_dir / "budget.md").write_text(budget_markdown(b, command=command))
    return b


def cmd_budget(argv: list[str]) -> int:
    """``orchestrate budget SCENARIO [--out DIR] [--duration-s T] [--seed N]``."""
    from .cli import _Parser, _positive_float, _seed
    from .run import prepare_out_dir
    from .scenario import load_scenario

    p = _Parser(prog="orchestrate budget", description=(
        "Position error budget in the form of the paper's Tables 3 and 4: run the filter once in-process, store "
        "its gains, and propagate each error source alone through the stored-gain filter. Writes "
        "DIR/budget.json and DIR/budget.md."))
    p.add_argument("scenario", help="scenario name or TOML file")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default results/budget-<scenario>-<UTC timestamp>)")
    p.add_argument("--duration-s", type=_positive_float("duration-s"), default=None,
                   help="simulated time in seconds (default: the scenario's, 1000; the paper's budget is at 1000 s)")
    p.add_argument("--seed", type=_seed, default=None, help="scenario seed (default: the scenario's)")
    args = p.parse_args(argv)
    scn = load_scenario(args.scenario).with_overrides(seed=args.seed, duration_s=args.duration_s)
    out = prepare_out_dir(args.out, f"budget-{scn.name}")
    cmd = "orchestrate budget " + " ".join(argv)
    b = run_budget(scn, out, command=cmd)
    t, c = b["total"], b["sum_minus_total_relative"]
    print(f"{b['scenario']}: error budget at {b['duration_s']:g} s, seed {b['seed']} "
          f"({b['operations']['propagations']} propagations, {b['operations']['updates']} updates; "
          f"run {b['wall_s']['run']:.1f} s, analysis {b['wall_s']['analysis']:.1f} s)")
    print(f"  {'source':28s} {'lat %':>8s} {'lon %':>8s} {'h %':>8s}")
    for r in b["rows"]:
        if r["modelled"] and max(abs(r["pct_lat"]), abs(r["pct_lon"]), abs(r["pct_h"])) < 0.05:
            continue
        print(f"  {r['key']:28s} {r['pct_lat']:8.2f} {r['pct_lon']:8.2f} {r['pct_h']:8.2f}")
    print(f"  total: lat {t['var_lat_rad2']:.4e} rad2, lon {t['var_lon_rad2']:.4e} rad2, h {t['var_h_m2']:.4e} m2; "
          f"sum - total: {max(abs(c[k]) for k in _VKEYS):.1e} relative")
    print(f"  outputs: {out}/budget.json, budget.md")
    return 0


if __name__ == "__main__":  # python -m orchestrator.budget (until `orchestrate budget` is wired in)
    try:
        sys.exit(cmd_budget(sys.argv[1:]))
    except SainsInputError as exc:
        print(f"orchestrate: error: {exc}", file=sys.stderr)
        sys.exit(2)
