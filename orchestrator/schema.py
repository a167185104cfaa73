"""The scenario-file schema, generated from the blocks' ports.

A block's parameter is declared once, as a :class:`sains.block.Port` (default,
range, SI unit, description, and the unit a user writes).  The section of a
scenario file named after a block holds every parameter of that block whose
``origin`` is its own section, keyed by :func:`sains.units.user_key` (the port
name with the user unit's suffix: ``accel_bias_sigma_mps2`` in mg is
``accel_bias_sigma_mg``).  A filter parameter that mirrors another block's
(``origin = "imu.accel_bias_sigma_mps2"``) defaults to that block's value and
may be overridden in ``[ekf]``.  The remaining sections (``[scenario]``,
``[site]``, ``[truth]``, component swaps) describe the whole system and are
declared here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from sains.blocks import BLOCKS
from sains.blocks.common import SUB_MAX
from sains.errors import SainsInputError
from sains.units import USER_UNITS, user_key

__all__ = ["Field", "build_schema", "SCHEMA", "RENAMED", "RETIRED_SECTIONS", "check_value", "NUM", "AUTO",
           "COMPONENTS", "block_fields", "truth_fields", "user_default"]

COMPONENTS = ("vehicle", "imu", "star_sensor", "altimeter", "odometer", "ekf")
NUM = (int, float)


@dataclass(frozen=True)
class Field:
    """One key of a scenario file."""

    key: str
    type: Any  # bool, int, NUM, str, list, dict
    default: Any = None  # in the user unit; None = absent unless given
    lo: float | None = None
    hi: float | None = None
    choices: tuple = ()
    size: int = 0  # list length
    unit: str = ""  # the unit the user writes
    description: str = ""
    port: str = ""  # the block port it sets ("" = not a block parameter)
    to_si: Callable[[float], float] | None = None
    mirrors: str = ""  # "<block>.<port>" whose value is the default
    min_size: int = 0  # a variable-length list: min_size..size entries (0: exactly size)


def _factor(port) -> float:
    return USER_UNITS[port.user_unit].to_si(1.0) if port.user_unit else 1.0


def user_default(port):
    """A port's default in its user unit (for display; runs use the SI default itself)."""
    f = _factor(port)
    start = port.start
    if isinstance(start, (list, tuple)):
        return [x / f for x in start] if f != 1.0 else list(start)
    return start / f if (f != 1.0 and port.type == "Real") else start


#: scenario values that may be "auto" (worked out from the other models by :mod:`orchestrator.truth`)
AUTO = "auto|number"


def _port_field(p, default=Ellipsis) -> Field:
    """The scenario key of one port."""
    key = user_key(p.name, p.unit, p.user_unit)
    f = _factor(p)
    unit = p.user_unit or p.unit
    conv = USER_UNITS[p.user_unit].to_si if p.user_unit else None
    lo = None if p.min is None else p.min / f
    hi = None if p.max is None else p.max / f
    if p.type == "Boolean":
        typ = bool
    elif p.type == "Integer":
        typ = int
    elif p.type == "String":
        typ = str
    elif p.shape:
        typ = list
    else:
        typ = NUM
    return Field(key, typ, user_default(p) if default is Ellipsis else default, lo, hi, tuple(p.choices),
                 p.size if p.shape else 0, "" if unit == "1" else unit, p.description, p.name, conv, p.origin,
                 p.min_count)


def block_fields(block_cls) -> dict[str, Field]:
    """The scenario keys of one block's own section, from its ports."""
    out: dict[str, Field] = {}
    for p in block_cls.ports("parameter"):
        if p.origin and "." not in p.origin:
            continue  # set by the assembly from [scenario], [site], [truth] or the seed
        f = _port_field(p)
        if p.name in AUTO_PORTS.get(block_cls.NAME, ()):
            f = Field(f.key, AUTO, "auto", f.lo, f.hi, (), 0, f.unit, f.description + " (auto: from the models)",
                      f.port, f.to_si, f.mirrors)
        out[f.key] = f
    return out


#: filter parameters whose scenario default is "auto": what the filter should carry for the
#: difference between its models and the world's, worked out from both
AUTO_PORTS = {"ekf": ("deflection_sigma_rad", "gravity_disturbance_sigma_mps2", "pf_rotation_sigma_rad", "time_tag_bias_sigma_s",
                      "time_tag_jitter_sigma_s", "catalogue_sigma_rad")}


