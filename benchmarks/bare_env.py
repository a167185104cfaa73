"""The FMUs and the exported SSP in a bare environment: a venv WITHOUT sains, with only the FMUs' requirements.

    PYTHONPATH=. python benchmarks/bare_env.py [--duration-s 2] [--venv DIR | --cached]

1. A fresh venv (``python -m venv`` of the build's CPython, with pip) in a temporary directory, into
   which ``pip install -r`` puts exactly the union of the standard FMUs' ``resources/requirements.txt``
   (the files must agree on every pin).  ``import sains`` must fail there.  ``--cached`` keeps the venv
   under ``build/bare_env/<hash of the requirements>`` and reuses it (what tests/test_bare_env.py does).
2. Each standard FMU in the native C host of tests/test_native_host.py (RTLD_LOCAL, no libpython
   preloaded, the interpreter recorded at build removed), with the bare venv's python as the only
   ``python3`` on PATH: exit 0, and every output value equal to the same run with the project's python.
3. The exported SSP of mars_mimu (``--duration-s``) against our master's Jacobi run (FMU backend):
   * libcosim (libcosimpy) and ecos (ecospy) hosted by the bare venv's python, by the standalone
     ``benchmarks/bare_env_host.py``, with only the master's package added to its path: every filter
     and truth output after every step bit-identical, every parameter read back equal to the file's;
   * ecos's native program (no Python in the process), the FMUs' Python found through
     ``SAINS_FMU_PYTHON`` = the bare venv's: exit 0 and its CSV equal to our run printed the same way
     (the program writes ``%f``, 6 decimals, so bit-identity cannot be read from it).
Prints a table of the checks and the timings; exits 1 if any check failed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from test_native_host import compile_host, model_info, python_wrapper, run_native, unzip

from fmus.build import STANDARD, build_fmu

HOST_SCRIPT = REPO / "benchmarks" / "bare_env_host.py"
CACHE = REPO / "build" / "bare_env"
COMPARED = (*(("ekf", n) for n in ("lat_rad", "lon_rad", "h_m", "sigma_north_m", "sigma_east_m", "sigma_up_m",
                                     "t_nav_s")),
            *(("vehicle", n) for n in ("lat_true_rad", "lon_true_rad", "h_true_m", "q_lc_true[1]", "q_lc_true[2]",
                                       "q_lc_true[3]", "q_lc_true[4]")))
MASTER_PACKAGES = {"libcosim": "libcosimpy", "ecos": "ecospy"}


class Check:
    """The rows of the printed table."""

    def __init__(self):
        self.rows: list[tuple[str, bool, str]] = []

    def __call__(self, what: str, ok: bool, detail: str = "") -> bool:
        self.rows.append((what, bool(ok), detail))
        print(f"  {'PASS' if ok else 'FAIL'}  {what}  {detail}", flush=True)
        return bool(ok)

    @property
    def ok(self) -> bool:
        return all(ok for _, ok, _ in self.rows)

    def table(self) -> str:
        w = max(len(r[0]) for r in self.rows)
        return "\n".join(f"| {what:<{w}} | {'pass' if ok else 'FAIL'} | {d} |" for what, ok, d in self.rows)


def union_requirements(fmus: dict[str, Path]) -> list[str]:
    """The union of the FMUs' requirements.txt; a distribution pinned to two versions is an error."""
    pins: dict[str, tuple[str, str]] = {}
    for name, fmu in fmus.items():
        with zipfile.ZipFile(fmu) as z:
            lines = z.read("resources/requirements.txt").decode().split()
        for line in lines:
            dist, sep, version = line.partition("==")
            if not sep or not version:
                raise SystemExit(f"{name}.fmu: requirement {line!r} is not an exact pin (dist==version)")
            key = dist.lower().replace("_", "-")
            if key in pins and pins[key][0] != version:
                raise SystemExit(f"the FMUs disagree on {dist}: {pins[key][1]} pins {pins[key][0]}, "
                                 f"{name} pins {version}")
            pins.setdefault(key, (version, name))
    return sorted(f"{d}=={v}" for d, (v, _) in pins.items())


def base_python() -> str:
    """The CPython the FMUs were built with (a venv's base interpreter), same major.minor."""
    v = f"{sys.version_info.major}.{sys.version_info.minor}"
    for cand in (Path(sys.base_prefix) / "bin" / f"python{v}", Path(sys.base_prefix) / "bin" / "python3"):
        if cand.is_file():
            return str(cand)
    raise SystemExit(f"no python{v} under {sys.base_prefix}")


