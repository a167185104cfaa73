"""Streamed time series: rows go to the run's directory as they are recorded, not at the end.

A recorder (:class:`orchestrator.results.Recorder`, the sensor log) hands its rows over every
:data:`CHUNK_ROWS` records.  :class:`SeriesStream` derives the chunk (``results.derive`` is row-wise:
every derived column of a row depends on that row only), formats it exactly as
``results.write_timeseries`` formats a whole table (``repr`` of each float, the same column order) and
appends it to ``DIR/.NAME.partial``.  So memory holds at most one chunk, and the file is byte for byte
the one the whole-table writer gives.

Files, as :mod:`orchestrator.outdir` writes them: the partial file is a fresh file (``mkstemp``: O_EXCL,
never opened through an existing name), renamed onto ``.NAME.partial`` (which replaces a planted link
instead of following it) and, when the run finishes, onto ``NAME`` after checking that the partial name
still is the file written.  Nothing is written outside the output directory.

Checkpoints: :meth:`SeriesStream.state` is the rows and bytes written so far and the SHA-256 of those
bytes (the file is synced first), and the rows not yet written travel in the checkpoint itself.  A resume
(:meth:`SeriesStream.resume`) copies that prefix, from the partial file or from the finished ``NAME`` of an
earlier segment, whichever holds it (checked by the hash), into a new partial file; the source is read,
never truncated or rewritten, so a finished run's results stay whole until the longer run replaces them.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import numpy as np

from sains import native
from sains.errors import SainsInputError

from .outdir import atomic_open

__all__ = ["SeriesStream", "LastRow", "Chunked", "SensorLog", "CsvTable", "read_columns", "CHUNK_ROWS", "PLOT_MAX_ROWS"]

#: rows a recorder holds before they are written (~0.6 MB: the ~120 columns of timeseries.csv)
CHUNK_ROWS = 600
#: rows drawn in a figure; a longer series is drawn every k-th row (and its last): 200 000 keeps
#: every row of a 24 h run recorded at 1 s
PLOT_MAX_ROWS = 200_000
_COPY_BLOCK = 1 << 20


FIRST = ["time_s", "error_north_m", "error_east_m", "error_up_m", "sigma_north_m", "sigma_east_m", "sigma_up_m",
         "error_horizontal_m", "sigma_horizontal_m", "nees_pos"]


def write_timeseries(path: Path, table: dict[str, np.ndarray], order: bool = True) -> None:
    """CSV with full float precision (repr), written atomically."""
    cols = ordered_columns(table, order)
    n = len(table[cols[0]]) if cols else 0
    with atomic_open(path) as fh:
        for k in range(0, max(n, 1), 10_000):  # formatted 10 000 rows at a time
            fh.write(csv_bytes({c: table[c][k:k + 10_000] for c in cols}, cols, header=k == 0))


def ordered_columns(table: dict, order: bool = True) -> list[str]:
    """The CSV's column order: the error/sigma columns first (:data:`FIRST`), then the table's order."""
    return ([c for c in FIRST if c in table] + [c for c in table if c not in FIRST]) if order else list(table)


def csv_bytes(table: dict, cols: list[str], header: bool) -> bytes:
    """Rows of ``table`` (and its header line) as the CSV writer writes them: full float precision.

    A float's repr never needs quoting (digits, '.', 'e', signs, 'nan', 'inf'), so each row is its
    fields' reprs joined by the delimiter and ended by the line terminator: formatted by
    ``sains/native/floatrepr.c`` when the kernels are built (the same bytes, ~12 times faster), else by
    ``repr``."""
    buf = io.StringIO()
    w = csv.writer(buf)
    if header:
        w.writerow(cols)
    data = np.stack([np.asarray(table[c], dtype=float) for c in cols], axis=1) if cols else np.zeros((0, 0))
    sep, end = w.dialect.delimiter, w.dialect.lineterminator
    kernel = native.CSV_ROWS
    if kernel is None or data.size == 0:
        buf.write("".join([sep.join(map(repr, row)) + end for row in data.tolist()]))
        return buf.getvalue().encode()
    data = np.ascontiguousarray(data)
    n_rows, n_cols = data.shape
    end_b = end.encode()
    cap = n_rows * (n_cols * (native.REPR_MAX + 1) + len(end_b))
    out = np.empty(cap, np.uint8)
    used = kernel(n_rows, n_cols, data.ctypes.data, sep.encode(), end_b, len(end_b), out.ctypes.data, cap)
    if used < 0:
        raise RuntimeError(f"sains_csv_rows refused {n_rows} x {n_cols} values in {cap} bytes")
    return buf.getvalue().encode() + out[:used].tobytes()


class SeriesStream:
    """One CSV time series of a run's directory, appended a chunk at a time (see the module doc)."""

    def __init__(self, out_dir: Path, name: str, derive: Callable[[dict], dict] | None = None, order: bool = True):
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / name
        self.partial = self.out_dir / f".{name}.partial"
        self.derive, self.order = derive, order
        self.rows_written = 0
        self.bytes_written = 0
        self.columns: list[str] | None = None  # the CSV header, known from the first chunk
        self.last: dict[str, float] | None = None  # the derived values of the last row written
        self._sha = hashlib.sha256()
        self._fh = None
        self._id: tuple[int, int] | None = None

    # -- writing ------------------------------------------------------------------------------------
    def _open(self, source=None, n_bytes: int = 0, sha256: str | None = None) -> None:
        """A fresh partial file, holding the first ``n_bytes`` of ``source`` when their hash is ``sha256``
        (else ValueError, and nothing is renamed)."""
        if self.out_dir.is_symlink():
            raise SainsInputError("out", str(self.out_dir), "is a symbolic link; results go into a real directory")
        fd, tmp = tempfile.mkstemp(dir=self.out_dir, prefix=f".{self.path.name}.", suffix=".tmp")
        fh = os.fdopen(fd, "wb")
        try:
            sha = hashlib.sha256()
            left = n_bytes
            while left > 0:
                block = source.read(min(_COPY_BLOCK, left))
                if not block:
                    break
                fh.write(block)
                sha.update(block)
                left -= len(block)
            if left:
                raise ValueError(f"shorter than the checkpoint's {n_bytes} bytes")
            if sha256 is not None and sha.hexdigest() != sha256:
                raise ValueError(f"its first {n_bytes} bytes differ from the checkpoint's")
            os.chmod(tmp, 0o644)
            self._sha = sha
        except BaseException:
            fh.close()
            os.unlink(tmp)
            raise
        os.replace(tmp, self.partial)
        st = os.fstat(fh.fileno())
        self._fh, self._id = fh, (st.st_dev, st.st_ino)

    def write(self, rows: list[np.ndarray], columns: list[str]) -> None:
        """Append ``rows`` (raw recorded rows with ``columns``), derived and formatted."""
        if not rows:
            return
        data = np.array(rows)
        table = {c: data[:, j] for j, c in enumerate(columns)}
        if self.derive is not None:
            table = self.derive(table)
        cols = ordered_columns(table, self.order)
        if self.columns is None:
            self.columns = cols
        elif cols != self.columns:
            raise RuntimeError(f"{self.path.name}: a chunk's columns differ from the header's")
        if self._fh is None:
            self._open()
        b = csv_bytes(table, cols, header=self.bytes_written == 0)
        self._fh.write(b)
        self._sha.update(b)
        self.bytes_written += len(b)
        self.rows_written += len(rows)
        self.last = {c: float(table[c][-1]) for c in cols}

    def close(self) -> Path | None:
        """Rename the partial file onto ``NAME`` (nothing when no row was written); returns the path."""
        if self._fh is None:
            return None
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        self._fh = None
        try:
            st = os.stat(self.partial, follow_symlinks=False)
        except OSError:
            st = None
        if st is None or (st.st_dev, st.st_ino) != self._id:
            raise SainsInputError("out", str(self.partial), "was replaced or removed during the run; "
                                  f"{self.path.name} was not written")
        os.replace(self.partial, self.path)
        return self.path

    # -- checkpoints --------------------------------------------------------------------------------
    def state(self) -> dict:
        """What a checkpoint records of this file (synced to disk first)."""
        if self._fh is not None:
            self._fh.flush()
            os.fsync(self._fh.fileno())
        return {"rows": self.rows_written, "bytes": self.bytes_written, "sha256": self._sha.hexdigest(),
                "columns": list(self.columns or []), "last": dict(self.last or {})}

    def resume(self, st: dict) -> None:
        """Continue after the checkpoint state ``st``: its prefix copied from the partial file or ``NAME``."""
        n_bytes = int(st["bytes"])
        self.rows_written, self.bytes_written = int(st["rows"]), n_bytes
        self.columns = list(st["columns"]) or None
        self.last = {str(k): float(v) for k, v in dict(st["last"]).items()} or None
        if n_bytes == 0:
            return
        tried = []
        for src in (self.partial, self.path):
            try:
                fd = os.open(src, os.O_RDONLY | os.O_NOFOLLOW)
            except OSError as exc:
                tried.append(f"{src.name}: {exc.strerror}")
                continue
            with os.fdopen(fd, "rb") as fh:
                if not _is_regular(fd):
                    tried.append(f"{src.name}: not a regular file")
                    continue
                try:
                    self._open(fh, n_bytes, str(st["sha256"]))
                    return
                except ValueError as exc:
                    tried.append(f"{src.name}: {exc}")
        raise SainsInputError("resume", str(self.out_dir), f"holds no {self.path.name} the checkpoint continues "
                              f"({'; '.join(tried)}); it was not used")


