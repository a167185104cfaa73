"""The FMU backend against the in-process one; checkpoints, resume, pacing and the build cache."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from fmus import build as fbuild
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario

DURATION_S = 60.0


def orchestrate(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=900)


@pytest.fixture(scope="module")
def both():
    scn = load_scenario("mars_ln100s").with_overrides(duration_s=DURATION_S, seed=5)
    return (run_scenario(scn, None, backend="inprocess", write=False, plot=False),
            run_scenario(scn, None, backend="fmu", write=False, plot=False))


def test_fmu_and_inprocess_give_the_same_estimates(both):
    a, b = both
    assert a.summary["error"] is None and b.summary["error"] is None
    assert set(a.table) == set(b.table)
    for col, x in a.table.items():
        y = b.table[col]
        scale = np.maximum(np.abs(x), 1e-300)
        ok = (np.abs(x - y) <= 1e-12 * scale) | (x == y) | (np.isnan(x) & np.isnan(y))
        assert ok.all(), col
    assert a.summary["final"]["n_star_accepted"] > 100


def test_checkpoint_and_resume_equal_an_uninterrupted_run(tmp_path):
    """Checkpointed at 30 s, resumed to 60 s: bit for bit the uninterrupted 60 s run (FMU backend)."""
    whole, part = tmp_path / "whole", tmp_path / "part"
    r = orchestrate("moon_mimu", "--duration-s", "60", "--out", str(whole), "--no-plot")
    assert r.returncode == 0, r.stderr
    r = orchestrate("moon_mimu", "--duration-s", "30", "--checkpoint-every-s", "30", "--out", str(part),
                    "--no-plot")
    assert r.returncode == 0, r.stderr
    assert (part / "checkpoints").is_dir() and list((part / "checkpoints").glob("step*.state"))
    r = orchestrate("resume", str(part), "--duration-s", "60")
    assert r.returncode == 0, r.stderr
    assert (whole / "timeseries.csv").read_bytes() == (part / "timeseries.csv").read_bytes()
    s = json.loads((part / "summary.json").read_text())
    assert s["final"]["time_s"] == 60.0 and s["backend"] == "fmu"


def test_resume_without_checkpoint_is_a_one_line_error(tmp_path):
    r = orchestrate("resume", str(tmp_path))
    assert r.returncode == 2 and "run.json is missing" in r.stderr and "Traceback" not in r.stderr


def test_realtime_pacing_reports_overruns():
    scn = load_scenario("mars_mimu").with_overrides(duration_s=2.0)
    t0 = time.perf_counter()
    res = run_scenario(scn, None, backend="inprocess", write=False, plot=False, realtime_factor=1.0)
    wall = time.perf_counter() - t0
    assert wall >= 1.9  # paced to the wall clock
    rt = res.summary["realtime"]
    # achievable: each 0.1 s step has 0.1 s of wall time and takes about a millisecond, so none overruns
    assert rt["factor"] == 1.0 and rt["overruns"] == 0 and rt["worst_lag_s"] == 0.0
    # far faster than the machine can go: every step overruns, and the lag is reported
    fast = run_scenario(scn.with_overrides(duration_s=20.0), None, backend="inprocess", write=False, plot=False,
                        realtime_factor=1e6)
    assert fast.summary["realtime"]["overruns"] > 100 and fast.summary["realtime"]["worst_lag_s"] > 0.0


def test_build_skips_unchanged_and_rebuilds_changed(tmp_path, monkeypatch):
    out = tmp_path / "fmus"
    p1 = fbuild.build_fmu("altimeter", out)
    m1 = p1.stat().st_mtime_ns
    assert fbuild.build_fmu("altimeter", out).stat().st_mtime_ns == m1  # up to date: not rebuilt
    # a changed source changes the content hash, and the next build replaces the FMU
    script = tmp_path / "altimeter_fmu" / "altimeter_fmu.py"
    script.parent.mkdir()
    script.write_text(fbuild.FMU_SCRIPTS["altimeter"].read_text())
    monkeypatch.setitem(fbuild.FMU_SCRIPTS, "altimeter", script)
    h1 = fbuild.source_hash("altimeter")
    script.write_text(script.read_text() + "\n# changed\n")
    assert fbuild.source_hash("altimeter") != h1
    p2 = fbuild.build_fmu("altimeter", out)
    assert p2.stat().st_mtime_ns != m1
    import hashlib
    assert (out / "altimeter.fmu.sha256").read_text().split() == [fbuild.source_hash("altimeter"),
                                                                  hashlib.sha256(p2.read_bytes()).hexdigest()]
    # an FMU planted over the built one (same sources, other content) is not trusted: it is rebuilt
    p2.write_bytes(b"PK\x05\x06" + bytes(18))
    assert fbuild.build_fmu("altimeter", out).stat().st_size > 100_000


def test_the_file_hash_index_is_trusted_only_while_the_file_is_untouched(tmp_path):
    """fmus.build.file_sha256 keeps hashes on disk (git's index rule): a file rewritten with other bytes of
    the same size, its mtime set back, is hashed again (its ctime moved); a damaged index is ignored."""
    import hashlib
    import os

    f = tmp_path / "model.fmu"
    f.write_bytes(b"A" * 4096)
    st = f.stat()
    assert fbuild.file_sha256(f, tmp_path) == hashlib.sha256(b"A" * 4096).hexdigest()
    fbuild._INDEXES.clear()  # as a new process: from the index file
    assert fbuild.file_sha256(f, tmp_path) == hashlib.sha256(b"A" * 4096).hexdigest()
    time.sleep(0.01)
    f.write_bytes(b"B" * 4096)
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))  # same size, same mtime: only the ctime tells
    assert f.stat().st_mtime_ns == st.st_mtime_ns and f.stat().st_size == st.st_size
    for fresh in (False, True):
        if fresh:
            fbuild._INDEXES.clear()
        assert fbuild.file_sha256(f, tmp_path) == hashlib.sha256(b"B" * 4096).hexdigest()
    (tmp_path / fbuild.INDEX_NAME).write_text('{"' + os.path.abspath(f) + '": [1, 2, "x"], "y": 3')
    fbuild._INDEXES.clear()
    assert fbuild.file_sha256(f, tmp_path) == hashlib.sha256(b"B" * 4096).hexdigest()
    # a file that is gone leaves the index at its next write: it does not grow with temporary builds
    g = tmp_path / "other.fmu"
    g.write_bytes(b"C")
    fbuild.file_sha256(g, tmp_path)
    g.unlink()
    h = tmp_path / "third.fmu"
    h.write_bytes(b"D")
    fbuild.file_sha256(h, tmp_path)
    import json
    assert sorted(json.loads((tmp_path / fbuild.INDEX_NAME).read_text())) == sorted(
        os.path.abspath(x) for x in (f, h))


def test_an_fmus_description_is_read_once_per_content_and_a_changed_fmu_is_checked_again(tmp_path, monkeypatch):
    """open_extracted reads and checks an FMU's model description the first time (fmpy's parser), keeps
    the fields the backend uses beside the extracted files, and gives them back for the same bytes: the
    same GUID, identifier and variables (name, type, value reference, causality, variability) as fmpy
    reads.  An FMU with other bytes (its GUID edited) is another directory, read and refused again."""
    import shutil
    import zipfile

    from fmpy import read_model_description

    from orchestrator import fmu_files as fb

    monkeypatch.setenv("SAINS_UNZIP_DIR", str(tmp_path / "unzipped"))
    fmu = fbuild.build_fmu("altimeter", tmp_path / "fmus")
    want = read_model_description(str(fmu), validate=False)
    _, d1 = fb.open_extracted(fmu)
    assert (d1 / fb.DESCRIPTION_NAME).is_file()
    calls = []
    monkeypatch.setattr(fb, "open_fmu", lambda p: calls.append(p) or want)
    kept, d2 = fb.open_extracted(fmu)
    assert d2 == d1 and calls == []  # not parsed again
    assert (kept.guid, kept.fmiVersion, kept.modelName, kept.coSimulation.modelIdentifier) == (
        want.guid, want.fmiVersion, want.modelName, want.coSimulation.modelIdentifier)
    fields = ("name", "type", "valueReference", "causality", "variability")
    assert [tuple(getattr(v, f) for f in fields) for v in kept.modelVariables] == [
        tuple(getattr(v, f) for f in fields) for v in want.modelVariables]
    monkeypatch.undo()
    monkeypatch.setenv("SAINS_UNZIP_DIR", str(tmp_path / "unzipped"))
    bad = tmp_path / "altimeter_edited.fmu"
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'guid="{', b'guid="{0', 1)
            zout.writestr(info, data)
    with pytest.raises(fb.SainsInputError, match="GUID"):
        fb.open_extracted(bad)
    shutil.rmtree(tmp_path / "unzipped")


def test_orchestrate_build_lists_every_fmu(tmp_path):
    r = orchestrate("build", "--out", str(tmp_path / "b"))
    assert r.returncode == 0, r.stderr
    for name in ("vehicle", "imu", "star_sensor", "altimeter", "odometer", "ekf"):
        assert (tmp_path / "b" / f"{name}.fmu").exists()


def test_the_masters_readers_and_writers_of_an_fmu_are_its_get_and_set(tmp_path):
    """orchestrator.master.reader/writer of an FMU (its bare calls of the FMI functions) read and write what
    fmpy's own getters and setters of the same instance do, Real, Integer and Boolean; a bad reference and
    a fixed parameter set after initialisation are the FMU's errors, with its message."""
    from orchestrator.fmu_backend import FmuComponent
    from orchestrator.master import ComponentError, reader, writer

    fmu = fbuild.build_fmu("altimeter", tmp_path / "build")
    ad = FmuComponent("alt", fmu, unzip_root=tmp_path / "unzipped")
    try:
        ad.set_parameters([("noise_enabled", False), ("bias_m", 2.5)])
        ad.initialize(0.0)
        h_in = np.array([ad.ref("h_true_m")[1]])
        writer(ad, "r", h_in)(np.array([1234.5]))
        assert ad.fmu.getReal(h_in.tolist()) == [1234.5]
        ad.do_step(0.0, 1.0)
        fmpy_get = {"r": ad.fmu.getReal, "i": ad.fmu.getInteger, "b": ad.fmu.getBoolean}
        for kind, names in (("r", ["h_meas_m", "h_time_s"]), ("i", ["h_count"]), ("b", ["h_valid"])):
            refs = np.array([ad.ref(n)[1] for n in names])
            got = reader(ad, kind, refs)()
            assert got.tolist() == [int(x) if kind != "r" else x for x in fmpy_get[kind](refs.tolist())], kind
        assert ad.fmu.getInteger([int(ad.ref("h_count")[1])]) == [1]  # one sample taken: a true count
        h_out = np.array([ad.ref("h_meas_m")[1]])
        assert reader(ad, "r", h_out)()[0] == 1234.5 + 2.5  # noise off: the input plus the bias, exactly
        with pytest.raises(ComponentError):
            reader(ad, "r", np.array([10_000]))()  # no such variable
        with pytest.raises(ComponentError, match="bias_m.*fixed parameter"):
            writer(ad, "r", np.array([ad.ref("bias_m")[1]]))(np.array([1.0]))
    finally:
        ad.terminate()


