"""The FMUs in a native (C) host without Python, and in a Python host with several FMUs: clean exits.

``tests/native_host.c`` is compiled here with gcc.  It dlopens an FMU's binary with RTLD_LOCAL, with no
libpython preloaded and no PYTHONHOME/PYTHONPATH; the only Python the process can find is a ``python3``
on PATH that has the FMU's declared requirements (the interpreter recorded at build time is removed from
the unzipped copy, so the PATH step of the lookup order is what runs).  Each FMU must instantiate, set up,
initialise, step 100 times, terminate and be freed, and the process must exit 0, every time (3 runs per
FMU here; benchmarks/native_host_soak.py does 10).  Failures of the lookup must reach the FMI logger as one
sentence, with fmi2Instantiate returning NULL.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmus.build import STANDARD, build_fmu

REPO = Path(__file__).resolve().parents[1]
BUILD_DIR = REPO / "build" / "fmus"
HOST_C = Path(__file__).resolve().parent / "native_host.c"
MULTI_HOST = REPO / "benchmarks" / "fmpy_multi_host.py"
RUNS_PER_FMU = 3


def compile_host(out: Path) -> Path:
    import fmpy

    headers = Path(fmpy.__file__).resolve().parent / "c-code"
    exe = out / "native_host"
    subprocess.run(["gcc", "-O1", "-Wall", f"-I{headers}", str(HOST_C), "-o", str(exe), "-ldl"], check=True,
                   capture_output=True, text=True)
    return exe


def python_wrapper(directory: Path, python: str, *flags: str) -> Path:
    """A ``python3`` in ``directory`` that runs ``python`` (a venv's interpreter keeps its venv)."""
    directory.mkdir(parents=True, exist_ok=True)
    w = directory / "python3"
    w.write_text(f"#!/bin/sh\nexec {python} {' '.join(flags)} \"$@\"\n")
    w.chmod(w.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return w


def unzip(fmu: Path, into: Path, forget_build_python: bool = True) -> Path:
    if into.exists():
        shutil.rmtree(into)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(into)
    if forget_build_python:  # as on another machine: the interpreter that built the FMU is not there
        rec = into / "resources" / "sains_fmu.txt"
        rec.write_text("".join(line if not line.startswith("python=") else "python=/nonexistent/python3\n"
                               for line in rec.read_text().splitlines(keepends=True)))
    return into


def model_info(fmu: Path) -> tuple[str, str, str]:
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    reals = [str(v.valueReference) for v in md.modelVariables if v.type == "Real" and v.causality == "output"][:2]
    return md.coSimulation.modelIdentifier, md.guid, ",".join(reals)


def run_native(host: Path, unzipped: Path, info, env: dict, steps: int = 100) -> subprocess.CompletedProcess:
    ident, guid, reals = info
    return subprocess.run([str(host), str(unzipped), ident, guid, str(steps), "0.1", reals], env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    if not shutil.which("gcc"):
        pytest.skip("gcc is needed to compile the native host")
    tmp = tmp_path_factory.mktemp("native")
    host = compile_host(tmp)
    fmus = {n: build_fmu(n, BUILD_DIR).resolve() for n in STANDARD}
    dirs = {n: unzip(p, tmp / "u" / n) for n, p in fmus.items()}
    bindir = tmp / "bin"
    python_wrapper(bindir, sys.executable)
    env = {"PATH": f"{bindir}:/usr/bin:/bin"}
    return {"host": host, "fmus": fmus, "dirs": dirs, "env": env, "tmp": tmp,
            "info": {n: model_info(p) for n, p in fmus.items()}}


@pytest.mark.parametrize("name", STANDARD)
def test_every_fmu_steps_in_a_native_host_and_the_process_exits_0_every_time(setup, name):
    for run in range(RUNS_PER_FMU):
        r = run_native(setup["host"], setup["dirs"][name], setup["info"][name], setup["env"])
        assert r.returncode == 0, (name, run, r.returncode, r.stdout[-2000:], r.stderr[-2000:])
        assert "DONE 100 steps" in r.stdout and "PYTHON IN PROCESS BEFORE" not in r.stdout, r.stdout[-2000:]
        # the slave found the binary that instantiated it: gets and sets come from the block's stores
        assert "DIRECT 1" in r.stdout.splitlines(), r.stdout[-2000:]
        assert not [line for line in r.stdout.splitlines() if line.startswith("LOG 3")], r.stdout[-2000:]


def test_native_and_python_hosts_compute_the_same_values(setup):
    """The interpreter the shim starts runs the same model: the odometer's outputs equal fmpy's."""
    from fmpy import simulate_fmu

    name = "odometer"
    r = run_native(setup["host"], setup["dirs"][name], setup["info"][name], setup["env"], steps=20)
    assert r.returncode == 0, r.stdout
    native = {int(a): float(b) for _, a, b in (line.split() for line in r.stdout.splitlines()
                                                if line.startswith("REAL "))}
    res = simulate_fmu(str(setup["fmus"][name]), start_time=0.0, stop_time=2.0, step_size=0.1, output_interval=0.1)
    from fmpy import read_model_description
    md = read_model_description(str(setup["fmus"][name]))
    by_vr = {v.valueReference: v.name for v in md.modelVariables}
    assert native
    for vr, value in native.items():
        assert res[by_vr[vr]][-1] == value, by_vr[vr]


def _error_lines(r: subprocess.CompletedProcess) -> list[str]:
    return [line for line in r.stdout.splitlines() if line.startswith("LOG 3")]


def test_sains_fmu_python_comes_first_and_a_bad_one_is_one_logged_sentence(setup):
    env = dict(setup["env"], SAINS_FMU_PYTHON="/nonexistent/bin/python")
    r = run_native(setup["host"], setup["dirs"]["altimeter"], setup["info"]["altimeter"], env)
    assert r.returncode == 3 and "INSTANTIATE NULL" in r.stdout, r.stdout
    errs = _error_lines(r)
    assert len(errs) == 1 and "SAINS_FMU_PYTHON=/nonexistent/bin/python is not an executable file" in errs[0]
    # a good SAINS_FMU_PYTHON is used even with no python3 on PATH
    env = {"PATH": "/nonexistent", "SAINS_FMU_PYTHON": str(setup["env"]["PATH"].split(":")[0] + "/python3")}
    r = run_native(setup["host"], setup["dirs"]["altimeter"], setup["info"]["altimeter"], env)
    assert r.returncode == 0, r.stdout


def test_the_interpreter_recorded_at_build_is_second(setup):
    d = unzip(setup["fmus"]["altimeter"], setup["tmp"] / "u_recorded", forget_build_python=False)
    r = run_native(setup["host"], d, setup["info"]["altimeter"], {"PATH": "/nonexistent"})
    assert r.returncode == 0, r.stdout
    r = run_native(setup["host"], setup["dirs"]["altimeter"], setup["info"]["altimeter"], {"PATH": "/nonexistent"})
    assert r.returncode == 3
    errs = _error_lines(r)
    assert len(errs) == 1 and "needs a Python and the host process has none" in errs[0], r.stdout
    assert "SAINS_FMU_PYTHON" in errs[0] and "requirements.txt" in errs[0]


def test_a_python_without_the_requirements_is_named_with_what_it_lacks(setup):
    bare = python_wrapper(setup["tmp"] / "bare", sys.executable, "-S")  # no site-packages
    r = run_native(setup["host"], setup["dirs"]["altimeter"], setup["info"]["altimeter"],
                   {"PATH": f"{bare.parent}:/usr/bin:/bin"})
    assert r.returncode == 3
    errs = _error_lines(r)
    assert len(errs) == 1, r.stdout
    assert "(python3 on PATH) lacks" in errs[0] and "numpy" in errs[0] and "pip install -r" in errs[0], errs[0]


def test_a_multi_fmu_python_host_exits_0_every_time(setup):
    """Six FMUs at once in one fmpy process, and fmpy.simulate_fmu on each in turn (benchmarks: 20 runs)."""
    fmus = [str(setup["fmus"][n]) for n in STANDARD]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    for args in (["--steps", "50"], ["--steps", "50"], ["--simulate", "--steps", "20"]):
        r = subprocess.run([sys.executable, str(MULTI_HOST), *fmus, *args], capture_output=True, text=True,
                           timeout=600, env=env, cwd=str(setup["tmp"]))
        assert r.returncode == 0, (args, r.returncode, r.stderr[-3000:])
        assert len(r.stdout.splitlines()) == len(fmus), r.stdout


@pytest.mark.slow
def test_no_invalid_memory_access_through_the_fmu_binaries_under_valgrind(setup):
    """pythonfmu's exit-time double release of its interpreter guard (fixed in the shim) showed as an
    invalid read in finalizePythonInterpreter; it crashed about 1 run in 7 with glibc's heap checks."""
    import re

    if not shutil.which("valgrind"):
        pytest.skip("valgrind is not installed")
    fmus = [str(setup["fmus"][n]) for n in ("altimeter", "odometer")]
    r = subprocess.run(["valgrind", "--error-limit=no", "--num-callers=30", sys.executable, str(MULTI_HOST), *fmus,
                        "--steps", "5"], capture_output=True, text=True, timeout=1800, cwd=str(setup["tmp"]),
                       env=dict(os.environ, PYTHONMALLOC="malloc"))
    assert r.returncode == 0, r.stderr[-3000:]
    blocks = re.split(r"(?m)^==\d+==\s*$", r.stderr)
    bad = [b for b in blocks if ("Invalid" in b or "free'd" in b) and "binaries/linux64" in b]
    assert not bad, bad[0][:3000]
