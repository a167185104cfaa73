"""Checkpoint files of a run: written atomically, read without running code, the newest good one chosen.

A checkpoint ``DIR/checkpoints/step<k>.state`` is one :mod:`sains.state_codec` document (JSON tree and
npz arrays, format version and SHA-256; never pickle) holding the master's state (each component's
serialized FMU or block state, as bytes), the rows recorded and not yet written to the streamed CSV files
(with, per file, the rows and bytes written so far and their SHA-256) and the wall time.  It is written to
``.tmp`` and renamed, and synced to disk before the rename, so a killed process leaves either the
previous checkpoints or the new one, never a partial file under a checkpoint's name.

Reading (:func:`load_latest`): the newest checkpoint that decodes is used; each newer one that does not
(empty, truncated, corrupted) is named in one line on stderr.  A directory holding only ``step*.pkl``
files (earlier sains versions pickled checkpoints, and loading a pickle can run code) is refused.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from sains import state_codec
from sains.errors import SainsInputError

__all__ = ["save_checkpoint", "load_latest", "SUFFIX"]

SUFFIX = ".state"


def save_checkpoint(ck_dir: Path, step_index: int, master_state: dict, record_rows, sensor_rows,
                    wall_s: float, time_s: float, streams: dict | None = None) -> Path:
    """Write ``ck_dir/step<step_index>.state`` atomically and durably; returns its path.

    ``streams``: per streamed file (:mod:`orchestrator.stream`), the rows and bytes already written and
    their SHA-256; ``record_rows``/``sensor_rows`` are then only the rows not yet written."""
    from .outdir import atomic_open

    if ck_dir.is_symlink():  # never follow a link planted in the output directory
        raise SainsInputError("out", str(ck_dir), "is a symbolic link; checkpoints go into a real directory")
    ck_dir.mkdir(exist_ok=True)
    blob = {"master": master_state, "record_rows": _stack(record_rows), "sensor_rows": _stack(sensor_rows),
            "wall_s": float(wall_s), "time_s": float(time_s)}
    if streams:
        blob["streams"] = streams
    path = ck_dir / f"step{step_index:09d}{SUFFIX}"
    with atomic_open(path) as fh:  # a fresh temporary file, synced, then renamed over path
        fh.write(state_codec.dumps(blob))
        fh.flush()
        os.fsync(fh.fileno())
    return path


def _stack(rows) -> np.ndarray | list:
    return np.array(rows) if len(rows) else []


def rows_of(stacked) -> list[np.ndarray]:
    """The recorded rows back as a list of 1-D arrays."""
    return [np.array(r) for r in stacked] if len(stacked) else []


def load_latest(out_dir: Path, err=sys.stderr) -> tuple[dict, Path]:
    """The newest readable checkpoint of ``out_dir`` and its path (see the module docstring)."""
    ck_dir = Path(out_dir) / "checkpoints"
    found = sorted(ck_dir.glob(f"step*{SUFFIX}")) if ck_dir.is_dir() else []
    pickles = sorted(ck_dir.glob("step*.pkl")) if ck_dir.is_dir() else []
    if not found:
        if pickles:
            raise SainsInputError("resume", str(pickles[-1]), "is a pickled checkpoint of an earlier sains "
                                  "version, which is never loaded (loading a pickle can run code): "
                                  "run again from the start")
        raise SainsInputError("resume", str(out_dir), "holds no checkpoint (run with --checkpoint-every-s)")
    bad: list[str] = []
    for path in reversed(found):
        try:
            ckpt = state_codec.loads(path.read_bytes())
            if not (isinstance(ckpt, dict) and isinstance(ckpt.get("master"), dict)):
                raise state_codec.StateFormatError("is not a checkpoint")
        except (OSError, state_codec.StateFormatError) as exc:
            bad.append(f"{path.name} {exc}")
            continue
        if bad:
            print(f"orchestrate: resume: skipped {len(bad)} unreadable checkpoint(s) ({'; '.join(bad)}); "
                  f"resuming from {path.name}", file=err)
        return ckpt, path
    raise SainsInputError("resume", str(ck_dir), f"holds no readable checkpoint ({'; '.join(bad)})")