class LastRow:
    """A sink that keeps only the derived last row (a run whose table nobody reads: the budget's)."""

    path = None

    def __init__(self, derive: Callable[[dict], dict] | None = None):
        self.derive = derive
        self.columns: list[str] | None = None
        self.last: dict[str, float] | None = None
        self.bytes_written = 0

    def write(self, rows: list[np.ndarray], columns: list[str]) -> None:
        if rows:
            table = {c: np.array([v]) for c, v in zip(columns, rows[-1])}  # derive is row-wise
            table = self.derive(table) if self.derive is not None else table
            self.columns = ordered_columns(table)
            self.last = {c: float(table[c][-1]) for c in self.columns}

    def close(self) -> None:
        return None


class Chunked:
    """Rows recorded one at a time: all kept (no ``sink``) or handed to a :class:`SeriesStream` every
    ``chunk_rows`` (then at most one chunk is held)."""

    columns: list[str]

    def __init__(self, sink: SeriesStream | None = None, chunk_rows: int | None = None):
        self.sink = sink
        self.chunk_rows = int(chunk_rows or CHUNK_ROWS)
        self.rows: list[np.ndarray] = []
        self.last_t: float | None = None  # the time of the last row recorded

    def _add(self, row: np.ndarray, t_s: float) -> None:
        self.rows.append(row)
        self.last_t = t_s
        if self.sink is not None and len(self.rows) >= self.chunk_rows:
            self.flush()

    def flush(self) -> None:
        """Hand the rows held to the sink (nothing without one)."""
        if self.sink is not None and self.rows:
            self.sink.write(self.rows, self.columns)
            self.rows = []

    def sink_state(self) -> dict:
        """For a checkpoint: the sink's file so far (the rows held go in the checkpoint)."""
        return {**self.sink.state(), "last_t": None if self.last_t is None else float(self.last_t)}

    def restore(self, rows: list[np.ndarray], state: dict | None) -> None:
        """Back to a checkpoint: the rows it holds, and the sink's file as it records (when it does)."""
        if state is not None and self.sink is not None:
            self.sink.resume(state)
            self.last_t = state.get("last_t")
        self.rows = list(rows)
        if self.rows:
            self.last_t = float(self.rows[-1][0])
        if len(self.rows) >= self.chunk_rows:  # an older checkpoint, holding every row
            self.flush()


