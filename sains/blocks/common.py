"""Ports and helpers shared by several blocks."""

from __future__ import annotations

import numpy as np

from ..bodies import BODY_NAMES, get_body
from ..block import Port, boolean, integer, real, string
from ..errors import SainsInputError
from ..timescales import utc_to_tdb_s

DEFAULT_EPOCH_UTC = "2030-01-01T00:00:00"
GRAVITY_FIELDS = ("default", "normal", "gmm3", "grgm1200l", "lp165p")
SEED_MAX = 2**31 - 1
#: most sub-intervals of a communication step (the vehicle's, the IMU's and the filter's
#: ``*_sub_*`` arrays): a 1 s step holds ten 0.1 s intervals
SUB_MAX = 10
#: a step's start within this fraction of its time of a multiple of its sub-interval is on their grid
_GRID_TOL = 1e-9


def checked_sub_count(instance: str, name: str, value) -> int:
    """A sub-interval count input: 0 (not connected) to :data:`SUB_MAX`; anything else is an error that
    names it (a source claiming more sub-intervals than the arrays hold would lose increments)."""
    n = int(value)
    if not 0 <= n <= SUB_MAX:
        raise SainsInputError(f"{instance} input {name}", n,
                              f"allowed range is 0 to {SUB_MAX} (the sub-interval arrays hold {SUB_MAX})")
    return n


def sub_interval_bounds(t_s: float, dt_s: float, n: int) -> list[float]:
    """The n + 1 bounds of n equal sub-intervals of the step ``[t_s, t_s + dt_s]``: on the grid
    ``k * dt_s / n`` when the step starts on it (a fixed-step master), so that the times do not depend
    on how the steps are grouped into communication steps nor on how the master adds them up; else
    ``t_s + j * dt_s / n``, the last ``t_s + dt_s``."""
    h = dt_s / n
    k = round(t_s / h)
    if abs(k * h - t_s) <= _GRID_TOL * max(1.0, abs(t_s)):
        return [(k + j) * h for j in range(n + 1)]
    return [t_s + j * h for j in range(n)] + [t_s + dt_s]


def body_ports(model_origin: str) -> tuple[Port, ...]:
    """Body, epoch and rotation model.  ``model_origin`` says whose rotation model it is: "truth"
    (the world's, set from ``[truth]``) or "" (the block's own section, e.g. the filter's)."""
    return (
        string("body", "parameter", "mars", "central body", choices=BODY_NAMES, origin="scenario"),
        string("pck", "parameter", "pck00008.tpc",
               "NAIF text PCK with the IAU rotation model (pck00008.tpc = IAU 2000, the paper's)",
               origin=model_origin),
        string("epoch_utc", "parameter", DEFAULT_EPOCH_UTC, "UTC of simulation time 0 (ISO 8601)",
               origin="scenario"),
    )


def seed_port(description: str) -> Port:
    return integer("seed", "parameter", 1, description, min=0, max=SEED_MAX, origin="seed")


def gravity_ports(what: str, origin: str) -> tuple[Port, ...]:
    return (
        string("gravity_field", "parameter", "default",
               f"{what} gravity field: default (the body's), normal (Somigliana), gmm3, grgm1200l, lp165p",
               choices=GRAVITY_FIELDS, origin=origin),
        integer("gravity_degree", "parameter", 5, f"{what} spherical-harmonic degree and order", min=0, max=165,
                origin=origin),
    )


def mirror_ports(block_cls, names, prefix: str, what: str) -> tuple[Port, ...]:
    """The filter's model of another block's parameters: copies of its ports.

    Each copy is named ``prefix + name``, keeps the unit, range and default of the
    original (declared once, there), and records its origin so that a scenario
    gives it the original's value unless the filter's section overrides it.  The copies are fixed
    parameters (the filter builds its model at initialisation), even where the original is tunable.
    """
    import dataclasses

    ports = {p.name: p for p in block_cls.PORTS}
    return tuple(dataclasses.replace(ports[n], name=prefix + n, description=f"{what}: {ports[n].description}",
                                     origin=f"{block_cls.NAME}.{n}", variability="") for n in names)


def resolve_body(block):
    """(Body, epoch TDB seconds) from a block's body/pck/epoch_utc parameters."""
    body = get_body(block.param("body"), block.param("pck"))
    try:
        epoch = utc_to_tdb_s(block.param("epoch_utc"))
    except SainsInputError as exc:
        raise SainsInputError(f"{block.instance_name}.epoch_utc", exc.value, exc.allowed) from None
    return body, epoch


def make_gravity(block, body, tail: str = "none", seed: int = 0):
    """The gravity model named by a block's gravity_field/gravity_degree (and a synthetic tail)."""
    from ..gravity import GravityModel, load_field

    key = block.param("gravity_field")
    if key == "default":
        key = body.default_gravity
    try:
        if tail == "kaula" and key != "normal":
            from ..gravity_spectrum import field_with_tail, make_tail

            field = load_field(key, block.param("gravity_degree"))
            return GravityModel(body, field_with_tail(field, make_tail(field, TAIL_DEGREE, seed)))
        return GravityModel(body, key, None if key == "normal" else block.param("gravity_degree"))
    except SainsInputError as exc:
        raise SainsInputError(f"{block.instance_name}.{exc.field}", exc.value, exc.allowed) from None


#: degree of the synthetic (Kaula) tail: a 30 km half-wavelength; beyond it the fitted law leaves
#: a third of the deflection variance above degree 120 on Mars (sains.gravity_spectrum)
TAIL_DEGREE = 360


def unit_quaternion(block, name: str) -> np.ndarray:
    q = np.asarray(block.param(name), dtype=float)
    n = float(np.linalg.norm(q))
    if not abs(n - 1.0) < 1e-6:
        raise SainsInputError(f"{block.instance_name}.{name}", q.tolist(), "must be a unit quaternion (norm 1)")
    return q / n


def triad_truth_ports(prefix: str, what: str, bias_unit: str, bias_suffix: str) -> tuple[Port, ...]:
    return (
        real(f"{prefix}_bias_true{bias_suffix}", "output", 0.0, bias_unit, f"true {what} bias", shape=(3,)),
        real(f"{prefix}_scale_true", "output", 0.0, "1", f"true {what} scale-factor errors", shape=(3,)),
        real(f"{prefix}_nonorth_true_rad", "output", 0.0, "rad",
             f"true {what} non-orthogonality [xy, xz, yx, yz, zx, zy]", shape=(6,)),
    )


__all__ = ["body_ports", "seed_port", "mirror_ports", "gravity_ports", "resolve_body", "make_gravity", "unit_quaternion",
           "triad_truth_ports", "real", "integer", "boolean", "string", "DEFAULT_EPOCH_UTC"]
