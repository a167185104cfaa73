"""Checks of ``orchestrate resume``: a readable run, never a shorter one, and a checkpoint of this run.

* ``run.json`` is read with bounds (a regular file of at most :data:`MAX_META_BYTES`) and
  checked for the keys a resume needs; a corrupt one is one line.
* A finished run is never shortened: a duration below what ``summary.json`` records as
  simulated is refused, as is a resume of a complete run to the same duration (nothing to do).
* After the checkpoint's states are restored, every parameter the run's system description
  sets is read back from its component and must equal the description's value: a checkpoint
  of another scenario (a Moon checkpoint in a Mars run, another seed) is refused with the
  first parameter that differs.  This reads the restored components, not the checkpoint's
  bytes, so it holds whatever the checkpoint format.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from sains.errors import SainsInputError

__all__ = ["read_run_meta", "check_not_shortening", "check_identity", "MAX_META_BYTES"]

MAX_META_BYTES = 16 << 20  #: run.json holds the scenario values: kilobytes
_META_KEYS = {"scenario": str, "scenario_source": str, "scenario_values": dict, "backend": str}


def _read_json(path: Path, what: str) -> dict:
    if path.is_symlink() or not path.is_file():
        raise SainsInputError("resume", str(path), f"{what} is missing or not a regular file")
    if path.stat().st_size > MAX_META_BYTES:
        raise SainsInputError("resume", str(path), f"{what} is larger than {MAX_META_BYTES} bytes")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise SainsInputError("resume", str(path), f"{what} is not readable JSON ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise SainsInputError("resume", str(path), f"{what} is not a JSON object")
    return data


def read_run_meta(out_dir: Path) -> dict:
    """The checked content of ``out_dir/run.json``."""
    path = Path(out_dir) / "run.json"
    if not path.exists():
        raise SainsInputError("resume", str(out_dir), "holds no run (run.json is missing)")
    meta = _read_json(path, "run.json")
    for key, typ in _META_KEYS.items():
        if not isinstance(meta.get(key), typ):
            raise SainsInputError("resume", str(path), f"run.json lacks a valid '{key}' (a corrupt run record)")
    if meta["backend"] not in ("fmu", "inprocess"):
        raise SainsInputError("resume", str(path), f"run.json names an unknown backend {meta['backend']!r}")
    for key in ("checkpoint_every_s", "realtime_factor"):
        v = meta.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                              or v <= 0):
            raise SainsInputError("resume", str(path), f"run.json has an invalid '{key}' ({v!r})")
    return meta


def check_not_shortening(out_dir: Path, duration_s: float) -> None:
    """Refuse a resume that would end before (or exactly where) the finished run ended."""
    path = Path(out_dir) / "summary.json"
    if not path.exists():
        return
    done = _read_json(path, "summary.json")
    t = done.get("duration_s")
    if isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t):
        if duration_s < t - 1e-9:
            raise SainsInputError("duration-s", duration_s, f"is shorter than the run in {out_dir} ({t:g} s "
                                  "simulated): a resume extends a run, never shortens it")
        if done.get("completed") and abs(duration_s - t) <= 1e-9:
            raise SainsInputError("resume", str(out_dir), f"holds a complete run of {t:g} s: give --duration-s "
                                  "longer than that to extend it")


def _read_back(adapter, name: str):
    kind, ref = adapter.ref(name)
    if kind == "s":
        if hasattr(adapter, "block"):
            return adapter.block.s[ref]
        fmu = getattr(adapter, "fmu", None)
        if fmu is None or not hasattr(fmu, "getString"):
            return None
        v = fmu.getString([ref])[0]
        return v.decode() if isinstance(v, bytes) else v
    return adapter.get(kind, np.array([ref]))[0]


def _same(got, want) -> bool:
    if isinstance(want, str) or isinstance(got, str):
        return str(got) == str(want)
    try:
        return float(got) == float(want) or (math.isnan(float(got)) and math.isnan(float(want)))
    except (TypeError, ValueError):
        return False


def check_identity(run) -> None:
    """Every parameter of the run's system description, read back after the restore, is its own."""
    for comp in run.system.components:
        ad = run.adapters.get(comp.name)
        if ad is None:
            continue
        for name, want in comp.parameters.items():
            try:
                got = _read_back(ad, name)
            except SainsInputError:
                continue  # a swapped component without this variable
            if got is not None and not _same(got, want):
                raise SainsInputError("resume checkpoint", f"{comp.name}.{name}={got!r}",
                                      f"differs from this run's {want!r}: the checkpoint is of another run "
                                      "(another scenario or seed); it was not used")
