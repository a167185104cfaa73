"""User-facing errors.

Every error a user can cause (a bad argument, a bad file, a value out of
range) is a :class:`SainsInputError`.  Its message is one line that names the
field, the value and what is allowed, so that command-line tools can print it
without a traceback and exit with status 2.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

__all__ = ["SainsInputError", "check_range", "check_finite", "check_choice"]


class SainsInputError(ValueError):
    """A user error: bad input, bad file, value out of its allowed range."""

    def __init__(self, field: str, value: Any, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field}={_short(value)}: {allowed}")


def _short(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 80 else text[:77] + "..."


def check_finite(field: str, value: float) -> float:
    """Return ``float(value)`` or raise if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise SainsInputError(field, value, "must be a finite number") from None
    if not math.isfinite(x):
        raise SainsInputError(field, value, "must be a finite number")
    return x


def check_range(field: str, value: float, lo: float | None = None, hi: float | None = None,
                lo_open: bool = False, hi_open: bool = False) -> float:
    """Return ``float(value)`` if finite and inside ``[lo, hi]`` (or open ends)."""
    x = check_finite(field, value)
    bad = (lo is not None and (x < lo or (lo_open and x == lo))) or (
        hi is not None and (x > hi or (hi_open and x == hi)))
    if bad:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise SainsInputError(field, value, f"allowed range is {left}{lo_s}, {hi_s}{right}")
    return x


def check_choice(field: str, value: Any, choices: Iterable[Any]) -> Any:
    """Return ``value`` if it is one of ``choices``."""
    choices = list(choices)
    if value not in choices:
        raise SainsInputError(field, value, "allowed values are " + ", ".join(map(str, choices)))
    return value
