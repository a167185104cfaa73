"""The error budget as a document: the paper's Tables 3 and 4 beside ours, and why they differ.

:func:`budget_blocks` lays out a budget (the dict of :func:`orchestrator.budget.compute_budget`)
as :mod:`orchestrator.document` blocks; its paragraphs are the templates of
``orchestrator/texts/budget.toml``, filled with the budget's numbers.
"""

from __future__ import annotations

import math
import tomllib
from functools import lru_cache
from pathlib import Path
from string import Template

from sains.constants import ARCSEC

from .document import render_markdown

__all__ = ["budget_blocks", "budget_markdown", "TEXTS_FILE"]

TEXTS_FILE = Path(__file__).resolve().parent / "texts" / "budget.toml"


@lru_cache(maxsize=1)
def _texts() -> dict[str, Template]:
    with open(TEXTS_FILE, "rb") as fh:
        return {k: Template(v) for k, v in tomllib.load(fh).items()}


def _text(key: str, **values) -> str:
    return _texts()[key].substitute(values)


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


def _vars(r: dict) -> list[str]:
    return [_e(r["var_lat_rad2"]), _e(r["var_lon_rad2"]), _e(r["var_h_m2"])]


def _pcts(r: dict) -> list[str]:
    return [_pct(r["pct_lat"]), _pct(r["pct_lon"]), _pct(r["pct_h"])]


def budget_blocks(b: dict, level: int = 1, command: str | None = None) -> list:
    """The budget in the form of the paper's Tables 3 and 4, beside the paper's values."""
    B: list = [("h", level, f"Position error budget: {b['scenario']}")]
    ops = b["operations"]
    B.append(("p", _text("intro", description=b["description"] or b["scenario"], seed=b["seed"],
                         duration=f"{b['duration_s']:g}", imu=b["imu"], gravity_truth=_gdesc(b["gravity"]["truth"]),
                         gravity_filter=_gdesc(b["gravity"]["filter"]), n_prop=ops["propagations"],
                         n_update=ops["updates"],
                         accepted=", ".join(f"{v} {k}" for k, v in ops["accepted"].items() if v))))
    if command:
        B.append(("p", f"Command: `{command}`"))
    paper_case = b["scenario"] == "mars_ln100s" and abs(b["duration_s"] - 1000.0) < 1e-6
    g = b["paper_groups"]
    t3, t4 = b["paper"]["table3"], b["paper"]["table4"]
    B.append(("h", level + 1, f"Table 3 form: variances at {b['duration_s']:g} s"
              + ("" if paper_case else " (the paper's values are for mars_ln100s at 1000 s)")))
    rows = [[k] + _vars(g[k]) + _vars(t3[k]) for k in ("Q", "R_s", "R_h", "IMU")]
    rows += [[f"{k} (not in the paper's budget)"] + _vars(g[k]) + ["—"] * 3
             for k in ("R_v", "star sensor", "models", "rover", "initial conditions")]
    rows.append(["**Sum**"] + _vars(b["sum"]) + _vars(t3["Sum"]))
    rows.append(["**Total** (the filter's P)"] + _vars(b["total"]) + _vars(t3["Total"]))
    gr = b["rows"][-1]
    rows.append(["Gravity model, truth − filter (unmodelled; not in sum or total)"] + _vars(gr) + ["—"] * 3)
    B.append(("table", ["Source", "σφ² (rad²)", "σλ² (rad²)", "σh² (m²)", "paper σφ²", "paper σλ²",
                        "paper σh²"], rows))
    c = b["sum_minus_total_relative"]
    fs = b["final_sigma_m"]
    B.append(("p", _text("check", c_lat=f"{c['var_lat_rad2']:+.1e}", c_lon=f"{c['var_lon_rad2']:+.1e}",
                         c_h=f"{c['var_h_m2']:+.1e}", c_matrix=f"{c['max_abs_matrix_diff_over_max_abs']:.1e}",
                         p_lat=f"{t3['Sum']['var_lat_rad2'] / t3['Total']['var_lat_rad2'] - 1:+.1%}",
                         p_lon=f"{t3['Sum']['var_lon_rad2'] / t3['Total']['var_lon_rad2'] - 1:+.1%}",
                         p_h=f"{t3['Sum']['var_h_m2'] / t3['Total']['var_h_m2'] - 1:+.2%}",
                         fs_north=f"{fs['north']:.1f}", fs_east=f"{fs['east']:.1f}", fs_up=f"{fs['up']:.3f}")))
    B.append(("h", level + 1, "Table 4 form: percentages of the total"))
    rows = [[k] + _pcts(g[k]) + [f"{t4[k][pk]:.1f} %" for pk in ("pct_lat", "pct_lon", "pct_h")]
            for k in ("Q", "R_s", "R_h", "IMU")]
    rows += [[k] + _pcts(g[k]) + ["—"] * 3 for k in ("R_v", "star sensor", "models", "rover",
                                                     "initial conditions")]
    rows.append(["gravity model (unmodelled)"] + _pcts(gr) + ["—"] * 3)
    B.append(("table", ["Source", "φ", "λ", "h", "paper φ", "paper λ", "paper h"], rows))
    B.append(("h", level + 1, "Every row"))
    rows = []
    for r in b["rows"] + b["details"]:
        name = r["source"] if r["key"] not in ("r_star_camera", "r_star_almanac") else f"↳ {r['source']}"
        rows.append([name] + _vars(r) + _pcts(r)
                    + [f"{r['sigma_north_m']:.3g} / {r['sigma_east_m']:.3g} / {r['sigma_up_m']:.3g}"])
    B.append(("table", ["Source", "σφ² (rad²)", "σλ² (rad²)", "σh² (m²)", "φ", "λ", "h", "1σ N / E / U (m)"],
              rows))
    B.append(("p", _text("grouping")))
    fl = b["accel_bias_floor"]
    B.append(("p", _text("floor", ratio_lat=f"{fl['accel_bias_row_over_floor_lat']:.3f}",
                         ratio_lon=f"{fl['accel_bias_row_over_floor_lon']:.3f}", floor_north=f"{fl['north_m']:.0f}",
                         floor_east=f"{fl['east_m']:.0f}", g=f"{fl['specific_force_mps2']:.4f}")))
    B.append(("h", level + 1, "Why this differs from the paper's Table 4"))
    B.extend(("p", t) for t in _explanation(b, paper_case))
    return B


