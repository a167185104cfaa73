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
from sains.blocks import BLOCKS
from sains.constants import DEG
from sains.errors import SainsInputError
from sains.faults import CHANNELS, check_fault_table, encode_faults
from sains.instruments import IMU_GRADES

from .schema import COMPONENTS, RETIRED_SECTIONS, SCHEMA, check_value
from .stepping import run_substeps, step_multiples  # noqa: F401  (part of this module's interface)

__all__ = ["Scenario", "load_scenario", "list_scenarios", "resolve", "SCENARIO_DIR", "COMPONENTS",
           "component_seeds", "step_multiples", "run_substeps", "imu_label", "parse_scenario"]

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"


@dataclass
class Scenario:
    """A validated scenario.

    ``values[section][key]`` holds what the file gave (user units) and, for the
    whole-system sections, every default; ``scn[section]`` adds each block
    parameter's default in its user unit, for display.  Runs take the SI
    defaults from the ports themselves (:func:`resolve`).
    """

    name: str
    source: str  # "built-in" or the file path
    values: dict[str, dict[str, Any]] = field(default_factory=dict)
    text: str = ""
    _params: dict | None = field(default=None, repr=False, compare=False)  # resolve()'s result, once

    def __getitem__(self, section: str) -> dict[str, Any]:
        given = self.values[section]
        if section not in BLOCKS:
            return given
        full = {k: f.default for k, f in SCHEMA[section].items() if f.default is not None}
        full.update(given)
        return full

    def given(self, section: str) -> dict[str, Any]:
        """The keys of a section the scenario itself sets."""
        return self.values[section]

    @property
    def seed(self) -> int:
        return int(self.values["scenario"]["seed"])

    def with_overrides(self, **kw) -> "Scenario":
        """A copy with ``scenario`` fields replaced (``seed``, ``duration_s`` ...), re-validated."""
        values = copy.deepcopy(self.values)
        for k, v in kw.items():
            if v is not None:
                values["scenario"][k] = check_value(SCHEMA, "scenario", k, v)
        return Scenario(self.name, self.source, values, self.text)

    def as_dict(self) -> dict:
        return copy.deepcopy(self.values)


def parse_scenario(data: dict, name_hint: str, source: str, text: str = "") -> Scenario:
    if not isinstance(data, dict):
        raise SainsInputError("scenario", source, "must be a TOML table")
    values: dict[str, Any] = {}
    faults = [f.as_dict() for f in check_fault_table(data.get("faults", []))]
    if faults:
        values["faults"] = faults
    for section in data:
        if section == "faults":
            continue
        if section in RETIRED_SECTIONS:
            raise SainsInputError(f"scenario section [{section}]", data[section], RETIRED_SECTIONS[section])
        if section not in SCHEMA:
            raise SainsInputError("scenario section", section, "unknown; allowed sections are " + ", ".join(SCHEMA))
        if not isinstance(data[section], dict):
            raise SainsInputError(f"scenario {section}", data[section], "must be a table ([section])")
    for section, keys in SCHEMA.items():
        given = data.get(section, {})
        out = {key: check_value(SCHEMA, section, key, value) for key, value in given.items()}
        if section not in BLOCKS and section != "truth":
            for key, f in keys.items():
                if section == "site" and key in ("lat_deg", "lon_deg") and out.get("random", "none") != "none":
                    continue  # each run draws its site: no default to conflict with on a re-read
                if key not in out and f.default is not None:
                    out[key] = copy.deepcopy(f.default)
        values[section] = out
    from .outdir import check_name, sanitise_name
    if "name" not in values["scenario"]:
        values["scenario"]["name"] = sanitise_name(name_hint)
    check_name(values["scenario"]["name"])
    for comp in values["component_parameters"]:
        if comp not in values["components"]:
            raise SainsInputError(f"scenario component_parameters.{comp}", values["component_parameters"][comp],
                                  f"applies only to a swapped component: set components.{comp} to an FMU path")
    st = values["site"]
    given_site = data.get("site", {})
    if st["random"] != "none":
        for key in ("lat_deg", "lon_deg"):
            if key in given_site:
                raise SainsInputError(f"scenario site.{key}", given_site[key],
                                      f"conflicts with site.random = \"{st['random']}\" (each run draws its site)")
    elif "lat_range_deg" in given_site:
        raise SainsInputError("scenario site.lat_range_deg", given_site["lat_range_deg"],
                              'applies only with site.random = "sphere"')
    if "lat_range_deg" in st and not st["lat_range_deg"][0] < st["lat_range_deg"][1]:
        raise SainsInputError("scenario site.lat_range_deg", st["lat_range_deg"], "must be [lo, hi] with lo < hi")
    sc = values["scenario"]
    if sc["record_interval_s"] < sc["step_size_s"]:
        raise SainsInputError("scenario scenario.record_interval_s", sc["record_interval_s"],
                              f"must be at least step_size_s ({sc['step_size_s']:g})")
    return Scenario(values["scenario"]["name"], source, values, text)


