"""Scenario files (TOML): what to simulate, in user units, checked field by field.

A scenario names a body, an IMU grade and a site, and may override any
sensor or filter setting.  :func:`load_scenario` reads a built-in scenario by
name (``orchestrate --list``) or a user's file by path; :func:`resolve`
turns it into the SI parameter values of each block, with one seed per block
drawn from the scenario seed by ``numpy.random.SeedSequence``.  Every field
is checked (type, range, known key); a bad one raises
:class:`~sains.errors.SainsInputError` naming ``section.key``.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sains.attitude import quat_mult, rotvec_to_quat
from sains.constants import ARCSEC, DEG
from sains.errors import SainsInputError
from sains.instruments import IMU_GRADES
from sains.units import (arcsec_to_rad, deg_per_h_to_radps, deg_per_rth_to_rad_per_rts, mg_to_mps2,
                         ppm_to_ratio, ug_per_rthz_to_mps2_per_rthz)

__all__ = ["Scenario", "load_scenario", "list_scenarios", "resolve", "SCENARIO_DIR", "COMPONENTS",
           "component_seeds", "step_multiples"]

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
COMPONENTS = ("vehicle", "imu", "star_sensor", "altimeter", "odometer", "ekf")

_NUM = (int, float)
_ANY = None
# section -> key -> (python type(s), default, (lo, hi) or choices)
SCHEMA: dict[str, dict[str, tuple]] = {
    "scenario": {
        "name": (str, None, None),
        "description": (str, "", None),
        "paper_figure": (str, "", None),
        "paper_sigma_horizontal_m": (_NUM, None, (0.0, 1e7)),
        "body": (str, "mars", ("mars", "moon")),
        "pck": (str, "pck00008.tpc", None),
        "epoch_utc": (str, "2030-01-01T00:00:00", None),
        "imu_grade": (str, "mimu", ("mimu", "ln100s")),
        "seed": (int, 1, (0, 2**63 - 1)),
        "duration_s": (_NUM, 1000.0, (1e-6, 1e8)),
        "step_size_s": (_NUM, 0.1, (1e-4, 100.0)),
        "record_interval_s": (_NUM, 1.0, (1e-4, 1e6)),
        "coupling": (str, "gauss-seidel", ("gauss-seidel", "jacobi")),
    },
    "site": {
        "lat_deg": (_NUM, 0.0, (-90.0, 90.0)),
        "lon_deg": (_NUM, 0.0, (-360.0, 360.0)),
        "h_m": (_NUM, 0.0, (-3e4, 1e5)),
        "heading_deg": (_NUM, 0.0, (-360.0, 360.0)),
        "pitch_deg": (_NUM, 0.0, (-90.0, 90.0)),
        "roll_deg": (_NUM, 0.0, (-180.0, 180.0)),
    },
    "gravity": {
        "truth_field": (str, "default", ("default", "normal", "gmm3", "grgm1200l", "lp165p")),
        "truth_degree": (int, 5, (0, 165)),
        "filter_field": (str, "default", ("default", "normal", "gmm3", "grgm1200l", "lp165p")),
        "filter_degree": (int, 5, (0, 165)),
    },
    "vehicle": {
        "rotation": (str, "iau", ("iau", "uniform")),
        "attitude_profile": (str, "static", ("static", "rotate")),
        "profile_rate_deg_s": (_NUM, 0.0, (-500.0, 500.0)),
        "profile_axis": (list, [0.0, 0.0, 1.0], 3),
    },
    "imu": {
        "sample_rate_hz": (_NUM, 100.0, (1.0, 10000.0)),
        "errors_enabled": (bool, True, None),
        "noise_enabled": (bool, True, None),
        "accel_bias_mg": (_NUM, None, (0.0, 100.0)),
        "accel_scale_ppm": (_NUM, None, (0.0, 1e5)),
        "accel_nonorth_arcsec": (_NUM, None, (0.0, 1e4)),
        "accel_noise_ug_per_rthz": (_NUM, None, (0.0, 1e6)),
        "gyro_bias_deg_per_h": (_NUM, None, (0.0, 1e4)),
        "gyro_scale_ppm": (_NUM, None, (0.0, 1e5)),
        "gyro_nonorth_arcsec": (_NUM, None, (0.0, 1e4)),
        "gyro_noise_deg_per_rth": (_NUM, None, (0.0, 100.0)),
    },
    "star_sensor": {
        "frame_interval_s": (_NUM, 2.0, (0.01, 86400.0)),
        "max_stars": (int, 10, (0, 10)),
        "boresight": (list, [0.0, 0.0, 1.0], 3),
        "fov_half_angle_deg": (_NUM, 10.0, (0.0, 90.0)),
        "mag_max": (_NUM, 5.5, (-2.0, 12.0)),
        "elevation_mask_deg": (_NUM, 5.0, (-90.0, 90.0)),
        "sun_exclusion_deg": (_NUM, 30.0, (0.0, 180.0)),
        "noise_arcsec": (_NUM, 1.0, (0.0, 2e4)),
        "bias_arcsec": (_NUM, 1.0, (0.0, 2e4)),
        "scale_ppm": (_NUM, 10.0, (0.0, 1e5)),
        "nonorth_arcsec": (_NUM, 1.0, (0.0, 2e4)),
        "almanac_error_arcsec": (_NUM, 1.0, (0.0, 2000.0)),
        "almanac_error_per_star": (bool, False, None),
        "errors_enabled": (bool, True, None),
        "noise_enabled": (bool, True, None),
    },
    "altimeter": {
        "sigma_m": (_NUM, 1.0, (0.0, 1e4)),
        "bias_m": (_NUM, 0.0, (-1e4, 1e4)),
        "rate_hz": (_NUM, 1.0, (1e-3, 1e3)),
        "dropout_probability": (_NUM, 0.0, (0.0, 1.0)),
        "noise_enabled": (bool, True, None),
    },
    "odometer": {
        "sigma_mps": (_NUM, 0.01, (0.0, 100.0)),
        "rate_hz": (_NUM, 1.0, (1e-3, 1e3)),
        "still_threshold_mps": (_NUM, 1e-3, (0.0, 10.0)),
        "dropout_probability": (_NUM, 0.0, (0.0, 1.0)),
        "noise_enabled": (bool, True, None),
    },
    "ekf": {
        "sigma_north0_m": (_NUM, 1e4, (0.0, 1e7)),
        "sigma_east0_m": (_NUM, 1e4, (0.0, 1e7)),
        "sigma_up0_m": (_NUM, 100.0, (0.0, 1e6)),
        "sigma_v0_mps": (_NUM, 0.1, (0.0, 1e3)),
        "sigma_tilt0_arcsec": (_NUM, 60.0, (0.0, 2e4)),
        "sigma_heading0_arcsec": (_NUM, 60.0, (0.0, 2e4)),
        "init_perturb": (bool, True, None),
        "zupt_sigma_mps": (_NUM, 0.001, (1e-6, 100.0)),
        "gate_probability": (_NUM, 0.9999, (0.5, 1.0 - 1e-12)),
        "cov_dt_s": (_NUM, 1.0, (1e-3, 100.0)),
        "instrument_q_fraction_per_s": (_NUM, 1e-6, (0.0, 1.0)),
        "use_stars": (bool, True, None),
        "use_altimeter": (bool, True, None),
        "use_odometer": (bool, True, None),
    },
    # component swaps: name = "path/to/other.fmu"
    "components": {c: (str, None, None) for c in COMPONENTS},
    # parameters of a swapped FMU by FMI scalar name, e.g. [component_parameters.imu] log_file = "run/sensor_log.csv"
    # (set after the scenario's own values for that slot, of which only those the FMU has are set)
    "component_parameters": {c: (dict, None, None) for c in COMPONENTS},
    # per-component communication-step multiples (multi-rate), e.g. star_sensor = 20; by default
    # each sensor steps at its own sampling interval when that is a whole number of steps
    "step_multiple": {c: (int, None, (1, 100000)) for c in COMPONENTS},
}

_IMU_OVERRIDES = {
    "accel_bias_mg": ("accel_bias_sigma_mps2", mg_to_mps2),
    "accel_scale_ppm": ("accel_scale_sigma", ppm_to_ratio),
    "accel_nonorth_arcsec": ("accel_nonorth_sigma_rad", arcsec_to_rad),
    "accel_noise_ug_per_rthz": ("accel_noise_mps2_per_rthz", ug_per_rthz_to_mps2_per_rthz),
    "gyro_bias_deg_per_h": ("gyro_bias_sigma_radps", deg_per_h_to_radps),
    "gyro_scale_ppm": ("gyro_scale_sigma", ppm_to_ratio),
    "gyro_nonorth_arcsec": ("gyro_nonorth_sigma_rad", arcsec_to_rad),
    "gyro_noise_deg_per_rth": ("gyro_noise_rad_per_rts", deg_per_rth_to_rad_per_rts),
}


@dataclass
class Scenario:
    """A validated scenario: ``values[section][key]`` with every default filled in."""

    name: str
    source: str  # "built-in" or the file path
    values: dict[str, dict[str, Any]] = field(default_factory=dict)
    text: str = ""

    def __getitem__(self, section: str) -> dict[str, Any]:
        return self.values[section]

    @property
    def seed(self) -> int:
        return int(self.values["scenario"]["seed"])

    def with_overrides(self, **kw) -> "Scenario":
        """A copy with ``scenario`` fields replaced (``seed``, ``duration_s`` ...), re-validated."""
        new = copy.deepcopy(self)
        for k, v in kw.items():
            if v is not None:
                new.values["scenario"][k] = _check_value("scenario", k, v)
        return new

    def as_dict(self) -> dict:
        return copy.deepcopy(self.values)


def _check_value(section: str, key: str, value):
    spec = SCHEMA[section].get(key)
    where = f"scenario {section}.{key}"
    if spec is None:
        raise SainsInputError(where, value, "unknown key; allowed keys are " + ", ".join(SCHEMA[section]))
    typ, _, rng = spec
    if typ is bool:
        if not isinstance(value, bool):
            raise SainsInputError(where, value, "must be true or false")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SainsInputError(where, value, "must be an integer")
    elif typ == _NUM:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SainsInputError(where, value, "must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise SainsInputError(where, value, "must be a finite number")
    elif typ is str:
        if not isinstance(value, str):
            raise SainsInputError(where, value, "must be a string")
    elif typ is dict:
        if not isinstance(value, dict):
            raise SainsInputError(where, value, "must be a table of FMI parameter names and values")
        for k, v in value.items():
            if isinstance(v, float) and not math.isfinite(v):
                raise SainsInputError(f"{where}.{k}", v, "must be a finite number")
            if not isinstance(v, (str, int, float, bool)):
                raise SainsInputError(f"{where}.{k}", v, "must be a string, number or boolean (one FMI scalar)")
        return dict(value)
    elif typ is list:
        if not (isinstance(value, list) and len(value) == rng and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value)):
            raise SainsInputError(where, value, f"must be a list of {rng} finite numbers")
        return [float(x) for x in value]
    if isinstance(rng, tuple) and rng and isinstance(rng[0], str):
        if value not in rng:
            raise SainsInputError(where, value, "allowed values are " + ", ".join(rng))
    elif isinstance(rng, tuple) and rng:
        lo, hi = rng
        if not lo <= value <= hi:
            raise SainsInputError(where, value, f"allowed range is [{lo:g}, {hi:g}]")
    return value


def parse_scenario(data: dict, name_hint: str, source: str, text: str = "") -> Scenario:
    if not isinstance(data, dict):
        raise SainsInputError("scenario", source, "must be a TOML table")
    values: dict[str, dict[str, Any]] = {}
    for section in data:
        if section not in SCHEMA:
            raise SainsInputError("scenario section", section, "unknown; allowed sections are " + ", ".join(SCHEMA))
        if not isinstance(data[section], dict):
            raise SainsInputError(f"scenario {section}", data[section], "must be a table ([section])")
    for section, keys in SCHEMA.items():
        given = data.get(section, {})
        out = {}
        for key, value in given.items():
            out[key] = _check_value(section, key, value)
        for key, (_, default, _) in keys.items():
            if key not in out and default is not None:
                out[key] = copy.deepcopy(default)
        values[section] = out
    if "name" not in values["scenario"]:
        values["scenario"]["name"] = name_hint
    for comp in values["component_parameters"]:
        if comp not in values["components"]:
            raise SainsInputError(f"scenario component_parameters.{comp}", values["component_parameters"][comp],
                                  f"applies only to a swapped component: set components.{comp} to an FMU path")
    sc = values["scenario"]
    if sc["record_interval_s"] < sc["step_size_s"]:
        raise SainsInputError("scenario scenario.record_interval_s", sc["record_interval_s"],
                              f"must be at least step_size_s ({sc['step_size_s']:g})")
    return Scenario(values["scenario"]["name"], source, values, text)


def list_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a scenario file by path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in str(name_or_path):
        if not p.is_file():
            raise SainsInputError("scenario file", str(name_or_path), "does not exist")
        source = str(p)
    else:
        p = SCENARIO_DIR / f"{name_or_path}.toml"
        if not p.is_file():
            raise SainsInputError("scenario", name_or_path, "unknown; known scenarios are " + ", ".join(list_scenarios()))
        source = "built-in"
    try:
        text = p.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise SainsInputError("scenario file", str(p), f"cannot be read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SainsInputError("scenario file", str(p), f"is not valid TOML ({exc})") from None
    return parse_scenario(data, p.stem, source, text)


def component_seeds(seed: int) -> dict[str, int]:
    """One independent seed per component, from ``SeedSequence(seed).spawn``."""
    children = np.random.SeedSequence(seed).spawn(len(COMPONENTS))
    return {c: int(ch.generate_state(1, dtype=np.uint32)[0] & 0x7FFFFFFF) for c, ch in zip(COMPONENTS, children)}


def step_multiples(scn: Scenario) -> dict[str, int]:
    """Communication-step multiple of each component (multi-rate master).

    A periodic sensor only changes its outputs at its own samples, so stepping it
    once per sample interval (when that is a whole number of steps) gives the same
    results as stepping it every step, with fewer calls.  ``[step_multiple]``
    overrides.
    """
    dt = scn["scenario"]["step_size_s"]

    def whole(interval_s: float) -> int:
        m = round(interval_s / dt)
        return m if m >= 1 and abs(m * dt - interval_s) < 1e-9 * max(interval_s, 1.0) else 1

    auto = {c: 1 for c in COMPONENTS}
    auto["star_sensor"] = whole(scn["star_sensor"]["frame_interval_s"])
    auto["altimeter"] = whole(1.0 / scn["altimeter"]["rate_hz"])
    auto["odometer"] = whole(1.0 / scn["odometer"]["rate_hz"])
    auto.update(scn["step_multiple"])
    return auto


def _case_quaternion(site: dict) -> list[float]:
    """``q_lc`` from heading (clockwise from north), pitch (about east) and roll (about north)."""
    q = rotvec_to_quat(np.array([0.0, 0.0, -site["heading_deg"] * DEG]))
    q = quat_mult(q, rotvec_to_quat(np.array([site["pitch_deg"] * DEG, 0.0, 0.0])))
    q = quat_mult(q, rotvec_to_quat(np.array([0.0, site["roll_deg"] * DEG, 0.0])))
    return [float(x) for x in q]


def imu_spec(scn: Scenario) -> tuple[str, dict[str, float]]:
    """(grade label, SI sigmas) of the scenario's IMU, overrides applied."""
    grade = scn["scenario"]["imu_grade"]
    spec = {k: v for k, v in IMU_GRADES[grade].as_dict().items() if k != "name"}
    label = grade
    overrides = []
    for key, (target, conv) in _IMU_OVERRIDES.items():
        if key in scn["imu"]:
            spec[target] = conv(scn["imu"][key])
            overrides.append(f"{key}={scn['imu'][key]:g}")
    if overrides:
        label = f"{grade} with " + ", ".join(overrides)
    return label, spec


