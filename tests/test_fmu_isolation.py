"""Each FMU runs the code it carries, whatever else is loaded in the process.

* Two altimeter FMUs from different builds (one with a 1000 m offset patched into the altimeter's output,
  built into a temporary directory) in one process each produce their own output, also when the host
  has ``sains`` installed and imported (its Altimeter patched to fail: the FMUs must not use it).
* fmpy.simulate_fmu of different FMUs one after another in one process all work, also the same FMU twice
  (each run unzips into, and deletes, its own temporary directory).
* Two builds of the same sources have the same GUID; a changed source changes it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmus import build as fbuild

REPO = Path(__file__).resolve().parents[1]
BUILD_DIR = REPO / "build" / "fmus"
OFFSET_M = 1000.0
PATCH_FROM = 'self.out("h_meas_m")[0] = h + '
PATCH_TO = f'self.out("h_meas_m")[0] = {OFFSET_M!r} + h + '


def _guid(fmu: Path) -> str:
    from fmpy import read_model_description
    return read_model_description(str(fmu)).guid


def _tag(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as z:
        return json.loads(z.read("resources/sains_build.json"))["tag"]


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    """The standard altimeter, and one built from a copy of sains with the offset patched in."""
    tmp = tmp_path_factory.mktemp("isolation")
    standard = fbuild.build_fmu("altimeter", BUILD_DIR).resolve()
    sains_copy = tmp / "src" / "sains"
    shutil.copytree(fbuild.SAINS_DIR, sains_copy, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    alt = sains_copy / "blocks" / "altimeter.py"
    text = alt.read_text()
    assert PATCH_FROM in text, "the altimeter's output line changed: update PATCH_FROM"
    alt.write_text(text.replace(PATCH_FROM, PATCH_TO))
    # in a fresh interpreter: this one may have imported an FMU's bundled pythonfmu (other tests), and
    # then build_fmu builds in a subprocess that would not see a patched SAINS_DIR
    code = ("import sys; from pathlib import Path; import fmus.build as b; b.SAINS_DIR = Path(sys.argv[1]); "
            "print(b.build_fmu('altimeter', Path(sys.argv[2])).resolve())")
    r = subprocess.run([sys.executable, "-c", code, str(sains_copy), str(tmp / "patched")], capture_output=True,
                       text=True, timeout=600, cwd=str(REPO))
    assert r.returncode == 0, r.stderr[-3000:]
    patched = Path(r.stdout.strip().splitlines()[-1])
    return {"standard": standard, "patched": patched, "tmp": tmp}


HOST = r"""
import sys, tempfile
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

if sys.argv[1] == "with-installed-sains":   # the host has sains imported, and its altimeter is broken
    import sains.blocks.altimeter as host_alt
    def broken(self, *a, **k):
        raise RuntimeError("the host's installed sains ran")
    host_alt.Altimeter.do_step = broken

tmp = tempfile.mkdtemp()
out = []
for i, path in enumerate(sys.argv[2:]):
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, f"{tmp}/{i}"),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"alt{i}")
    s.instantiate()
    s.setReal([vr["h_true_m"]], [100.0])
    s.setBoolean([vr["noise_enabled"]], [False])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    out.append((s, vr))
for k in range(5):   # interleaved: both instances live at once
    for s, vr in out:
        s.doStep(k * 1.0, 1.0)
print(" ".join(repr(s.getReal([vr["h_meas_m"]])[0]) for s, vr in out))
for s, _ in out:
    s.terminate()
    s.freeInstance()
"""


def _run_host(mode: str, *fmus: Path) -> list[float]:
    r = subprocess.run([sys.executable, "-c", HOST, mode, *map(str, fmus)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return [float(x) for x in r.stdout.split()]


def test_patched_and_standard_builds_have_different_tags_and_guids(builds):
    assert _tag(builds["standard"]) != _tag(builds["patched"])
    assert _guid(builds["standard"]) != _guid(builds["patched"])


@pytest.mark.parametrize("mode", ["plain", "with-installed-sains"])
def test_two_builds_in_one_process_each_run_their_own_code(builds, mode):
    std, patched = _run_host(mode, builds["standard"], builds["patched"])
    assert patched - std == pytest.approx(OFFSET_M, abs=1e-9)
    # the other order: the first-loaded build does not win
    patched2, std2 = _run_host(mode, builds["patched"], builds["standard"])
    assert (std2, patched2) == (std, patched)


def test_two_instances_of_one_build_share_its_code(builds):
    a, b = _run_host("plain", builds["standard"], builds["standard"])
    assert a == b


SEQUENTIAL = r"""
import sys
from fmpy import simulate_fmu
for path in sys.argv[1:]:
    res = simulate_fmu(path, start_time=0.0, stop_time=2.0, step_size=0.1, output_interval=0.1)
    print(path, len(res))