MAX_SCENARIO_BYTES = 1 << 20  #: a scenario file is a few kB; a larger one is not a scenario


def list_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a scenario file by path."""
    from .outdir import check_path
    p = check_path("scenario file", name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in str(name_or_path):
        if not p.is_file():
            raise SainsInputError("scenario file", str(name_or_path), "does not exist or is not a regular file")
        if p.stat().st_size > MAX_SCENARIO_BYTES:
            raise SainsInputError("scenario file", str(p), f"is {p.stat().st_size} bytes; at most "
                                  f"{MAX_SCENARIO_BYTES} (a scenario is a short text file)")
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
    except RecursionError:
        raise SainsInputError("scenario file", str(p), "nests arrays or tables too deeply to be a scenario") from None
    return parse_scenario(data, p.stem, source, text)


def component_seeds(seed: int) -> dict[str, int]:
    """One independent seed per component, from ``SeedSequence(seed).spawn``."""
    children = np.random.SeedSequence(seed).spawn(len(COMPONENTS))
    return {c: int(ch.generate_state(1, dtype=np.uint32)[0] & 0x7FFFFFFF) for c, ch in zip(COMPONENTS, children)}


def _case_quaternion(site: dict) -> list[float]:
    """``q_lc`` from heading (clockwise from north), pitch (about east) and roll (about north)."""
    q = rotvec_to_quat(np.array([0.0, 0.0, -site["heading_deg"] * DEG]))
    q = quat_mult(q, rotvec_to_quat(np.array([site["pitch_deg"] * DEG, 0.0, 0.0])))
    q = quat_mult(q, rotvec_to_quat(np.array([0.0, site["roll_deg"] * DEG, 0.0])))
    return [float(x) for x in q]


def imu_label(scn: Scenario) -> str:
    """The IMU as a user named it: the grade, and any sigma the scenario changed."""
    grade = scn["scenario"]["imu_grade"]
    given = scn.given("imu")
    changed = [f"{k}={given[k]:g}" for k, f in SCHEMA["imu"].items() if k in given and f.port in _GRADE_PORTS]
    return f"{grade} with " + ", ".join(changed) if changed else grade


_GRADE_PORTS = frozenset(IMU_GRADES["mimu"].values())


def _section_values(scn: Scenario, section: str, resolved: dict[str, dict[str, Any]],
                    defaults: dict[str, Any] | None = None) -> dict[str, Any]:
    """SI values of a block's own-section and mirrored parameters: port default, then the
    mirrored block's resolved value, then ``defaults`` (the IMU grade), then the scenario."""
    out: dict[str, Any] = {}
    given = scn.given(section)
    for key, f in SCHEMA[section].items():
        if key in given and given[key] != "auto":
            v = given[key]
            out[f.port] = ([f.to_si(x) for x in v] if isinstance(v, list) else f.to_si(v)) if f.to_si else v
            if f.min_size:  # a variable-length list: padded to its port's size, its length to its count port
                port = next(p for p in BLOCKS[section].PORTS if p.name == f.port)
                out[port.count_port] = len(v)
                out[f.port] = list(out[f.port]) + [0.0] * (f.size - len(v))
        elif f.mirrors:
            blk, port = f.mirrors.split(".")
            if port in resolved[blk]:
                out[f.port] = resolved[blk][port]
            else:  # the mirrored block is not completed yet (the vehicle): its port default
                out[f.port] = next(p.start for p in BLOCKS[blk].ports("parameter") if p.name == port)
        elif defaults and f.port in defaults:
            out[f.port] = defaults[f.port]
    return out


