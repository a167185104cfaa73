"""The world and the filter, configured apart (``[truth]`` and ``[ekf]``).

``[truth] mode = "independent"`` (the default) gives the simulated world its
own models, each the best available here:

* gravity: the body's most complete field at its full degree (GMM-3 degree 120
  on Mars, LP165P degree 165 on the Moon), optionally with a seeded Kaula tail;
* rotation: the newest PCK (pck00011, IAU 2015);
* the star catalogue with each star's Hipparcos 2 standard errors drawn once;
* a star-camera time-tag bias and jitter (1 ms and 0.1 ms, a typical star
  tracker's time-tag accuracy).

``mode = "filter"`` makes the world use the filter's models: the paper's
assumption.  The filter carries what it does not know: its ``"auto"`` sigmas
(:data:`orchestrator.schema.AUTO_PORTS`) are worked out here from the two sets of
models (:func:`auto_sigmas`).  :func:`models` describes both for ``summary.json``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from sains.errors import SainsInputError

__all__ = ["resolve_truth", "auto_sigmas", "models", "COMPLETE_FIELD", "NEWEST_PCK", "field_max_degree"]

#: the body's most complete gravity field in sains/data
COMPLETE_FIELD = {"mars": "gmm3", "moon": "lp165p"}
#: the newest rotation model for the body in sains/data
#: (the Moon's: the DE421 libration ephemeris in the mean-Earth frame, 18" closer to the truth than IAU_MOON)
NEWEST_PCK = {"mars": "pck00011.tpc", "moon": "moon_de421"}
#: a typical star tracker's time-tag accuracy (bias) and jitter, s
INDEPENDENT_TIME_TAG_BIAS_S = 1e-3
INDEPENDENT_TIME_TAG_JITTER_S = 1e-4

_TRUTH_BLOCK_PORTS = {"vehicle": ("pck", "gravity_field", "gravity_degree", "gravity_tail",
                                  "deflection_error_sigma_rad"),
                      "star_sensor": ("pck", "catalogue_errors", "time_tag_bias_s", "time_tag_jitter_s")}


def _field_key(body_name: str, field: str) -> str:
    from sains.bodies import get_body

    return get_body(body_name).default_gravity if field == "default" else field


def field_max_degree(field_key: str) -> int:
    """The largest degree of a gravity field file (0 for normal gravity)."""
    if field_key == "normal":
        return 0
    from sains.gravity import load_field

    return int(load_field(field_key).file_n_max)


def _check_pck(where: str, pck: str) -> None:
    from sains.rotation import PCK_MODELS

    if pck not in PCK_MODELS and pck != "moon_de421" and not Path(pck).is_file():
        raise SainsInputError(where, pck, "unknown PCK; allowed are " + ", ".join(PCK_MODELS)
                              + ", moon_de421 (the Moon) or a file path")


def _check_degree(where: str, field_key: str, degree: int) -> None:
    if field_key == "normal":
        return
    n = field_max_degree(field_key)
    if degree > n:
        raise SainsInputError(where, degree, f"allowed range is [0, {n}] for {field_key}")


def resolve_truth(scn, ekf: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The world's model parameters of the vehicle and the star camera, checked."""
    from .schema import SCHEMA

    truth = scn.given("truth")
    mode = truth.get("mode", "independent")
    body = scn["scenario"]["body"]
    for key in truth:
        if mode == "filter" and key != "mode":
            raise SainsInputError(f"scenario truth.{key}", truth[key],
                                  'applies only with truth.mode = "independent" (mode "filter" is the filter\'s models)')
    _check_pck("scenario ekf.pck", ekf["pck"])
    ekf_field = _field_key(body, ekf["gravity_field"])
    _check_degree("scenario ekf.gravity_degree", ekf_field, ekf["gravity_degree"])
    si = {SCHEMA["truth"][k].port: (SCHEMA["truth"][k].to_si(v) if SCHEMA["truth"][k].to_si else v)
          for k, v in truth.items() if k != "mode"}
    if mode == "filter":
        world = {"pck": ekf["pck"], "gravity_field": ekf["gravity_field"], "gravity_degree": ekf["gravity_degree"],
                 "gravity_tail": "none", "deflection_error_sigma_rad": 0.0, "catalogue_errors": False,
                 "time_tag_bias_s": 0.0, "time_tag_jitter_s": 0.0}
    else:
        world = {"pck": NEWEST_PCK[body], "gravity_tail": "none", "deflection_error_sigma_rad": 0.0,
                 "catalogue_errors": True, "time_tag_bias_s": INDEPENDENT_TIME_TAG_BIAS_S,
                 "time_tag_jitter_s": INDEPENDENT_TIME_TAG_JITTER_S}
        world.update(si)
        if world["deflection_error_sigma_rad"] > 0.0:
            for k in ("gravity_field", "gravity_degree", "gravity_tail"):
                if k in truth:
                    raise SainsInputError(f"scenario truth.{k}", truth[k], "conflicts with truth."
                                          "deflection_error_sigma_arcsec > 0 (the world is then the filter's field "
                                          "plus a random deflection)")
            world.update(gravity_field=ekf["gravity_field"], gravity_degree=ekf["gravity_degree"])
        else:
            world.setdefault("gravity_field", COMPLETE_FIELD[body])
            key = _field_key(body, world["gravity_field"])
            if "gravity_degree" in world:
                _check_degree("scenario truth.gravity_degree", key, world["gravity_degree"])
            else:
                world["gravity_degree"] = field_max_degree(key)
        _check_pck("scenario truth.pck", world["pck"])
    return {blk: {p: world[p] for p in ports} for blk, ports in _TRUTH_BLOCK_PORTS.items()}


