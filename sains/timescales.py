"""UTC <-> TDB through a NAIF leap-second kernel.

Inside sains, time is TDB seconds past J2000 (``t_tdb_s``), SPICE's
"ephemeris time".  The conversion follows the model that the leap-second
kernel itself defines (NAIF "Time Required Reading", routine DELTET):

* ``TAI = UTC + DELTA_AT``, with ``DELTA_AT`` the kernel's table of leap
  seconds (37 s since 2017-01-01 in ``naif0012.tls``);
* ``TT = TAI + DELTA_T_A`` (32.184 s);
* ``TDB = TT + K sin(E)``, ``E = M + EB sin(M)``, ``M = M0 + M1 * t`` with
  ``K``, ``EB``, ``M0``, ``M1`` from the kernel (amplitude 1.657 ms).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from datetime import date, timedelta
from functools import lru_cache
from pathlib import Path

from .constants import SECONDS_PER_DAY
from .errors import SainsInputError
from .kernels import read_text_kernel

__all__ = ["LeapSeconds", "load_leap_seconds", "utc_to_tdb_s", "tdb_s_to_utc", "parse_utc"]

DEFAULT_LSK = "naif0012.tls"

_J2000_DATE = date(2000, 1, 1)  # the UTC calendar day of J2000 (epoch is 12:00 of it)
_MONTHS = {m: i for i, m in enumerate(
    ["JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT", "NOV", "DEC"], start=1)}
_UTC_RE = re.compile(
    r"^\s*(\d{4})-(\d{2})-(\d{2})(?:[T ](\d{2}):(\d{2})(?::(\d{2}(?:\.\d*)?))?)?\s*(?:Z|UTC)?\s*$",
    re.IGNORECASE)


@dataclass(frozen=True)
class LeapSeconds:
    """The contents of a leap-second kernel."""

    source: str
    delta_t_a_s: float
    k_s: float
    eb: float
    m0_rad: float
    m1_radps: float
    #: (first UTC day on which the value holds, TAI-UTC in seconds), ascending
    table: tuple[tuple[int, float], ...]

    def delta_at_s(self, day_number: int) -> float:
        """TAI - UTC on a UTC day (days since 2000-01-01)."""
        value = self.table[0][1]
        for first_day, dat in self.table:
            if day_number >= first_day:
                value = dat
            else:
                break
        return value

    def tdb_minus_tt_s(self, t_tt_s: float) -> float:
        """TDB - TT at TT seconds past J2000 (the kernel's periodic model)."""
        m = self.m0_rad + self.m1_radps * t_tt_s
        e = m + self.eb * math.sin(m)
        return self.k_s * math.sin(e)


def _lsk_date_to_day(value: str, source: str) -> int:
    m = re.match(r"^@(\d{4})-([A-Za-z]{3})-(\d{1,2})$", value)
    if not m or m.group(2).upper() not in _MONTHS:
        raise SainsInputError("leap-second kernel", source, f"malformed DELTA_AT date {value!r}")
    d = date(int(m.group(1)), _MONTHS[m.group(2).upper()], int(m.group(3)))
    return (d - _J2000_DATE).days


@lru_cache(maxsize=8)
def load_leap_seconds(path: str | Path = DEFAULT_LSK) -> LeapSeconds:
    """Read a NAIF leap-second kernel (default: the shipped ``naif0012.tls``)."""
    kv = read_text_kernel(path)
    src = str(path)
    try:
        dta = float(kv["DELTET/DELTA_T_A"][0])
        k = float(kv["DELTET/K"][0])
        eb = float(kv["DELTET/EB"][0])
        m0, m1 = (float(x) for x in kv["DELTET/M"][:2])
        raw = kv["DELTET/DELTA_AT"]
    except (KeyError, ValueError, TypeError):
        raise SainsInputError("leap-second kernel", src,
                              "must define DELTET/DELTA_T_A, K, EB, M and DELTA_AT") from None
    if len(raw) % 2 or not raw:
        raise SainsInputError("leap-second kernel", src, "DELTET/DELTA_AT must hold (value, @date) pairs")
    table = []
    for i in range(0, len(raw), 2):
        dat, when = raw[i], raw[i + 1]
        if not isinstance(dat, float) or not isinstance(when, str):
            raise SainsInputError("leap-second kernel", src, "DELTET/DELTA_AT must hold (value, @date) pairs")
        table.append((_lsk_date_to_day(when, src), dat))
    return LeapSeconds(src, dta, k, eb, m0, m1, tuple(sorted(table)))


def parse_utc(text: str) -> tuple[int, int, int, int, int, float]:
    """Parse an ISO-8601 UTC string into (year, month, day, hour, minute, second).

    Accepts ``YYYY-MM-DD``, ``YYYY-MM-DDTHH:MM[:SS[.fff]]`` with an optional
    ``Z``; a second of 60 is allowed (a leap second).
    """
    m = _UTC_RE.match(text) if isinstance(text, str) else None
    allowed = "expected ISO 8601 UTC such as 2030-01-01T00:00:00"
    if not m:
        raise SainsInputError("utc", text, allowed)
    y, mo, d = int(m.group(1)), int(m.group(2)), int(m.group(3))
    hh = int(m.group(4) or 0)
    mi = int(m.group(5) or 0)
    ss = float(m.group(6) or 0.0)
    try:
        date(y, mo, d)
    except ValueError:
        raise SainsInputError("utc", text, allowed + " (no such calendar date)") from None
    if hh > 23 or mi > 59 or ss >= 61.0:
        raise SainsInputError("utc", text, allowed + " (time of day out of range)")
    return y, mo, d, hh, mi, ss


def utc_to_tdb_s(utc: str, lsk: LeapSeconds | None = None) -> float:
    """TDB seconds past J2000 for an ISO UTC string."""
    lsk = lsk or load_leap_seconds()
    y, mo, d, hh, mi, ss = parse_utc(utc)
    day = (date(y, mo, d) - _J2000_DATE).days
    if ss >= 60.0 and lsk.delta_at_s(day + 1) == lsk.delta_at_s(day):
        raise SainsInputError("utc", utc, "second 60 is allowed only on a day that ends with a leap second")
    # UTC seconds of this instant counted from J2000 (12:00) of the same day count
    utc_s = (day - 0.5) * SECONDS_PER_DAY + hh * 3600.0 + mi * 60.0 + ss
    t_tt_s = utc_s + lsk.delta_at_s(day) + lsk.delta_t_a_s
    return t_tt_s + lsk.tdb_minus_tt_s(t_tt_s)


def tdb_s_to_utc(t_tdb_s: float, lsk: LeapSeconds | None = None, digits: int = 3) -> str:
    """ISO UTC string (``YYYY-MM-DDTHH:MM:SS.fff``) for TDB seconds past J2000."""
    lsk = lsk or load_leap_seconds()
    t_tt_s = t_tdb_s
    for _ in range(3):  # TT from TDB: the periodic term is 1.7 ms, so this converges at once
        t_tt_s = t_tdb_s - lsk.tdb_minus_tt_s(t_tt_s)
    tai_s = t_tt_s - lsk.delta_t_a_s
    # find the UTC day whose (TAI - UTC) is consistent
    guess_day = math.floor((tai_s - lsk.delta_at_s(0)) / SECONDS_PER_DAY + 0.5)
    for day in (guess_day - 1, guess_day, guess_day + 1):
        start_tai = (day - 0.5) * SECONDS_PER_DAY + lsk.delta_at_s(day)
        length = SECONDS_PER_DAY + lsk.delta_at_s(day + 1) - lsk.delta_at_s(day)
        if start_tai <= tai_s < start_tai + length:
            sod = tai_s - start_tai
            break
    else:  # pragma: no cover - the three candidate days always bracket the instant
        raise RuntimeError("UTC day search failed")
    scale = 10 ** digits
    sod_r = round(sod * scale) / scale
    if sod_r >= length:
        day, sod_r = day + 1, 0.0
    d = _J2000_DATE + timedelta(days=day)
    hh = min(int(sod_r // 3600), 23)
    mi = min(int((sod_r - hh * 3600) // 60), 59)
    ss = sod_r - hh * 3600 - mi * 60
    width = 3 + digits if digits > 0 else 2
    return f"{d.isoformat()}T{hh:02d}:{mi:02d}:{ss:0{width}.{digits}f}"