def clean_env(**extra: str) -> dict[str, str]:
    """No PYTHONPATH/PYTHONHOME/virtualenv: only what is given and a system PATH."""
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp"), "LANG": "C.UTF-8"}
    env.update(extra)
    return env


def pip_env() -> dict[str, str]:
    """clean_env plus this environment's proxy and pip settings (how pip reaches the package index)."""
    keep = {k: v for k, v in os.environ.items() if k.lower().endswith("_proxy") or k.startswith("PIP_")
            or k in ("SSL_CERT_FILE", "SSL_CERT_DIR", "REQUESTS_CA_BUNDLE")}
    return clean_env(**keep)


def make_venv(reqs: list[str], where: Path) -> tuple[Path, float, float]:
    """A venv at ``where`` with exactly ``reqs``: (its python, venv seconds, pip seconds)."""
    t0 = time.perf_counter()
    subprocess.run([base_python(), "-m", "venv", str(where)], check=True, env=clean_env(), capture_output=True)
    t1 = time.perf_counter()
    req_file = where / "requirements.txt"
    req_file.write_text("".join(r + "\n" for r in reqs))
    py = where / "bin" / "python"
    r = subprocess.run([str(py), "-m", "pip", "install", "--disable-pip-version-check", "--no-input", "-q",
                        "-r", str(req_file)], env=pip_env(), capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"pip install -r {req_file} failed:\n{r.stderr[-3000:]}")
    return py, t1 - t0, time.perf_counter() - t1


