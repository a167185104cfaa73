"""States and checkpoints without pickle (sains.state_codec, orchestrator.checkpoint).

* Every block's state after a run survives dumps/loads exactly (arrays bit for bit, numpy scalar types,
  128-bit generator integers), and a restored generator draws the same numbers.
* Pickles, empty, truncated, corrupted, foreign and other-version bytes are refused with one sentence;
  a pickle that would run code is never loaded.
* A run killed with SIGKILL mid-run and resumed gives a timeseries.csv byte-identical to an uninterrupted
  run; unreadable newest checkpoints are skipped with one line; a directory of old pickled checkpoints
  is refused with one line and exit code 2.
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from orchestrator.run import ScenarioRun
from orchestrator.scenario import load_scenario
from sains import state_codec
from sains.state_codec import StateFormatError, dumps, loads

SCENARIO = "moon_mimu"


def _same(a, b, path="state"):
    assert type(a) is type(b), (path, type(a), type(b))
    if isinstance(a, dict):
        assert list(a) == list(b), path
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for j, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{j}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), path
    elif isinstance(a, float):
        assert a.hex() == b.hex(), path  # NaN and -0.0 too
    else:
        assert a == b, path


def test_every_block_state_round_trips_exactly():
    scn = load_scenario(SCENARIO).with_overrides(duration_s=5.0, seed=11)
    run = ScenarioRun(scn, None, backend="inprocess", write=False, plot=False).start().advance()
    assert run.status.error is None
    for name, adapter in run.adapters.items():
        st = adapter.block.get_state()
        back = loads(dumps(st))
        _same(st, back, name)
        rng = st["internal"].get("rng")
        if rng is not None:  # a generator restored from the decoded state continues the same stream
            from sains.block import rng_from_state
            assert rng["state"]["state"] > 2**64  # a 128-bit PCG64 state, kept exactly
            assert np.array_equal(rng_from_state(rng).random(5), rng_from_state(back["internal"]["rng"]).random(5))
    run.master.terminate()


def test_bad_bytes_are_refused_with_one_sentence():
    good = dumps({"x": np.arange(3.0), "n": 2**100})
    head_end = good.index(b"\n", len(state_codec.MAGIC))
    other_version = good.replace(b'"version": 1', b'"version": 2', 1)
    flipped = bytearray(good)
    flipped[-3] ^= 0xFF
    cases = {
        "empty": (b"", "is empty"),
        "truncated": (good[:-7], "is truncated"),
        "cut in the header": (good[:head_end - 3], "damaged header"),
        "garbage": (os.urandom(64), "no SAINS-STATE header"),
        "pickle": (pickle.dumps({"x": 1}), "is a pickle"),
        "other version": (other_version, "version 2"),
        "corrupted": (bytes(flipped), "SHA-256"),
    }
    import hashlib
    import io

    buf = io.BytesIO()
    np.savez(buf)
    tree, npz = b"[1,2]", buf.getvalue()  # a right checksum over content that is not a state tree
    header = {"format": "sains-state", "version": 1, "tree_bytes": len(tree), "npz_bytes": len(npz),
              "sha256": hashlib.sha256(tree + npz).hexdigest()}
    cases["foreign tree"] = (state_codec.MAGIC + json.dumps(header).encode() + b"\n" + tree + npz, "cannot be decoded")
    for what, (data, expect) in cases.items():
        with pytest.raises(StateFormatError) as info:
            loads(data)
        assert expect in str(info.value) and "\n" not in str(info.value), (what, str(info.value))
    with pytest.raises(TypeError, match=r"state\.f: a set cannot be stored"):
        dumps({"f": {1, 2}})
    with pytest.raises(TypeError, match="object array"):
        dumps({"o": np.array([None, 1], dtype=object)})


class _Evil:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_a_pickle_that_would_run_code_is_never_loaded(tmp_path):
    marker = tmp_path / "ran"
    data = pickle.dumps(_Evil(marker))
    with pytest.raises(StateFormatError, match="is a pickle"):
        loads(data)
    assert not marker.exists()


def _orchestrate(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=300, **kw)


def test_sigkill_mid_run_then_resume_is_byte_identical(tmp_path):
    from orchestrator.run import run_scenario

    whole, part = tmp_path / "whole", tmp_path / "part"
    common = ("--duration-s", "20", "--backend", "inprocess", "--no-plot", "--seed", "4")
    # paced at 8x real time with a checkpoint every simulated 2 s; killed after the fourth
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", SCENARIO, *common, "--out", str(part),
                             "--realtime", "8", "--checkpoint-every-s", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ck = part / "checkpoints"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(ck.glob("*.state")) if ck.is_dir() else []) < 4:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    states = sorted(ck.glob("*.state"))
    assert 4 <= len(states) < 10 and not (part / "summary.json").exists()  # killed mid-run
    for p in states:  # every file under a checkpoint's name is whole
        loads(p.read_bytes())
    # the newest ones damaged (as by a crash of the disk or a bad copy): skipped, said in one line
    newest = states[-1]
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
    (ck / "step999999998.state").write_bytes(b"")
    (ck / "step999999999.state").write_bytes(os.urandom(300))
    r = _orchestrate("resume", str(part))
    assert r.returncode == 0, r.stderr
    # the uninterrupted run (what `orchestrate` above runs, without the pacing and checkpoints)
    scn = load_scenario(SCENARIO).with_overrides(duration_s=20.0, seed=4)
    assert run_scenario(scn, whole, backend="inprocess", plot=False).summary["error"] is None
    notes = [line for line in r.stderr.splitlines() if "skipped" in line]
    assert len(notes) == 1 and "skipped 3 unreadable checkpoint(s)" in notes[0] and states[-2].name in notes[0]
    assert (whole / "timeseries.csv").read_bytes() == (part / "timeseries.csv").read_bytes()
    assert json.loads((part / "summary.json").read_text())["final"]["time_s"] == 20.0


def test_pickled_checkpoints_are_refused_with_one_line(tmp_path):
    from orchestrator.run import resume_run
    from sains.errors import SainsInputError

    out = tmp_path / "old"  # a real run of 2 s with checkpoints, whose checkpoints are then old pickles
    r = _orchestrate("mars_mimu", "--backend", "inprocess", "--duration-s", "2", "--checkpoint-every-s", "1",
                     "--no-plot", "--out", str(out))
    assert r.returncode == 0, r.stderr
    for f in (out / "checkpoints").glob("*.state"):
        f.unlink()
    (out / "checkpoints" / "step000000010.pkl").write_bytes(pickle.dumps({"master": {}}))
    r = _orchestrate("resume", str(out), "--duration-s", "4")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "pickled checkpoint" in r.stderr, r.stderr
    for bad in (b"", b"junk"):  # only unreadable checkpoints: refused as well
        (out / "checkpoints" / "step000000020.state").write_bytes(bad)
        with pytest.raises(SainsInputError, match="no readable checkpoint"):
            resume_run(out, 4.0)