def _omitted_field_sigmas(body: str, world: dict, ekf: dict, seed: int) -> tuple[float, float]:
    """Global RMS of what the filter's field omits from the world's: the deflection per axis (rad)
    and the vertical gravity disturbance (m/s^2).

    Per degree n the horizontal disturbance has variance ``g^2 n(n+1) sigma_n^2`` and the radial
    one ``g^2 (n+1)^2 sigma_n^2`` (Heiskanen & Moritz 1967, eqs. 2-142 and 2-151 in spectral
    form), so the vertical variance is the deflection's per-degree terms times ``g^2 (n+1)/n``.
    """
    if world["deflection_error_sigma_rad"] > 0.0:
        return world["deflection_error_sigma_rad"], 0.0
    truth_key = _field_key(body, world["gravity_field"])
    filt_key = _field_key(body, ekf["gravity_field"])
    if truth_key == "normal":
        return 0.0, 0.0
    import numpy as np

    from sains.gravity import load_field
    from sains.gravity_spectrum import field_with_tail, make_tail, omitted_deflection_rms_rad

    field = load_field(truth_key, world["gravity_degree"])
    if world["gravity_tail"] == "kaula":
        from sains.blocks.common import TAIL_DEGREE
        field = field_with_tail(field, make_tail(field, TAIL_DEGREE, seed))
    if filt_key == "normal":
        degree = 1  # normal gravity keeps only degree 0 and the ellipsoid's shape
    elif filt_key != truth_key:
        degree = 1  # a different file: its own degrees differ too; count the truth's degrees above 1
    elif ekf["gravity_degree"] >= world["gravity_degree"] and world["gravity_tail"] == "none":
        return 0.0, 0.0
    else:
        degree = ekf["gravity_degree"]
    om = omitted_deflection_rms_rad(field, degree)
    n = np.arange(len(om.per_degree_rad2), dtype=float)
    ratio = np.divide(n + 1.0, n, out=np.zeros_like(n), where=n > 0)
    g = field.gm_m3ps2 / field.r_ref_m**2
    return om.north_rad, g * float(np.sqrt(np.sum(om.per_degree_rad2 * ratio)))


def _rotation_sigma_rad(body: str, world_pck: str, filter_pck: str, epoch_utc: str) -> float:
    """The rotation between the world's and the filter's planet-fixed frames at the epoch (rad)."""
    if world_pck == filter_pck:
        return 0.0
    from sains.bodies import get_body
    from sains.orientation import rotation_difference_m
    from sains.timescales import utc_to_tdb_s

    phi = rotation_difference_m(get_body(body, world_pck), get_body(body, filter_pck), utc_to_tdb_s(epoch_utc))
    return float(math.sqrt(float(phi @ phi)))


