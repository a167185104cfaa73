"""Streamed outputs (orchestrator.stream): bounded memory, the whole-table bytes, checkpoints and resume.

* A written run holds at most one chunk of rows (chunks of 40 rows here, so a 300 s run at 1 s
  writes 7 of them); its timeseries.csv is byte for byte ``write_timeseries(derive(table))`` of the
  same scenario run in memory (the whole-table writer), and its summary's ``final`` is the same.
* Stopped by SIGINT (a subprocess) and resumed: the bytes of the uninterrupted run.
* Killed after a checkpoint (the partial file then holds more rows than the checkpoint says), a
  resume gives the bytes of the uninterrupted run; with the newest checkpoint corrupt it falls back
  to the one before; a resume of a finished run to a longer time leaves the finished files as they
  were until the longer run replaces them.  A partial file whose bytes differ from the checkpoint's
  hash is refused in one line and left as it was.
* A series longer than the plotted rows is read back every k-th row and its last.
* The error budget's recorder holds the same arrays after 20 s and after 60 s (no per-step list).
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import orchestrator.stream as stream
from orchestrator.master import terminating
from orchestrator.results import write_timeseries
from orchestrator.run import ScenarioRun, resume_run, run_scenario
from orchestrator.scenario import load_scenario
from sains.errors import SainsInputError

CHUNK = 40


@pytest.fixture
def small_chunks(monkeypatch):
    monkeypatch.setattr(stream, "CHUNK_ROWS", CHUNK)


def _scn(duration_s: float):
    return load_scenario("mars_mimu").with_overrides(duration_s=duration_s)


def test_written_run_holds_one_chunk_and_writes_the_whole_table_bytes(tmp_path, small_chunks):
    scn = _scn(300.0)
    run = ScenarioRun(scn, tmp_path / "s", backend="inprocess", plot=False)
    (tmp_path / "s").mkdir()
    held = []
    with terminating(run.adapters):
        run.start()
        rec = run.rec
        inner = rec.record

        def spy(t):
            inner(t)
            held.append(len(rec.rows))
        rec.record = spy
        run.advance()
    assert max(held) < CHUNK and len(rec.rows) < CHUNK  # never more than one chunk in memory
    assert run.stream.rows_written + len(rec.rows) == 301 and run.stream.rows_written == 7 * CHUNK
    res = run.finish()
    whole = run_scenario(scn, None, backend="inprocess", write=False, plot=False)  # the table in memory
    ref = tmp_path / "whole.csv"
    write_timeseries(ref, whole.table)  # the whole-table writer: derive() of every row, then the CSV
    assert (tmp_path / "s" / "timeseries.csv").read_bytes() == ref.read_bytes()
    assert json.loads((tmp_path / "s" / "summary.json").read_text())["final"] == json.loads(
        json.dumps(whole.summary["final"]))
    assert np.array_equal(res.table["error_north_m"], whole.table["error_north_m"])  # read back from the CSV
    assert not list((tmp_path / "s").glob(".*partial")) and not list((tmp_path / "s").glob(".*tmp"))


def test_resume_after_a_kill_a_corrupt_checkpoint_and_an_extension(tmp_path, small_chunks):
    whole = tmp_path / "whole"
    run_scenario(_scn(150.0), whole, backend="inprocess", plot=False)
    done = tmp_path / "done"  # 100 s with checkpoints at 40 and 80 s, then finished
    run_scenario(_scn(100.0), done, backend="inprocess", plot=False, checkpoint_every_s=40.0)
    cks = sorted((done / "checkpoints").glob("step*.state"))
    assert len(cks) == 2
    want = (whole / "timeseries.csv").read_bytes()

    killed = tmp_path / "killed"  # as if killed after the checkpoint at 80 s: no summary, a partial file
    shutil.copytree(done, killed)  # holding the rows to 100 s (more than the checkpoint's 80)
    (killed / "summary.json").unlink()
    (killed / "timeseries.csv").rename(killed / ".timeseries.csv.partial")
    resume_run(killed, 150.0)
    assert (killed / "timeseries.csv").read_bytes() == want

    fallback = tmp_path / "fallback"  # the newest checkpoint unreadable: the one at 40 s, the same bytes
    shutil.copytree(done, fallback)
    (fallback / "checkpoints" / cks[-1].name).write_bytes(b"junk")
    resume_run(fallback, 150.0)
    assert (fallback / "timeseries.csv").read_bytes() == want

    ext = tmp_path / "ext"  # a finished run extended: its files stay until the longer run replaces them
    shutil.copytree(done, ext)
    before = (ext / "timeseries.csv").read_bytes()
    bad = tmp_path / "bad"
    shutil.copytree(done, bad)
    (bad / "summary.json").unlink()  # killed, and its partial file damaged inside both checkpoints' prefix
    data = bytearray((bad / "timeseries.csv").read_bytes())
    data[len(data) // 3] ^= 1
    (bad / ".timeseries.csv.partial").write_bytes(bytes(data))
    (bad / "timeseries.csv").unlink()
    with pytest.raises(SainsInputError, match="differ from the checkpoint") as exc:
        resume_run(bad, 150.0)
    assert "\n" not in str(exc.value) and (bad / ".timeseries.csv.partial").read_bytes() == bytes(data)
    assert not (bad / "timeseries.csv").exists() and not list(bad.glob(".*.tmp"))
    assert (ext / "timeseries.csv").read_bytes() == before
    resume_run(ext, 150.0)
    assert (ext / "timeseries.csv").read_bytes() == want


DENSE = """
[scenario]
name = "mars_mimu_dense"
body = "mars"
imu_grade = "mimu"
duration_s = 200
record_interval_s = 0.1
"""


def test_sigint_mid_run_then_resume_is_byte_identical(tmp_path):
    """A subprocess (default chunks of 600 rows; 2001 rows recorded) stopped by SIGINT after its
    checkpoint at 100 s, so at least one chunk is on disk, then resumed."""
    scn_path = tmp_path / "dense.toml"
    scn_path.write_text(DENSE)
    part = tmp_path / "part"
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", str(scn_path), "--backend", "inprocess",
                             "--no-plot", "--realtime", "40", "--checkpoint-every-s", "50", "--out", str(part)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ck = part / "checkpoints"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(ck.glob("*.state")) if ck.is_dir() else []) < 2:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=120) == 130
    s = json.loads((part / "summary.json").read_text())
    assert s["interrupted"]["signal"] == "SIGINT" and 100.0 <= s["duration_s"] < 200.0
    assert s["duration_s"] * 10 + 1 > stream.CHUNK_ROWS  # rows were written before the stop
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "resume", str(part)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    whole = tmp_path / "whole"
    run_scenario(load_scenario(str(scn_path)), whole, backend="inprocess", plot=False)
    assert (whole / "timeseries.csv").read_bytes() == (part / "timeseries.csv").read_bytes()


def test_long_series_is_read_back_every_kth_row(tmp_path):
    t = np.arange(1000.0)
    write_timeseries(tmp_path / "t.csv", {"time_s": t, "x": t ** 2}, order=False)
    got = stream.read_columns(tmp_path / "t.csv", ["x", "time_s"], max_rows=100)
    assert list(got["time_s"]) == list(range(0, 1000, 10)) + [999.0] and np.array_equal(got["x"], got["time_s"] ** 2)
    assert np.array_equal(stream.read_columns(tmp_path / "t.csv", ["time_s"])["time_s"], t)


def test_budget_recorder_does_not_grow():
    from orchestrator.budget import record_run

    sizes, n_ops = [], []
    for duration in (20.0, 60.0):
        an = record_run(_scn(duration))["ops"]  # the recorder the filter appended its operations to
        sizes.append(sum(v.nbytes for v in vars(an).values() if isinstance(v, np.ndarray)))
        assert not any(isinstance(v, (list, tuple)) and len(v) > 50 for v in vars(an).values())
        n_ops.append(an.n_prop + an.n_upd)
    assert sizes[0] == sizes[1] and n_ops[1] > 2 * n_ops[0] > 0


def test_csv_rows_are_the_csv_writers_rows_of_each_floats_repr():
    """csv_bytes writes each row itself: the bytes of csv.writer over repr() of each value (the format of every
    results file since the first), for values across the double range, signed zeros, subnormals and the
    non-finite, and the values read back exactly."""
    import csv
    import io

    rng = np.random.default_rng(7)
    special = [np.nan, np.inf, -np.inf, -0.0, 0.0, 5e-324, -2.2e-308, 1.7976931348623157e308, 0.1, 1 / 3, 1e16, 1e-5]
    values = np.concatenate([rng.standard_normal(400) * 10.0 ** rng.integers(-300, 300, 400), special])
    rng.shuffle(values)
    table = {f"c{j}": values[j::6][:68] for j in range(6)}
    cols = list(table)
    for header in (True, False):
        buf = io.StringIO()
        w = csv.writer(buf)
        if header:
            w.writerow(cols)
        for row in np.stack([table[c] for c in cols], axis=1):
            w.writerow([repr(float(x)) for x in row])
        assert stream.csv_bytes(table, cols, header) == buf.getvalue().encode()
    back = np.loadtxt(io.StringIO(stream.csv_bytes(table, cols, False).decode()), delimiter=",")
    np.testing.assert_array_equal(back, np.stack([table[c] for c in cols], axis=1))
