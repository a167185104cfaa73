"""Scheduled sensor faults, applied inside the sensor blocks.

A scenario's ``[[faults]]`` entries reach each sensor block as one String
parameter, ``faults``: a compact JSON list (:func:`encode_faults`), checked by
:func:`parse_faults` when the scenario is loaded and again when the block
initialises, so that the same schedule works in-process, in the FMUs and in
third-party masters.  Each entry has

``component``
    ``accelerometer`` or ``gyro`` (the IMU block), ``star_sensor``,
    ``altimeter`` or ``odometer``;
``kind``
    see :data:`KINDS`;
``start_s``, ``duration_s``
    the window ``start_s <= t < start_s + duration_s`` (simulation time of the
    sample; ``duration_s`` omitted: to the end of the run);
``magnitude``, ``rate``
    as the kind needs, in the SI unit of the channel (:data:`CHANNEL_UNIT`):
    m/s2 for the accelerometer, rad/s for the gyro, unit-vector units (rad)
    for the star camera, m for the altimeter, m/s for the odometer; seconds
    for ``time_tag_jump``; a fraction for ``scale_step``; ``rate`` is a
    probability per sample (per star for the star camera).

The faults act on what the sensor outputs, after its own error model:

==================  ===============================================================
outage              no data: the IMU reports an empty interval (``dt_imu_s = 0``),
                    the camera empty frames, the altimeter/odometer invalid samples
stuck               the output frozen at its last value before the window, or at
                    ``magnitude`` (per axis) when given
saturation          each axis clipped to ``[-magnitude, magnitude]``
bias_step           ``+ magnitude`` on every axis
scale_step          ``* (1 + magnitude)``
outliers            with probability ``rate``, ``+ magnitude * N(0, 1)`` per axis
misidentification   with probability ``rate`` per star, the HIP number of another
                    catalogue star (the vector stays the true star's)
nan                 NaN outputs
time_tag_jump       the sample's time tag ``+ magnitude`` seconds
==================  ===============================================================

Random draws come from the block's own generator ``PCG64([seed, FAULT_STREAM])``,
apart from its measurement noise: a schedule whose window has not begun
changes nothing.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from .block import string
from .errors import SainsInputError

__all__ = ["Fault", "KINDS", "CHANNELS", "CHANNEL_UNIT", "parse_faults", "encode_faults", "faults_port",
           "FaultSet", "check_fault_table", "MAX_FAULTS"]

#: sensor channel -> the block that carries it
CHANNELS = {"accelerometer": "imu", "gyro": "imu", "star_sensor": "star_sensor", "altimeter": "altimeter",
            "odometer": "odometer"}
CHANNEL_UNIT = {"accelerometer": "m/s2", "gyro": "rad/s", "star_sensor": "1", "altimeter": "m", "odometer": "m/s"}
_ALL = tuple(CHANNELS)
#: kind -> (channels it applies to, magnitude: "required"/"optional"/"none", rate: "required"/"none")
KINDS = {
    "outage": (_ALL, "none", "none"),
    "stuck": (_ALL, "optional", "none"),
    "saturation": (("accelerometer", "gyro", "altimeter", "odometer"), "required", "none"),
    "bias_step": (_ALL, "required", "none"),
    "scale_step": (_ALL, "required", "none"),
    "outliers": (_ALL, "required", "required"),
    "misidentification": (("star_sensor",), "none", "required"),
    "nan": (_ALL, "none", "none"),
    "time_tag_jump": (("star_sensor", "altimeter", "odometer"), "required", "none"),
}
#: the block generator's stream of the fault draws (its other streams: 0 noise, 2 catalogue, 3 time)
FAULT_STREAM = 7
#: bounds of a schedule (the port is a string a user may write by hand)
MAX_FAULTS = 100
MAX_TEXT = 64 * 1024
_KEYS = ("component", "kind", "start_s", "duration_s", "magnitude", "rate")
#: largest |magnitude| accepted, per channel unit (far beyond any real fault; keeps arithmetic finite)
_MAG_MAX = 1e9


@dataclass(frozen=True)
class Fault:
    component: str
    kind: str
    start_s: float
    duration_s: float  # inf: to the end of the run
    magnitude: float | None = None
    rate: float | None = None

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s

    def as_dict(self) -> dict:
        d = {"component": self.component, "kind": self.kind, "start_s": self.start_s}
        if math.isfinite(self.duration_s):
            d["duration_s"] = self.duration_s
        if self.magnitude is not None:
            d["magnitude"] = self.magnitude
        if self.rate is not None:
            d["rate"] = self.rate
        return d


def _number(where: str, key: str, v, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise SainsInputError(f"{where}.{key}", v, "must be a finite number")
    v = float(v)
    if not lo <= v <= hi:
        raise SainsInputError(f"{where}.{key}", v, f"allowed range is [{lo:g}, {hi:g}]")
    return v


def check_fault(entry, where: str) -> Fault:
    """One checked fault from a table (a ``[[faults]]`` entry or a decoded JSON object)."""
    if not isinstance(entry, dict):
        raise SainsInputError(where, entry, "must be a table with component, kind, start_s, ...")
    for k in entry:
        if k not in _KEYS:
            raise SainsInputError(f"{where}.{k}", entry[k], "unknown key; allowed keys are " + ", ".join(_KEYS))
    comp, kind = entry.get("component"), entry.get("kind")
    if comp not in CHANNELS:
        raise SainsInputError(f"{where}.component", comp, "allowed values are " + ", ".join(CHANNELS))
    if kind not in KINDS:
        raise SainsInputError(f"{where}.kind", kind, "allowed values are " + ", ".join(KINDS))
    channels, mag_rule, rate_rule = KINDS[kind]
    if comp not in channels:
        raise SainsInputError(f"{where}.kind", kind, f"does not apply to {comp}; it applies to " + ", ".join(channels))
    if "start_s" not in entry:
        raise SainsInputError(f"{where}.start_s", None, "is required (simulation time the fault begins)")
    start = _number(where, "start_s", entry["start_s"], 0.0, 1e8)
    dur = _number(where, "duration_s", entry["duration_s"], 1e-9, 1e8) if "duration_s" in entry else math.inf
    mag = rate = None
    if "magnitude" in entry:
        if mag_rule == "none":
            raise SainsInputError(f"{where}.magnitude", entry["magnitude"], f"does not apply to kind {kind}")
        lo = 0.0 if kind in ("saturation", "outliers") else -_MAG_MAX
        lo = -1.0 + 1e-9 if kind == "scale_step" else lo
        mag = _number(where, "magnitude", entry["magnitude"], lo, _MAG_MAX)
    elif mag_rule == "required":
        unit = "s" if kind == "time_tag_jump" else "1" if kind == "scale_step" else CHANNEL_UNIT[comp]
        raise SainsInputError(f"{where}.magnitude", None, f"is required for kind {kind} (in {unit})")
    if "rate" in entry:
        if rate_rule == "none":
            raise SainsInputError(f"{where}.rate", entry["rate"], f"does not apply to kind {kind}")
        rate = _number(where, "rate", entry["rate"], 0.0, 1.0)
    elif rate_rule == "required":
        raise SainsInputError(f"{where}.rate", None, f"is required for kind {kind} (probability per sample)")
    return Fault(comp, kind, start, dur, mag, rate)


def check_fault_table(entries, where: str = "scenario faults") -> tuple[Fault, ...]:
    """Every fault of a ``[[faults]]`` array, checked."""
    if not isinstance(entries, list):
        raise SainsInputError(where, entries, "must be an array of tables ([[faults]])")
    if len(entries) > MAX_FAULTS:
        raise SainsInputError(where, f"{len(entries)} entries", f"at most {MAX_FAULTS} faults")
    return tuple(check_fault(e, f"{where}[{k + 1}]") for k, e in enumerate(entries))


def encode_faults(faults) -> str:
    """The compact JSON of the ``faults`` port ("" for none)."""
    if not faults:
        return ""
    return json.dumps([f.as_dict() for f in faults], separators=(",", ":"), allow_nan=False)


def parse_faults(text: str, where: str = "faults") -> tuple[Fault, ...]:
    """Decode and check a ``faults`` port value."""
    if not isinstance(text, str):
        raise SainsInputError(where, text, "must be a string (a JSON list of faults)")
    if not text.strip():
        return ()
    if len(text) > MAX_TEXT:
        raise SainsInputError(where, f"{len(text)} characters", f"at most {MAX_TEXT} characters")
    try:
        data = json.loads(text, parse_constant=lambda c: float("nan"))
    except (json.JSONDecodeError, RecursionError) as exc:
        raise SainsInputError(where, text, f"is not valid JSON ({exc.__class__.__name__})") from None
    return check_fault_table(data, where)


def faults_port():
    """The ``faults`` String parameter of a sensor block (set from ``[[faults]]``)."""
    return string("faults", "parameter", "", "fault schedule: a JSON list of {component, kind, start_s, "
                  "duration_s, magnitude, rate} (sains.faults; set from the scenario's [[faults]])",
                  origin="scenario")


class FaultSet:
    """The faults of one block and what they remember (last good outputs, their generator)."""

    def __init__(self, faults, seed: int):
        self.faults = tuple(faults)
        self.rng = np.random.Generator(np.random.PCG64([int(seed), FAULT_STREAM]))
        self.held: dict[str, list] = {}  # channel -> the last output before a stuck window

    @classmethod
    def for_block(cls, block) -> "FaultSet":
        return cls(parse_faults(block.param("faults"), f"{block.instance_name}.faults"), block.param("seed"))

    def __bool__(self) -> bool:
        return bool(self.faults)

    def active(self, t_s: float, channel: str) -> list[Fault]:
        return [f for f in self.faults if f.component == channel and f.active(t_s)]

    # -- the generic value faults ----------------------------------------------------------
    def apply_values(self, t_s: float, channel: str, x: np.ndarray) -> tuple[np.ndarray, bool]:
        """Apply the value faults of ``channel`` at ``t_s`` to ``x`` (a rate or a sample, per axis).
        Returns (x', outage).  Remembers ``x`` as the last good value when no fault is active."""
        act = self.active(t_s, channel)
        if not act:
            self.held[channel] = np.asarray(x, dtype=float).tolist()
            return x, False
        x = np.array(x, dtype=float)
        outage = False
        for f in act:
            k = f.kind
            if k == "outage":
                outage = True
            elif k == "stuck":
                held = self.held.get(channel)
                x = np.full_like(x, f.magnitude) if f.magnitude is not None else (
                    np.array(held) if held is not None else x)
            elif k == "saturation":
                x = np.clip(x, -f.magnitude, f.magnitude)
            elif k == "bias_step":
                x = x + f.magnitude
            elif k == "scale_step":
                x = x * (1.0 + f.magnitude)
            elif k == "outliers":
                hit = self.rng.random(x.shape[0] if x.ndim else 1) < f.rate
                x = x + np.where(hit, f.magnitude * self.rng.standard_normal(hit.shape), 0.0).reshape(x.shape)
            elif k == "nan":
                x = np.full_like(x, np.nan)
        return x, outage

    def apply_star_frame(self, t_s: float, hip: np.ndarray, s_c: np.ndarray, valid: np.ndarray,
                         catalogue_hip: np.ndarray) -> float:
        """Apply the star camera's faults to a frame's slots (in place).  Returns the time-tag shift."""
        act = self.active(t_s, "star_sensor")
        if not act:
            self.held["star_sensor"] = [hip.tolist(), s_c.ravel().tolist(), valid.tolist()]
            return 0.0
        shift = 0.0
        for f in act:
            k = f.kind
            on = valid != 0
            if k == "outage":
                hip[:], s_c[:], valid[:] = 0, 0.0, 0
            elif k == "stuck":
                held = self.held.get("star_sensor")
                if held is not None:
                    hip[:], valid[:] = held[0], held[2]
                    s_c[:] = np.reshape(held[1], s_c.shape)
            elif k == "bias_step":
                s_c[on] += f.magnitude
            elif k == "scale_step":
                s_c[on] *= 1.0 + f.magnitude
            elif k == "outliers":
                hit = on & (self.rng.random(len(on)) < f.rate)
                s_c[hit] += f.magnitude * self.rng.standard_normal((int(hit.sum()), 3))
            elif k == "misidentification":
                hit = on & (self.rng.random(len(on)) < f.rate)
                for j in np.flatnonzero(hit):
                    pick = hip[j]
                    while pick == hip[j] and len(catalogue_hip) > 1:
                        pick = catalogue_hip[self.rng.integers(len(catalogue_hip))]
                    hip[j] = pick
            elif k == "nan":
                s_c[on] = np.nan
            elif k == "time_tag_jump":
                shift += f.magnitude
        return shift

    def time_shift(self, t_s: float, channel: str) -> float:
        return sum(f.magnitude for f in self.active(t_s, channel) if f.kind == "time_tag_jump")

    # -- state -----------------------------------------------------------------------------
    def get_state(self) -> dict:
        from .block import rng_state
        return {"rng": rng_state(self.rng), "held": {k: list(v) for k, v in self.held.items()}}

    def set_state(self, st: dict) -> None:
        from .block import rng_from_state
        self.rng = rng_from_state(st["rng"])
        self.held = {k: list(v) for k, v in st["held"].items()}