"""


def test_simulate_fmu_of_different_fmus_one_after_another_all_work(builds):
    fmus = [fbuild.build_fmu(n, BUILD_DIR).resolve() for n in ("vehicle", "altimeter", "ekf")]
    order = [fmus[0], fmus[1], builds["patched"], fmus[2], fmus[1], fmus[0]]
    r = subprocess.run([sys.executable, "-c", SEQUENTIAL, *map(str, order)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert [line.split()[1] for line in r.stdout.splitlines()] == ["21"] * len(order)


def test_two_builds_of_the_same_sources_have_the_same_guid(builds):
    again = fbuild.build_fmu("altimeter", builds["tmp"] / "again", force=True)
    assert _guid(again) == _guid(builds["standard"])
    assert _tag(again) == _tag(builds["standard"])
    with zipfile.ZipFile(again) as a, zipfile.ZipFile(builds["standard"]) as b:
        assert sorted(a.namelist()) == sorted(b.namelist())
        for n in a.namelist():
            if n != "modelDescription.xml":
                assert a.read(n) == b.read(n), n


SHARED = r"""
import importlib, shutil, sys, tempfile
sys.path.insert(0, sys.argv[1])
from fmpy_multi_host import open_slaves  # the plain fmpy host of benchmarks/

tag = sys.argv[2]
live = [(s, d) for _, s, _, d in open_slaves(sys.argv[3:], tempfile.mkdtemp())]
for s, _ in live:
    s.doStep(0.0, 1.0)
pkgs = sorted({m.split(".")[0] for m in sys.modules if m.startswith("sains_") and not m.startswith("sains_fmi")})
print(" ".join(pkgs))
# the directory the shared copy was loaded from goes (a host freeing and deleting that FMU): the other
# FMUs' later imports of the package's submodules find them in their own resources
first = sys.modules["sains_" + tag].__path__[0]
shutil.rmtree(live[0][1])
print(importlib.import_module("sains_" + tag + ".packets").__file__.startswith(first))
for s, _ in live[1:]:
    s.doStep(1.0, 1.0)
    s.terminate()
    s.freeInstance()
print("done")
"""


def test_the_fmus_of_one_build_share_one_copy_that_outlives_the_first_directory(builds):
    """The FMUs of one build carry the same sains (their tag is its hash): a process imports it once. When
    the directory it was imported from is deleted, the other FMUs still find its modules (their own copies)."""
    fmus = [fbuild.build_fmu(n, BUILD_DIR).resolve() for n in ("altimeter", "odometer", "imu")]
    tags = {_tag(f) for f in fmus}
    assert len(tags) == 1
    tag = tags.pop()
    r = subprocess.run([sys.executable, "-c", SHARED, str(REPO / "benchmarks"), tag, *map(str, fmus)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    pkgs, from_first, done = r.stdout.split("\n")[:3]
    assert pkgs == f"sains_{tag}" and from_first == "False" and done == "done"


def test_builds_by_one_interpreter_started_under_its_other_names_are_the_same(tmp_path):
    """A venv's python, python3 and python3.11 are one interpreter: the FMU records it one way
    (fmus.build._interpreter), so builds started under either name have the same bytes and GUID."""
    import os

    folder = Path(sys.executable).parent
    names = [n for n in ("python", "python3", f"python3.{sys.version_info.minor}")
             if (folder / n).exists() and os.path.samefile(folder / n, sys.executable)]
    if len(names) < 2:
        pytest.skip(f"{folder} has one name for this interpreter")
    code = ("import sys; from pathlib import Path; import fmus.build as b; "
            "print(b.build_fmu('altimeter', Path(sys.argv[1]), force=True).resolve())")
    built = []
    for n in names[:2]:
        r = subprocess.run([str(folder / n), "-c", code, str(tmp_path / n)], capture_output=True, text=True,
                           timeout=600, cwd=str(REPO))
        assert r.returncode == 0, r.stderr[-3000:]
        built.append(Path(r.stdout.strip().splitlines()[-1]))
    assert _guid(built[0]) == _guid(built[1])
    with zipfile.ZipFile(built[0]) as a, zipfile.ZipFile(built[1]) as b:
        assert a.read("resources/sains_fmu.txt") == b.read("resources/sains_fmu.txt")
