"""The filter's response to each scheduled fault, for the run summary.

For each ``[[faults]]`` entry (:mod:`sains.faults`), from the recorded table:

* ``left_3sigma``: whether the estimate left its 3-sigma bounds (any axis of the
  position north/east/up or the attitude) at or after the fault's start;
* ``time_back_inside_3sigma_s``: from the end of the fault window to the first
  record inside every bound again, after the first record outside (0 when it
  never left; ``None`` when it never came back);
* ``rejections`` and ``recoveries`` per sensor in the window from the fault's
  start to the later of its end and the return inside 3 sigma (to the end of
  the run when it never came back).
"""

from __future__ import annotations

import numpy as np

from sains.faults import check_fault_table

__all__ = ["fault_responses", "inside_3sigma"]

_AXES = [("error_north_m", "sigma_north_m"), ("error_east_m", "sigma_east_m"), ("error_up_m", "sigma_up_m"),
         *((f"error_att_l_rad[{i}]", f"sigma_att_l_rad[{i}]") for i in (1, 2, 3))]
_REJECTED = {"star": "n_star_rejected", "alt": "n_alt_rejected", "zupt": "n_zupt_rejected",
             "speed": "n_speed_rejected", "invalid": "n_invalid_input"}
_RECOVERIES = {"star": "n_recoveries_star", "alt": "n_recoveries_alt", "odometer": "n_recoveries_odometer"}


def inside_3sigma(table: dict[str, np.ndarray]) -> np.ndarray:
    """Per record: every recorded axis of position and attitude inside 3 sigma."""
    ok = np.ones(len(table["time_s"]), bool)
    for e, s in _AXES:
        if e in table and s in table:
            ok &= np.abs(table[e]) <= 3.0 * table[s]
    return ok


def _delta(table, col: str, k0: int, k1: int) -> int | None:
    if col not in table:
        return None
    before = table[col][k0 - 1] if k0 > 0 else 0.0
    return int(table[col][k1] - before)


def fault_responses(faults, table: dict[str, np.ndarray]) -> list[dict]:
    """One dict per fault: the fault itself and the filter's response (see the module doc)."""
    faults = check_fault_table(list(faults))
    t = table.get("time_s", np.zeros(0))
    out = []
    if not len(t):
        return [f.as_dict() for f in faults]
    ok = inside_3sigma(table)
    for f in faults:
        end = min(f.end_s, float(t[-1]))
        k0 = min(int(np.searchsorted(t, f.start_s)), len(t) - 1)
        bad = np.flatnonzero(~ok[k0:])
        if not len(bad):
            left, back, k1 = False, 0.0, int(np.searchsorted(t, end, side="right")) - 1
        else:
            left = True
            k_out = k0 + int(bad[0])
            k_from = max(k_out, int(np.searchsorted(t, end)))
            good = np.flatnonzero(ok[k_from:]) if k_from < len(t) else np.zeros(0, int)
            if len(good):
                k1 = k_from + int(good[0])
                back = max(0.0, float(t[k1]) - end)
            else:
                k1, back = len(t) - 1, None
        k1 = max(k1, k0)
        out.append({**f.as_dict(), "left_3sigma": left, "time_back_inside_3sigma_s": back,
                    "window_s": [float(t[k0]), float(t[k1])],
                    "rejections": {k: _delta(table, c, k0, k1) for k, c in _REJECTED.items() if c in table},
                    "recoveries": {k: _delta(table, c, k0, k1) for k, c in _RECOVERIES.items() if c in table}})
    return out