def resolve(scn: Scenario) -> dict[str, dict[str, Any]]:
    """SI parameter values of every block (port name -> value)."""
    s, site, grav = scn["scenario"], scn["site"], scn["gravity"]
    seeds = component_seeds(scn.seed)
    lat, lon, h = site["lat_deg"] * DEG, site["lon_deg"] * DEG, site["h_m"]
    q_lc = _case_quaternion(site)
    common = {"body": s["body"], "pck": s["pck"], "epoch_utc": s["epoch_utc"]}
    label, spec = imu_spec(scn)
    custom = label != s["imu_grade"]
    imu_params = {"grade": "custom" if custom else s["imu_grade"], **spec}
    st, alt, odo, ekf, veh = scn["star_sensor"], scn["altimeter"], scn["odometer"], scn["ekf"], scn["vehicle"]
    out = {
        "vehicle": {**common, "lat_rad": lat, "lon_rad": lon, "h_m": h, "q_lc": q_lc,
                    "gravity_field": grav["truth_field"], "gravity_degree": grav["truth_degree"],
                    "rotation": veh["rotation"], "attitude_profile": veh["attitude_profile"],
                    "profile_axis_c": veh["profile_axis"], "profile_rate_radps": veh["profile_rate_deg_s"] * DEG},
        "imu": {**imu_params, "sample_rate_hz": scn["imu"]["sample_rate_hz"],
                "errors_enabled": scn["imu"]["errors_enabled"], "noise_enabled": scn["imu"]["noise_enabled"],
                "seed": seeds["imu"]},
        "star_sensor": {**common, "frame_interval_s": st["frame_interval_s"], "max_stars": st["max_stars"],
                        "boresight_c": st["boresight"], "fov_half_angle_rad": st["fov_half_angle_deg"] * DEG,
                        "mag_max": st["mag_max"], "elevation_mask_rad": st["elevation_mask_deg"] * DEG,
                        "sun_exclusion_rad": st["sun_exclusion_deg"] * DEG,
                        "noise_sigma_rad": st["noise_arcsec"] * ARCSEC, "bias_sigma": st["bias_arcsec"] * ARCSEC,
                        "scale_sigma": ppm_to_ratio(st["scale_ppm"]),
                        "nonorth_sigma_rad": st["nonorth_arcsec"] * ARCSEC,
                        "almanac_error_sigma_rad": st["almanac_error_arcsec"] * ARCSEC,
                        "almanac_error_per_star": st["almanac_error_per_star"],
                        "errors_enabled": st["errors_enabled"], "noise_enabled": st["noise_enabled"],
                        "seed": seeds["star_sensor"]},
        "altimeter": {"sigma_m": alt["sigma_m"], "bias_m": alt["bias_m"], "rate_hz": alt["rate_hz"],
                      "dropout_probability": alt["dropout_probability"], "noise_enabled": alt["noise_enabled"],
                      "seed": seeds["altimeter"]},
        "odometer": {"sigma_mps": odo["sigma_mps"], "rate_hz": odo["rate_hz"],
                     "still_threshold_mps": odo["still_threshold_mps"],
                     "dropout_probability": odo["dropout_probability"], "noise_enabled": odo["noise_enabled"],
                     "seed": seeds["odometer"]},
        "ekf": {**common, "gravity_field": grav["filter_field"], "gravity_degree": grav["filter_degree"],
                "lat0_rad": lat, "lon0_rad": lon, "h0_m": h, "v0_l_mps": [0.0, 0.0, 0.0], "q_lc0": q_lc,
                "init_perturb": ekf["init_perturb"], "seed": seeds["ekf"],
                "sigma_north0_m": ekf["sigma_north0_m"], "sigma_east0_m": ekf["sigma_east0_m"],
                "sigma_up0_m": ekf["sigma_up0_m"], "sigma_v0_mps": ekf["sigma_v0_mps"],
                "sigma_tilt0_rad": ekf["sigma_tilt0_arcsec"] * ARCSEC,
                "sigma_heading0_rad": ekf["sigma_heading0_arcsec"] * ARCSEC,
                "imu_grade": imu_params["grade"], **spec,
                "star_bias_sigma": st["bias_arcsec"] * ARCSEC, "star_scale_sigma": ppm_to_ratio(st["scale_ppm"]),
                "star_nonorth_sigma_rad": st["nonorth_arcsec"] * ARCSEC,
                "star_noise_sigma_rad": max(st["noise_arcsec"], 1e-6) * ARCSEC,
                "almanac_sigma_rad": st["almanac_error_arcsec"] * ARCSEC,
                "altimeter_sigma_m": max(alt["sigma_m"], 1e-3), "speed_sigma_mps": max(odo["sigma_mps"], 1e-4),
                "zupt_sigma_mps": ekf["zupt_sigma_mps"], "gate_probability": ekf["gate_probability"],
                "cov_dt_s": ekf["cov_dt_s"], "instrument_q_fraction_per_s": ekf["instrument_q_fraction_per_s"],
                "use_stars": ekf["use_stars"], "use_altimeter": ekf["use_altimeter"],
                "use_odometer": ekf["use_odometer"]},
    }
    if not scn["star_sensor"]["errors_enabled"]:
        out["ekf"].update(star_bias_sigma=0.0, star_scale_sigma=0.0, star_nonorth_sigma_rad=0.0)
    if not scn["imu"]["errors_enabled"]:
        for k in ("accel_bias_sigma_mps2", "accel_scale_sigma", "accel_nonorth_sigma_rad", "gyro_bias_sigma_radps",
                  "gyro_scale_sigma", "gyro_nonorth_sigma_rad"):
            out["ekf"][k] = 0.0
        out["ekf"]["imu_grade"] = "custom"
    return out