def cached_venv(reqs: list[str]) -> tuple[Path, float, float, bool]:
    """The venv of these requirements under build/bare_env/<hash>, made once (a marker says it is complete)."""
    key = hashlib.sha256(("\n".join(reqs) + base_python()).encode()).hexdigest()[:12]
    where = CACHE / key
    marker = where / "sains_bare_env.ok"
    if marker.is_file():
        return where / "bin" / "python", 0.0, 0.0, True
    shutil.rmtree(where, ignore_errors=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    py, tv, tp = make_venv(reqs, where)
    marker.write_text("\n".join(reqs) + "\n")
    return py, tv, tp, False


def installed(py: Path) -> list[str]:
    r = subprocess.run([str(py), "-m", "pip", "list", "--format=freeze", "--disable-pip-version-check"],
                       env=clean_env(), capture_output=True, text=True, check=True)
    return sorted(line for line in r.stdout.split() if not line.lower().startswith(("pip==", "setuptools==")))


def all_outputs(fmu: Path) -> tuple[str, str, str]:
    """model_info of test_native_host, with every Real output (it takes two)."""
    from fmpy import read_model_description

    ident, guid, _ = model_info(fmu)
    md = read_model_description(str(fmu))
    return ident, guid, ",".join(str(v.valueReference) for v in md.modelVariables
                                 if v.type == "Real" and v.causality == "output")


def _reals(r: subprocess.CompletedProcess) -> dict[int, str]:
    return {int(a): b for _, a, b in (line.split() for line in r.stdout.splitlines() if line.startswith("REAL "))}


def check_native(check: Check, fmus: dict[str, Path], bare_py: Path, tmp: Path) -> None:
    tmp.mkdir(parents=True, exist_ok=True)
    host = compile_host(tmp)
    bare_bin = tmp / "bin_bare"
    project_bin = tmp / "bin_project"
    python_wrapper(bare_bin, str(bare_py))
    python_wrapper(project_bin, sys.executable)
    for name, fmu in fmus.items():
        d = unzip(fmu, tmp / "u" / name)
        info = all_outputs(fmu)
        t0 = time.perf_counter()
        bare = run_native(host, d, info, clean_env(PATH=f"{bare_bin}:/usr/bin:/bin"))
        wall = time.perf_counter() - t0
        ref = run_native(host, d, info, clean_env(PATH=f"{project_bin}:/usr/bin:/bin"))
        errors = [line for line in bare.stdout.splitlines() if line.startswith("LOG 3")]
        ok = bare.returncode == 0 and "DONE 100 steps" in bare.stdout and not errors
        check(f"native C host, {name}: 100 steps, exit 0", ok,
              f"exit {bare.returncode}, {wall:.1f} s" + (f"; {errors[0][:300]}" if errors else ""))
        same = ok and ref.returncode == 0 and _reals(bare) == _reals(ref) and _reals(bare)
        check(f"native C host, {name}: outputs = project python's", same,
              f"{len(_reals(bare))} values, printed with %.17g")


def _host_path(tmp: Path, master: str) -> Path:
    """A directory holding only the master's package (from this environment), for the bare python's path."""
    import importlib.util

    d = tmp / f"host_{master}"
    d.mkdir(exist_ok=True)
    pkg = Path(importlib.util.find_spec(MASTER_PACKAGES[master]).origin).parent
    (d / pkg.name).symlink_to(pkg, target_is_directory=True)
    return d


def jacobi_reference(duration_s: float, out: Path):
    from orchestrator.export import export_ssp
    from orchestrator.run import run_scenario
    from orchestrator.scenario import load_scenario

    scn = load_scenario("mars_mimu").with_overrides(duration_s=duration_s)
    ssp, exp = export_ssp(scn, out)
    jac = scn.with_overrides(coupling="jacobi", record_interval_s=scn["scenario"]["step_size_s"])
    table = run_scenario(jac, None, backend="fmu", write=False, plot=False).table
    return ssp, json.loads(exp.read_text()), table


def check_python_masters(check: Check, bare_py: Path, ssp: Path, exp: dict, jac, tmp: Path) -> None:
    from orchestrator.third_party import ThirdPartyError, _check_parameters, _expected_parameters

    expected, pset = _expected_parameters(ssp, exp["parameter_set"])
    tmp.mkdir(parents=True, exist_ok=True)
    spec = tmp / "spec.json"
    spec.write_text(json.dumps({"variables": COMPARED,
                                "parameters": {c: {k: t for k, (t, _) in p.items()} for c, p in expected.items()}}))
    n = exp["n_steps"]
    for master in ("libcosim", "ecos"):
        out = tmp / f"{master}.npz"
        work = tmp / f"work_{master}"
        work.mkdir()
        env = clean_env(PYTHONPATH=str(_host_path(tmp, master)), TMPDIR=str(work), SAINS_FMU_PYTHON=str(bare_py))
        t0 = time.perf_counter()
        r = subprocess.run([str(bare_py), str(HOST_SCRIPT), master, str(ssp), str(n), repr(exp["step_size_s"]), pset,
                            str(spec), str(out)], env=env, cwd=work, capture_output=True, text=True, timeout=900)
        wall = time.perf_counter() - t0
        if not check(f"{master} in the bare python: {n} steps", r.returncode == 0 and out.is_file(),
                     f"exit {r.returncode}, {wall:.1f} s {r.stderr.strip()[-300:]}"):
            continue
        with np.load(out, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            values = {k[2:]: z[k] for k in z.files if k.startswith("v:")}
            t = z["time_s"]
        site = [f for f in meta["module_files"] if "site-packages" in f]
        foreign = [f for f in site if not f.startswith((meta["prefix"], str(work), str(tmp)))]
        check(f"{master}: every site-packages module from the bare venv (or the master's own)",
              meta["prefix"] == str(bare_py.parent.parent) and site and not foreign,
              f"{len(site)} module files; foreign: {foreign[:3]}" if foreign else f"{len(site)} module files")
        try:
            check(f"{master}: parameters read back = the file's", True,
                  f"{_check_parameters(master, expected, meta['read_back'])} values")
        except ThirdPartyError as exc:
            check(f"{master}: parameters read back = the file's", False, str(exc))
        check(f"{master}: times = our Jacobi run's", np.allclose(t, jac["time_s"][1:], rtol=0, atol=1e-9), "")
        diff = [f"{c}.{v}" for c, v in COMPARED if not np.array_equal(values[f"{c}.{v}"], jac[v][1:])]
        check(f"{master}: {len(COMPARED)} outputs x {n} steps bit-identical to our Jacobi run", not diff,
              f"differ: {diff}" if diff else f"FMU code: {', '.join(meta['modules_sains'][:1])}...")


def check_ecos_program(check: Check, bare_py: Path, ssp: Path, exp: dict, jac, tmp: Path) -> None:
    import ecospy

    work = tmp / "work_ecos_program"
    work.mkdir()
    exe = work / "ecos"
    shutil.copyfile(Path(ecospy.__file__).parent / "binaries" / "ecos", exe)  # the wheel ships it without +x
    exe.chmod(0o755)
    cmd = [str(exe), "simulate", "--path", str(ssp), "--stepSize", repr(exp["step_size_s"]), "--stopTime",
           repr(exp["stop_time_s"]), "--parameterSet", exp["parameter_set"], "--noParallel", "-l", "warn"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=clean_env(SAINS_FMU_PYTHON=str(bare_py), TMPDIR=str(work)), cwd=work,
                       capture_output=True, text=True, timeout=900)
    wall = time.perf_counter() - t0
    csv = work / f"{ssp.stem}.csv"
    if not check("ecos program (no Python preloaded), SAINS_FMU_PYTHON = bare", r.returncode == 0 and csv.is_file(),
                 f"exit {r.returncode}, {wall:.1f} s {r.stderr.strip()[-300:]}"):
        return
    # control: a missing SAINS_FMU_PYTHON (the interpreter recorded at build still exists) must fail with the
    # shim's sentence, which ecos logs at debug level (ecos 0.7.2 then goes on with the NULL instances: SIGSEGV)
    neg = work / "missing_python"
    neg.mkdir()
    r = subprocess.run(cmd[:-1] + ["debug"], env=clean_env(SAINS_FMU_PYTHON="/nonexistent/python3", TMPDIR=str(neg)),
                       cwd=neg, capture_output=True, text=True, timeout=900)
    said = (r.stdout + r.stderr).count("SAINS_FMU_PYTHON=/nonexistent/python3 is not an executable file")
    check("ecos program: it is SAINS_FMU_PYTHON that is used (a missing one fails)", r.returncode != 0 and said >= 6,
          f"exit {r.returncode}, the shim's error logged by {said} FMU instances")
    lines = csv.read_text().splitlines()
    header = [h.strip() for h in lines[0].split(", ")]  # (names such as innov_s_c[1,2] hold a bare comma)
    rows = [line.split(", ") for line in lines[1:]]
    n = exp["n_steps"]
    # row k is the time k*dt, after step k (row 0: after initialisation), as our row k; the program
    # writes rows 0 .. n-1, not the state after its last step
    bad = []
    for c, v in COMPARED:
        col = header.index(f"{c}::{v}[REAL]")
        if [row[col].strip() for row in rows] != [f"{x:.6f}" for x in jac[v][:len(rows)]]:
            bad.append(f"{c}.{v}")
    times_ok = [float(row[1]) for row in rows] == [round(k * exp["step_size_s"], 9) for k in range(len(rows))]
    check(f"ecos program: CSV rows 0..{len(rows) - 1} = our Jacobi run printed with %f",
          len(rows) == n and times_ok and not bad, f"differ: {bad}" if bad else f"{len(COMPARED)} outputs")


def run(duration_s: float = 2.0, venv: Path | None = None, cached: bool = False, tmp: Path | None = None) -> Check:
    check = Check()
    own_tmp = tmp is None
    tmp = Path(tempfile.mkdtemp(prefix="sains_bare_")) if own_tmp else Path(tmp)
    os.environ.setdefault("SAINS_BUILD_DIR", str(REPO / "build" / "fmus"))  # export and master: the same FMUs
    cwd = os.getcwd()
    os.chdir(tmp)  # the native host's Python and `python -c` put the working directory on sys.path
    try:
        fmus = {n: build_fmu(n, Path(os.environ["SAINS_BUILD_DIR"])).resolve() for n in STANDARD}
        reqs = union_requirements(fmus)
        print(f"requirements (union of {len(fmus)} FMUs, no conflicting pin): {' '.join(reqs)}", flush=True)
        if venv is not None:
            py, tv, tp, reused = Path(venv) / "bin" / "python", 0.0, 0.0, True
        elif cached:
            py, tv, tp, reused = cached_venv(reqs)
        else:
            py, tv, tp = make_venv(reqs, tmp / "venv")
            reused = False
        check("venv: " + ("reused" if reused else f"made ({tv:.1f} s) and pip install -r ({tp:.1f} s)"), True, str(py))
        have = installed(py)
        extra = sorted(set(have) - set(reqs))
        check("venv holds the requirements (and their own dependencies)", set(reqs) <= set(have),
              f"also: {' '.join(extra) or 'nothing'}")
        r = subprocess.run([str(py), "-c", "import sains; print(sains.__file__)"], env=clean_env(),
                           capture_output=True, text=True)
        check("import sains fails in the venv", r.returncode != 0 and "No module named 'sains'" in r.stderr,
              r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"it imported {r.stdout.strip()}")
        check_native(check, fmus, py, tmp / "native")
        ssp, exp, jac = jacobi_reference(duration_s, tmp / "export")
        check_python_masters(check, py, ssp, exp, jac, tmp / "masters")
        check_ecos_program(check, py, ssp, exp, jac, tmp / "masters")
    finally:
        os.chdir(cwd)
        if own_tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    return check


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration-s", type=float, default=2.0, help="mars_mimu duration of the SSP runs (>= 1 s)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--venv", type=Path, help="use this venv instead of making one")
    g.add_argument("--cached", action="store_true", help="reuse/keep the venv under build/bare_env/<hash>")
    a = ap.parse_args()
    t0 = time.perf_counter()
    check = run(a.duration_s, a.venv, a.cached)
    print(f"\n{sum(ok for _, ok, _ in check.rows)}/{len(check.rows)} checks passed in "
          f"{time.perf_counter() - t0:.0f} s\n{check.table()}")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