def truth_fields(blocks) -> dict[str, Field]:
    """``[truth]``: the world's models, the parameters of the truth blocks with origin "truth".

    A key may set the same port of several blocks (``pck``: the vehicle's and the star
    camera's).  Defaults depend on ``mode`` and the body, so they are applied by
    :func:`orchestrator.truth.resolve_truth`, not here.
    """
    out = {"mode": Field("mode", str, "independent", choices=("independent", "filter"),
                         description="independent: the world's own models (below); filter: the filter's "
                                     "models (the paper's assumption)")}
    for name in ("vehicle", "star_sensor"):
        for p in blocks[name].ports("parameter"):
            if p.origin == "truth" and p.name not in {f.port for f in out.values()}:
                f = _port_field(p, default=None)
                out[f.key] = f
    return out


def _f(key, typ, default=None, lo=None, hi=None, choices=(), size=0, unit="", description=""):
    return Field(key, typ, default, lo, hi, tuple(choices), size, unit, description)


#: The whole-system sections.
SYSTEM_SECTIONS: dict[str, dict[str, Field]] = {
    "scenario": {f.key: f for f in (
        _f("name", str, description="scenario name (letters, digits, '_', '-', '.')"),
        _f("description", str, "", description="one line on what the scenario is"),
        _f("paper_figure", str, "", description="the paper's figure this scenario reproduces"),
        _f("paper_sigma_horizontal_m", NUM, None, 0.0, 1e7, unit="m", description="the paper's final 1-sigma"),
        _f("beyond_paper_of", str, "", description="the paper case this scenario goes beyond (indexing, roving); "
                                                  "the report sets the two side by side"),
        _f("body", str, "mars", choices=("mars", "moon"), description="central body"),
        _f("epoch_utc", str, "2030-01-01T00:00:00", description="UTC of simulation time 0"),
        _f("imu_grade", str, "mimu", choices=("mimu", "ln100s"),
           description="IMU data sheet: the defaults of the [imu] error sigmas"),
        _f("seed", int, 1, 0, 2**63 - 1, description="scenario seed (every block's seed derives from it)"),
        _f("duration_s", NUM, 1000.0, 1e-6, 1e8, unit="s", description="simulated time"),
        _f("step_size_s", NUM, 0.1, 1e-4, 100.0, unit="s",
           description="time step: of the truth's step means, the IMU's increments and the filter's mechanization"),
        _f("substeps", AUTO, "auto", 1, SUB_MAX,
           description="steps of step_size_s inside one communication step (the vehicle, IMU and filter exchange "
                       "one array of them; the results are those of single steps); auto: the most that keep every "
                       "sensor sample, recorded row, checkpoint and the end on a communication point "
                       "(orchestrator.stepping.run_substeps)"),
        _f("record_interval_s", NUM, 1.0, 1e-4, 1e6, unit="s", description="time between recorded rows"),
        _f("coupling", str, "gauss-seidel", choices=("gauss-seidel", "jacobi"), description="master algorithm"),
    )},
    "site": {f.key: f for f in (
        _f("lat_deg", NUM, 0.0, -90.0, 90.0, unit="deg", description="planetodetic latitude"),
        _f("lon_deg", NUM, 0.0, -360.0, 360.0, unit="deg", description="east longitude"),
        _f("h_m", NUM, 0.0, -3e4, 1e5, unit="m", description="height above the ellipsoid"),
        _f("heading_deg", NUM, 0.0, -360.0, 360.0, unit="deg", description="case heading, clockwise from north"),
        _f("pitch_deg", NUM, 0.0, -90.0, 90.0, unit="deg", description="case pitch about east"),
        _f("roll_deg", NUM, 0.0, -180.0, 180.0, unit="deg", description="case roll about north"),
        _f("random", str, "none", choices=("none", "sphere"),
           description="sphere: each run draws its own site, uniform over the sphere's area (from its seed)"),
        _f("lat_range_deg", list, None, -90.0, 90.0, size=2, unit="deg",
           description="with random = sphere: the latitude band [lo, hi] to draw from"),
    )},

    # [[traverse.legs]]: a scripted traverse (orchestrator/traverse.py; the ranges are the vehicle's leg ports)
    "traverse": {"legs": _f("legs", "legs", description="drive legs (heading_deg, speed_mps, duration_s or "
                                                         "distance_m) and stop legs (stop_s, index)")},

    # component swaps: name = "path/to/other.fmu"
    "components": {c: _f(c, str, description="FMU that replaces this component") for c in COMPONENTS},
    # parameters of a swapped FMU by FMI scalar name (set after the scenario's own values for that
    # slot, of which only those the FMU has are set)
    "component_parameters": {c: _f(c, dict, description="FMI parameters of the swapped FMU") for c in COMPONENTS},
    # per-component communication-step multiples (multi-rate); by default each sensor steps at
    # its own sampling interval when that is a whole number of steps
    "step_multiple": {c: _f(c, int, None, 1, 100000, description="communication-step multiple")
                      for c in COMPONENTS},
}