def budget_markdown(b: dict, heading_level: int = 1, command: str | None = None) -> str:
    return render_markdown(budget_blocks(b, heading_level, command))


#: an accelerometer-bias row below this fraction of the floor (R sigma_b/g)^2 in both latitude and
#: longitude means the bias was made observable (indexing, motion): the budget then names what dominates
BIAS_REMOVED = 0.1


def _dominant(b: dict, n: int = 3) -> str:
    """The ``n`` largest modelled rows in horizontal variance, with their 1-sigma and share."""
    tot = b["total"]
    rn, re = b["radii_m"]["north"], b["radii_m"]["east"]
    t_h2 = tot["var_lat_rad2"] * rn ** 2 + tot["var_lon_rad2"] * re ** 2
    rows = sorted((r for r in b["rows"] if r["modelled"]),
                  key=lambda r: -(r["sigma_north_m"] ** 2 + r["sigma_east_m"] ** 2))[:n]
    return "; ".join(f"{r['source']} ({math.hypot(r['sigma_north_m'], r['sigma_east_m']):.3g} m, "
                     f"{100 * (r['sigma_north_m'] ** 2 + r['sigma_east_m'] ** 2) / t_h2:.1f} % of the horizontal "
                     f"variance)" for r in rows)


def _explanation(b: dict, paper_case: bool) -> list[str]:
    g = b["paper_groups"]
    ba = next(r for r in b["rows"] if r["key"] == "imu_ba")
    t3, t4 = b["paper"]["table3"], b["paper"]["table4"]
    fl = b["accel_bias_floor"]
    rn, re = b["radii_m"]["north"], b["radii_m"]["east"]
    pt = t3["Total"]
    sn = b["star_noise"]
    p_n, p_e = math.sqrt(pt["var_lat_rad2"]) * rn, math.sqrt(pt["var_lon_rad2"]) * re
    h_rank = sorted((r for r in b["rows"] if r["modelled"]), key=lambda r: -r["var_h_m2"])
    first, second = h_rank[0], h_rank[1]
    ratios = {"ratio_lat": f"{fl['accel_bias_row_over_floor_lat']:.3f}",
              "ratio_lon": f"{fl['accel_bias_row_over_floor_lon']:.3f}"}
    paper_pct = {f"p_{k}_{a}": f"{t4[g_]['pct_' + a]:.1f}" for k, g_ in (("imu", "IMU"), ("rs", "R_s"), ("q", "Q"),
                                                                          ("rh", "R_h")) for a in ("lat", "lon", "h")}
    p_rs_sigma = math.sqrt(t3["R_s"]["var_lat_rad2"])
    out = []
    if not paper_case:
        out.append(_text("not_paper_case", scenario=b["scenario"], duration=f"{b['duration_s']:g}"))
    if fl["accel_bias_row_over_floor_lat"] < BIAS_REMOVED and fl["accel_bias_row_over_floor_lon"] < BIAS_REMOVED:
        return out + [_text("bias_removed", dominant=_dominant(b),
                            ratio_lat=f"{fl['accel_bias_row_over_floor_lat']:.2g}",
                            ratio_lon=f"{fl['accel_bias_row_over_floor_lon']:.2g}")]
    out.append(_text("what_we_find", ba_lat=_pct(ba["pct_lat"]), ba_lon=_pct(ba["pct_lon"]),
                     imu_lat=_pct(g["IMU"]["pct_lat"]), imu_lon=_pct(g["IMU"]["pct_lon"]),
                     rs_lat=_pct(g["R_s"]["pct_lat"]), rs_lon=_pct(g["R_s"]["pct_lon"]),
                     q_lat=_pct(g["Q"]["pct_lat"]), q_lon=_pct(g["Q"]["pct_lon"]),
                     h1_source=first["source"], h1_pct=_pct(first["pct_h"]),
                     h2_source=second["source"], h2_pct=_pct(second["pct_h"]), **paper_pct))
    out.append(_text("why_bias", **ratios))
    out.append(_text("why_paper", pt_lat=f"{pt['var_lat_rad2']:.3e}", pt_lon=f"{pt['var_lon_rad2']:.3e}",
                     p_n=f"{p_n:.0f}", p_e=f"{p_e:.0f}", p_h=f"{math.hypot(p_n, p_e):.0f}",
                     pt_over_floor=f"{pt['var_lat_rad2'] / fl['var_lat_rad2']:.2f}",
                     floor_north=f"{fl['north_m']:.0f}",
                     miss_lat=f"{t3['Sum']['var_lat_rad2'] / pt['var_lat_rad2'] - 1:+.0%}",
                     miss_lon=f"{t3['Sum']['var_lon_rad2'] / pt['var_lon_rad2'] - 1:+.0%}"))
    out.append(_text("star_noise", rs_var=f"{g['R_s']['var_lat_rad2']:.2e}", rs_m=f"{g['R_s']['sigma_north_m']:.1f}",
                     p_rs_var=f"{t3['R_s']['var_lat_rad2']:.2e}", p_rs_m=f"{p_rs_sigma * rn:.0f}",
                     noise=f"{sn['noise_sigma_arcsec']:g}", almanac=f"{sn['almanac_error_sigma_arcsec']:g}",
                     n_star=b["operations"]["accepted"].get("star", 0), p_rs_arcsec=f"{p_rs_sigma / ARCSEC:.1f}",
                     imu_noise=_text("imu_noise_paper" if paper_case else "imu_noise_scenario")))
    txt = _text("height", total_h=f"{b['total']['var_h_m2']:.2e}", pt_h=f"{pt['var_h_m2']:.2e}",
                rh_h=_pct(g["R_h"]["pct_h"]), h2_source=second["source"], h2_pct=_pct(second["pct_h"]), **paper_pct)
    if second["key"] == "r_vel":
        txt += " " + _text("height_velocity_updates", q_h=_pct(g["Q"]["pct_h"]))
    out.append(txt)
    return out