def _turntable_home(vehicle: dict[str, Any], seed: int, q_lc):
    """The turntable's home-angle error of a traverse: drawn once from ``turntable_home_error_sigma``
    (a child of the vehicle's seed that its block does not use) unless the scenario sets it; the filter
    then starts from the case's attitude, the body's turned by it about the case z axis."""
    sig = vehicle.get("turntable_home_error_sigma_rad", 0.0)
    if sig > 0.0 and "turntable_home_error_rad" not in vehicle:
        vehicle["turntable_home_error_rad"] = float(
            sig * np.random.Generator(np.random.PCG64([seed, 2])).standard_normal())
    d = vehicle.get("turntable_home_error_rad", 0.0)
    if not d:
        return q_lc
    return [float(x) for x in quat_mult(np.asarray(q_lc, dtype=float), rotvec_to_quat(np.array([0.0, 0.0, d])))]


def _complete(out: dict[str, Any], block: str) -> dict[str, Any]:
    """Every parameter of a block, the port default where nothing else set it (so that the SSD
    lists them all and an edit there changes what it says)."""
    for p in BLOCKS[block].ports("parameter"):
        out.setdefault(p.name, p.start)
    return out


def site(scn: Scenario) -> tuple[float, float]:
    """The site's (lat_deg, lon_deg): the scenario's, or drawn from the seed (``[site] random``)."""
    st = scn["site"]
    if st["random"] == "none":
        return st["lat_deg"], st["lon_deg"]
    lo, hi = st.get("lat_range_deg", [-90.0, 90.0])
    # a child of the scenario seed that no component uses (they take children 0..5)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(scn.seed).spawn(len(COMPONENTS) + 1)[-1]))
    u = rng.uniform(math.sin(math.radians(lo)), math.sin(math.radians(hi)))  # uniform over the area
    return math.degrees(math.asin(u)), float(rng.uniform(0.0, 360.0))


def resolve(scn: Scenario) -> dict[str, dict[str, Any]]:
    """SI parameter values of every block (port name -> value).

    Parameters the scenario leaves alone keep their port defaults, except the
    IMU's error sigmas, which default to ``[scenario] imu_grade`` (the one place
    a grade becomes numbers is :meth:`sains.instruments.ImuGrade.values`), the
    filter's sensor models, which default to the sensors' own values, the
    world's models (:func:`orchestrator.truth.resolve_truth`) and the filter's
    ``"auto"`` sigmas (:func:`orchestrator.truth.auto_sigmas`).
    """
    if scn._params is None:
        scn._params = _resolve(scn)
    return copy.deepcopy(scn._params)