def test_fmpys_function_types_read_once_are_those_fmpy_derives_for_each_fmu(tmp_path):
    """orchestrator.fmu_backend._slave_class: the FMUs after the first get the argument and result types
    fmpy derived for the first; they are the ones fmpy derives for each FMU itself, every FMI 2 function."""
    from fmpy.fmi2 import FMU2Slave

    from orchestrator.fmu_backend import _slave_class, open_extracted

    cls = _slave_class()
    loaded = []
    for name in ("altimeter", "odometer"):
        md, unzip = open_extracted(fbuild.build_fmu(name, tmp_path / "build"), tmp_path / "unzipped")
        kw = dict(guid=md.guid, unzipDirectory=str(unzip), modelIdentifier=md.coSimulation.modelIdentifier)
        loaded.append((cls(**kw), FMU2Slave(**kw)))
    assert cls.signatures  # the first load recorded them
    for ours, fmpys in loaded:
        assert set(ours._functions) == set(fmpys._functions) and len(ours._functions) > 30
        for n, f in fmpys._functions.items():
            g = ours._functions[n]
            assert (g.argnames, g.argtypes, g.restype) == (f.argnames, f.argtypes, f.restype), n


def test_the_source_walk_gives_the_files_and_order_of_a_sorted_rglob(tmp_path):
    """fmus.build._files (the files a build hashes, in the order the package hash takes them) walks the
    directories; it must give what ``sorted(root.rglob("*"))`` gives without caches and temporary files,
    where names sort differently as strings and as path parts ("a-b" before "a/b" as a string, after it as
    parts), with a dangling link and a directory named like a file."""
    import os

    for rel in ("a/b.py", "a-b.py", "a.b", "A/z.txt", "a/c/d.npz", "ab/x", "ab.py", "__pycache__/m.py",
                "a/__pycache__/m.cpython-311.pyc", "a/y.pyc", "a/w.tmp", "z"):
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(rel.encode())
    os.symlink(tmp_path / "gone", tmp_path / "a" / "dangling")
    want = [p for p in sorted(tmp_path.rglob("*")) if p.is_file() and "__pycache__" not in p.parts
            and not p.name.endswith((".pyc", ".tmp"))]
    assert fbuild._files(tmp_path) == want
    assert [p.relative_to(tmp_path).as_posix() for p in want] == [
        "A/z.txt", "a/b.py", "a/c/d.npz", "a-b.py", "a.b", "ab/x", "ab.py", "z"]