class SensorLog(Chunked):
    """Every communication step, the sensors' connected outputs: what the filter received.

    Read from the master's fetched values (no extra FMI calls).  Written as
    ``sensor_log.csv`` with columns ``time_s`` and ``<component>.<variable>``; a
    replay FMU (``fmus/replay_*``) feeds it back to the filter.
    """

    COMPONENTS = ("imu", "star_sensor", "altimeter", "odometer")

    def __init__(self, master, sink: SeriesStream | None = None):
        super().__init__(sink)
        self.master = master
        self.items = []
        self.columns = ["time_s"]
        for comp in self.COMPONENTS:
            if comp not in master.out_names:
                continue
            for kind, names in master.out_names[comp].items():
                self.items.append((comp, kind))
                self.columns += [f"{comp}.{n}" for n in names]

    def record(self, t_s: float) -> None:
        vals = self.master.out_vals
        self._add(np.concatenate([[t_s]] + [np.asarray(vals[c][k], dtype=float) for c, k in self.items]), t_s)

    def write(self, path: Path) -> None:
        if self.sink is not None:  # streamed: the rows left, then the file renamed onto its name
            self.flush()
            self.sink.close()
            return
        write_timeseries(path, {c: (np.array(self.rows)[:, j] if self.rows else np.zeros(0))
                                for j, c in enumerate(self.columns)}, order=False)