def _resolve(scn: Scenario) -> dict[str, dict[str, Any]]:
    from .truth import auto_sigmas, resolve_truth

    s = scn["scenario"]
    seeds = component_seeds(scn.seed)
    lat_deg, lon_deg = site(scn)
    lat, lon, h = lat_deg * DEG, lon_deg * DEG, scn["site"]["h_m"]
    q_lc = _case_quaternion(scn["site"])
    common = {"body": s["body"], "epoch_utc": s["epoch_utc"]}
    out: dict[str, dict[str, Any]] = {}
    out["vehicle"] = {**common, "lat_rad": lat, "lon_rad": lon, "h_m": h, "q_lc": q_lc,
                      **_section_values(scn, "vehicle", out), "seed": seeds["vehicle"]}
    legs = scn.values.get("traverse", {}).get("legs")
    if legs:  # the start attitude is the terrain's: the filter starts from it too
        from .traverse import vehicle_values

        out["vehicle"].update(vehicle_values(legs, out["vehicle"], s["body"]))
        q_lc = _turntable_home(out["vehicle"], seeds["vehicle"], out["vehicle"]["q_lc"])
    out["imu"] = {**_section_values(scn, "imu", out, IMU_GRADES[s["imu_grade"]].values()), "seed": seeds["imu"]}
    out["star_sensor"] = {**common, **_section_values(scn, "star_sensor", out), "seed": seeds["star_sensor"]}
    out["altimeter"] = {**_section_values(scn, "altimeter", out), "seed": seeds["altimeter"]}
    out["odometer"] = {**_section_values(scn, "odometer", out), "seed": seeds["odometer"]}
    faults = check_fault_table(scn.values.get("faults", []))
    for f in faults:
        if f.start_s >= s["duration_s"]:
            raise SainsInputError("scenario faults.start_s", f.start_s,
                                  f"must be inside the run (duration_s = {s['duration_s']:g})")
    for blk in ("imu", "star_sensor", "altimeter", "odometer"):
        out[blk]["faults"] = encode_faults([f for f in faults if CHANNELS[f.component] == blk])
    for blk in ("imu", "star_sensor", "altimeter", "odometer"):  # complete, so the filter's mirrors see every value
        _complete(out[blk], blk)
    ekf = _complete({**common, "lat0_rad": lat, "lon0_rad": lon, "h0_m": h, "v0_l_mps": [0.0, 0.0, 0.0],
                     "q_lc0": q_lc, "seed": seeds["ekf"], **_section_values(scn, "ekf", out)}, "ekf")
    world = resolve_truth(scn, ekf)
    out["vehicle"].update(world["vehicle"])
    out["star_sensor"].update(world["star_sensor"])
    # the filter's parameters the scenario sets itself (a number, not "auto")
    set_by_user = {SCHEMA["ekf"][k].port for k, v in scn.given("ekf").items() if v != "auto"}
    for port, value in auto_sigmas(scn, world, ekf, seeds).items():
        if port not in set_by_user:
            ekf[port] = value
    # a sensor whose systematic errors are switched off has none for the filter to estimate
    for blk, prefix, names in (("imu", "", _GRADE_SYSTEMATIC), ("star_sensor", "star_", _STAR_SYSTEMATIC)):
        if not out[blk]["errors_enabled"]:
            for n in names:
                if prefix + n not in set_by_user:
                    ekf[prefix + n] = 0.0
    turning = out["vehicle"].get("attitude_profile", "static") != "static" or bool(legs)
    if turning and "motion_corrections" not in set_by_user:
        ekf["motion_corrections"] = True  # a turning case needs them (sains.ins.Mechanization)
    out["ekf"] = ekf
    _complete(out["vehicle"], "vehicle")
    _check_pole(scn, lat, ekf)
    return out


#: the site must lie this many initial position sigmas from a pole: the filter's latitude-longitude
#: mechanization divides by cos(lat), and an initial error that reaches the pole breaks it.  Measured
#: (mars_ln100s site, 600 s): 89 deg N (59 km from the pole, 5.9 sigma of 10 km) consistent, NEES 5.6;
#: 89.9 deg N (5.9 km, 0.6 sigma) 1349 of 1500 star updates rejected; 89.99 deg N aborts.
POLE_MARGIN_SIGMAS = 5.0


def _check_pole(scn: Scenario, lat_rad: float, ekf: dict) -> None:
    from sains.bodies import get_body

    body = get_body(scn["scenario"]["body"], ekf["pck"])
    dist_m = body.a_m * (math.pi / 2 - abs(lat_rad))
    need_m = POLE_MARGIN_SIGMAS * max(ekf["init_sigma_north_m"], ekf["init_sigma_east_m"])
    if dist_m < need_m:
        raise SainsInputError("scenario site.lat_deg", round(math.degrees(lat_rad), 9),
                              f"is {dist_m / 1e3:.3g} km from the pole; the filter's latitude-longitude "
                              f"mechanization needs {need_m / 1e3:.3g} km ({POLE_MARGIN_SIGMAS:g} initial "
                              f"position sigmas): at most {90 - math.degrees(need_m / body.a_m):.4f} deg")


_GRADE_SYSTEMATIC = ("accel_bias_sigma_mps2", "accel_scale_sigma", "accel_nonorth_sigma_rad",
                     "gyro_bias_sigma_radps", "gyro_scale_sigma", "gyro_nonorth_sigma_rad")
_STAR_SYSTEMATIC = ("bias_sigma", "scale_sigma", "nonorth_sigma_rad")