def _catalogue_sigma_rad(epoch_utc: str, mag_max: float) -> float:
    """RMS per axis of the Hipparcos 2 star places at the epoch, over the stars the camera sees."""
    import numpy as np

    from sains.almanac import load_catalogue, load_catalogue_errors
    from sains.catalogue_errors import propagated_position_sigma_mas, years_from_catalogue_epoch
    from sains.constants import MAS
    from sains.timescales import utc_to_tdb_s

    cat = load_catalogue(mag_max)
    s_ra, s_dec = propagated_position_sigma_mas(load_catalogue_errors().for_catalogue(cat),
                                                years_from_catalogue_epoch(utc_to_tdb_s(epoch_utc)))
    return float(np.sqrt(0.5 * np.mean(np.square(s_ra) + np.square(s_dec)))) * MAS


def auto_sigmas(scn, world: dict[str, dict[str, Any]], ekf: dict[str, Any], seeds: dict[str, int]) -> dict:
    """The filter's ``"auto"`` sigmas: the sizes of the differences between its models and the world's."""
    s = scn["scenario"]
    v, st = world["vehicle"], world["star_sensor"]
    defl, dgu = _omitted_field_sigmas(s["body"], v, ekf, seeds["vehicle"])
    out = {
        "deflection_sigma_rad": defl,
        "gravity_disturbance_sigma_mps2": dgu,
        "pf_rotation_sigma_rad": _rotation_sigma_rad(s["body"], v["pck"], ekf["pck"], s["epoch_utc"]),
        "time_tag_bias_sigma_s": abs(st["time_tag_bias_s"]),
        "time_tag_jitter_sigma_s": st["time_tag_jitter_s"],
        "catalogue_sigma_rad": (_catalogue_sigma_rad(s["epoch_utc"], scn["star_sensor"]["mag_max"])
                                if st["catalogue_errors"] else 0.0),
    }
    return out


def models(scn, params: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The models of the world and of the filter, for summary.json and the printed output."""
    v, st, e = params["vehicle"], params["star_sensor"], params["ekf"]
    body = scn["scenario"]["body"]
    mode = scn.given("truth").get("mode", "independent")
    truth = {"mode": mode, "gravity_field": _field_key(body, v["gravity_field"]),
             "gravity_degree": v["gravity_degree"], "gravity_tail": v["gravity_tail"],
             "deflection_error_sigma_rad": v["deflection_error_sigma_rad"], "pck": v["pck"],
             "catalogue_errors": st["catalogue_errors"], "time_tag_bias_s": st["time_tag_bias_s"],
             "time_tag_jitter_s": st["time_tag_jitter_s"]}
    filt = {"gravity_field": _field_key(body, e["gravity_field"]), "gravity_degree": e["gravity_degree"],
            "pck": e["pck"], "deflection_sigma_rad": e["deflection_sigma_rad"],
            "gravity_disturbance_sigma_mps2": e["gravity_disturbance_sigma_mps2"],
            "pf_rotation_sigma_rad": e["pf_rotation_sigma_rad"], "time_tag_bias_sigma_s": e["time_tag_bias_sigma_s"],
            "time_tag_jitter_sigma_s": e["time_tag_jitter_sigma_s"], "catalogue_sigma_rad": e["catalogue_sigma_rad"]}
    return {"truth": truth, "filter": filt}


def describe_line(m: dict[str, dict[str, Any]]) -> str:
    """One printed line naming both sets of models."""
    t, f = m["truth"], m["filter"]
    if t["mode"] == "filter":
        return (f"  truth = the filter's models (the paper's assumption): {f['gravity_field']} degree "
                f"{f['gravity_degree']}, {f['pck']}, exact catalogue and time tags")
    arcsec = 180 * 3600 / math.pi
    world = (f"{t['gravity_field']} degree {t['gravity_degree']}" + (" + Kaula tail" if t["gravity_tail"] == "kaula"
                                                                  else "")
             + (f" + {t['deflection_error_sigma_rad'] * arcsec:g}\" deflection error"
                if t["deflection_error_sigma_rad"] else "")
             + f", {t['pck']}" + (", catalogue errors" if t["catalogue_errors"] else "")
             + (f", time tags {t['time_tag_bias_s'] * 1e3:g} ms bias / {t['time_tag_jitter_s'] * 1e3:g} ms jitter"
                if t["time_tag_bias_s"] or t["time_tag_jitter_s"] else ""))
    return (f"  truth: {world}\n  filter: {f['gravity_field']} degree {f['gravity_degree']}, {f['pck']}; "
            f"carries deflection {f['deflection_sigma_rad'] * arcsec:.1f}\", frame rotation "
            f"{f['pf_rotation_sigma_rad'] * arcsec:.1f}\"")