def _is_regular(fd: int) -> bool:
    import stat

    return stat.S_ISREG(os.fstat(fd).st_mode)


def read_columns(path: Path, cols: Iterable[str], max_rows: int | None = None) -> dict[str, np.ndarray]:
    """Columns ``cols`` of a CSV time series in one pass; with ``max_rows``, every k-th row and the last."""
    cols = list(cols)
    with open(path, newline="") as fh:
        r = csv.reader(fh)
        header = next(r)
        idx = [header.index(c) for c in cols]
        n = None
        if max_rows is not None:
            n = sum(1 for _ in r)
            fh.seek(0)
            r = csv.reader(fh)
            next(r)
        stride = max(1, math.ceil(n / max_rows)) if n else 1
        out: list[list[float]] = []
        blocks: list[np.ndarray] = []
        for k, row in enumerate(r):
            if k % stride == 0 or (n is not None and k == n - 1):
                out.append([float(row[j]) for j in idx])
                if len(out) >= 10_000:
                    blocks.append(np.array(out))
                    out = []
    if out:
        blocks.append(np.array(out))
    data = np.concatenate(blocks) if blocks else np.zeros((0, len(cols)))
    return {c: data[:, j] for j, c in enumerate(cols)}


class CsvTable(Mapping):
    """A written run's table, read from its CSV a column at a time when first asked for (and kept)."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = Path(path), list(columns)
        self._loaded: dict[str, np.ndarray] = {}

    def load(self, cols: Iterable[str]) -> CsvTable:
        """Read the columns ``cols`` (those not read yet) in one pass."""
        want = [c for c in cols if c in self.columns and c not in self._loaded]
        if want:
            self._loaded.update(read_columns(self.path, want))
        return self

    def __getitem__(self, c: str) -> np.ndarray:
        if c not in self._loaded:
            if c not in self.columns:
                raise KeyError(c)
            self.load([c])
        return self._loaded[c]

    def __contains__(self, c) -> bool:
        return c in self.columns

    def __iter__(self):
        return iter(self.columns)

    def __len__(self) -> int:
        return len(self.columns)