#: Keys renamed since earlier releases: (section, old key) -> new key.  An old key is refused
#: with a line naming the new one.
RENAMED = {
    ("imu", "accel_bias_mg"): "accel_bias_sigma_mg",
    ("imu", "accel_scale_ppm"): "accel_scale_sigma_ppm",
    ("imu", "accel_nonorth_arcsec"): "accel_nonorth_sigma_arcsec",
    ("imu", "gyro_bias_deg_per_h"): "gyro_bias_sigma_deg_per_h",
    ("imu", "gyro_scale_ppm"): "gyro_scale_sigma_ppm",
    ("imu", "gyro_nonorth_arcsec"): "gyro_nonorth_sigma_arcsec",
    ("star_sensor", "boresight"): "boresight_c",
    ("star_sensor", "noise_arcsec"): "noise_sigma_arcsec",
    ("star_sensor", "bias_arcsec"): "bias_sigma_arcsec",
    ("star_sensor", "scale_ppm"): "scale_sigma_ppm",
    ("star_sensor", "nonorth_arcsec"): "nonorth_sigma_arcsec",
    ("star_sensor", "almanac_error_arcsec"): "almanac_error_sigma_arcsec",
    ("vehicle", "profile_axis"): "profile_axis_c",
    ("ekf", "sigma_north0_m"): "init_sigma_north_m",
    ("ekf", "sigma_east0_m"): "init_sigma_east_m",
    ("ekf", "sigma_up0_m"): "init_sigma_up_m",
    ("ekf", "sigma_v0_mps"): "init_sigma_v_mps",
    ("ekf", "sigma_tilt0_arcsec"): "init_sigma_tilt_arcsec",
    ("ekf", "sigma_heading0_arcsec"): "init_sigma_heading_arcsec",
    ("scenario", "pck"): "pck of [truth] (the world's) and of [ekf] (the filter's)",
}

#: Sections retired since earlier releases, and what replaced them.
RETIRED_SECTIONS = {
    "gravity": "was retired: use [truth] gravity_field / gravity_degree (the world's) and "
               "[ekf] gravity_field / gravity_degree (the filter's)",
}


def build_schema(blocks: dict[str, type] | None = None) -> dict[str, dict[str, Field]]:
    """Every section and key of a scenario file."""
    blocks = BLOCKS if blocks is None else blocks
    schema = dict(SYSTEM_SECTIONS)
    schema["truth"] = truth_fields(blocks)
    for name in COMPONENTS:
        schema[name] = block_fields(blocks[name])
    return {k: schema[k] for k in ("scenario", "site", "truth", *COMPONENTS, "traverse", "components",
                                  "component_parameters", "step_multiple")}


SCHEMA = build_schema()


def _fmt(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def check_value(schema: dict, section: str, key: str, value):
    """A checked value of ``section.key`` (user units), or one clear error."""
    spec = schema[section].get(key)
    where = f"scenario {section}.{key}"
    if spec is None:
        new = RENAMED.get((section, key))
        if new is not None:
            raise SainsInputError(where, value, f"was renamed: use {section}.{new}" if " " not in new
                                  else f"was retired: use the {new}")
        raise SainsInputError(where, value, "unknown key; allowed keys are " + ", ".join(schema[section]))
    typ = spec.type
    if typ == "legs":
        from .traverse import check_legs

        return check_legs(value)
    if typ == AUTO:
        if value == "auto":
            return value
        typ = NUM
    if typ is bool:
        if not isinstance(value, bool):
            raise SainsInputError(where, value, "must be true or false")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SainsInputError(where, value, "must be an integer")
    elif typ == NUM:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SainsInputError(where, value, 'must be "auto" or a number' if spec.type == AUTO
                                  else "must be a number")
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
        lo_n = spec.min_size or spec.size
        if not (isinstance(value, list) and lo_n <= len(value) <= spec.size and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value)):
            n = f"{lo_n} to {spec.size}" if lo_n < spec.size else f"{spec.size}"
            raise SainsInputError(where, value, f"must be a list of {n} finite numbers")
        value = [float(x) for x in value]
    if spec.choices and value not in spec.choices:
        raise SainsInputError(where, value, "allowed values are " + ", ".join(spec.choices))
    vals = value if isinstance(value, list) else [value] if typ in (int, NUM) else []
    for v in vals:
        # bounds converted from SI to the user unit may be off by an ulp: a relative 1e-12 margin
        if ((spec.lo is not None and v < spec.lo - 1e-12 * abs(spec.lo))
                or (spec.hi is not None and v > spec.hi + 1e-12 * abs(spec.hi))):
            lo = "-inf" if spec.lo is None else _fmt(spec.lo)
            hi = "inf" if spec.hi is None else _fmt(spec.hi)
            unit = f" {spec.unit}" if spec.unit else ""
            raise SainsInputError(where, value, f"allowed range is [{lo}, {hi}]{unit}")
    return value
