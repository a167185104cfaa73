"""``orchestrate --describe BLOCK``: every parameter of a block, as a user sets it.

One row per parameter: the scenario key (or where the value comes from), the
FMU variable, the user unit and the SI unit, the default and the allowed range,
all read from the block's ports and the generated schema, so the listing cannot
drift from what a run uses.
"""

from __future__ import annotations

from sains.blocks import BLOCKS
from sains.errors import SainsInputError

from .schema import SCHEMA, block_fields, user_default

__all__ = ["describe_block"]

_ORIGINS = {"scenario": "[scenario]", "site": "[site]", "truth": "[truth]", "seed": "[scenario] seed",
            "count": "the length of a list",
            "traverse": "[[traverse.legs]]"}


def _num(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return f"{x:.6g}"
    if isinstance(x, list):
        return "[" + ", ".join(_num(v) for v in x) + "]"
    return repr(x) if isinstance(x, str) else str(x)


def describe_block(name: str) -> str:
    """A plain-text table of a block's parameters."""
    cls = BLOCKS.get(name)
    if cls is None:
        raise SainsInputError("--describe", name, "unknown block; known blocks are " + ", ".join(BLOCKS))
    by_port = {f.port: f for f in block_fields(cls).values()}
    rows = [(f"[{name}] key", "FMU variable", "unit", "SI unit", "default", "range", "description")]
    for p in cls.ports("parameter"):
        f = by_port.get(p.name)
        if f is not None:
            key, unit = f.key, f.unit or "-"
            default = _num(user_default(p)) if not f.mirrors else "= " + f.mirrors
            lo, hi = f.lo, f.hi
        else:
            key, unit, default = f"(from {_ORIGINS[p.origin]})", "-", _num(p.start)
            lo, hi = p.min, p.max
        if p.choices:
            rng = " | ".join(p.choices)
        elif lo is not None or hi is not None:
            rng = f"[{_num(lo) if lo is not None else '-inf'}, {_num(hi) if hi is not None else 'inf'}]"
        else:
            rng = "-"
        rows.append((key, p.name, unit, p.unit or "-", default, rng, p.description))
    assert set(SCHEMA[name]) == {f.key for f in by_port.values()}
    widths = [max(len(r[k]) for r in rows) for k in range(6)]
    lines = [f"{name}: {cls.DESCRIPTION}", ""]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r[:6], widths)) + "  " + r[6] for r in rows]
    if name == "imu":
        lines += ["", "The error sigmas default to the data sheet named by [scenario] imu_grade "
                  "(the defaults above are the mimu's)."]
    return "\n".join(lines)
