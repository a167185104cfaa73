"""Run an exported SSP package in third-party co-simulation masters: libcosim and ecos.

:func:`run_master` runs ``<scenario>.ssp`` (written by :func:`orchestrator.export.export_ssp`)
for a number of fixed steps in

* **libcosim** (Open Simulation Platform, through ``libcosimpy``):
  ``CosimExecution.from_ssp_file(ssp, step_size=<ns>)``, a time-series observer
  on every recorded variable, ``step(n)``; times are integer nanoseconds;
* **ecos** (Vico, through ``ecospy``): ``EcosSimulation(step_size, ssp_path)``,
  ``init(parameter_set=<name>)``, then ``step(1)`` and ``get_real`` per step.

and returns a :class:`MasterRun`: the master's time after each step and the
full-precision (float64) value of each recorded variable after each step, by
default the filter's estimates and sigmas, ``t_nav_s``, the vehicle truth and
the sensors' time tags.

Parameters are verified, not trusted: after initialisation every parameter
value of the system description (the scenario's parameter set) is read back
from the running FMUs and compared with the file, bit for bit.  ecos silently
ignores a parameter-set name it does not know and libcosim applies the first
set it finds; either would run the FMUs on their default values (other seeds,
other instruments), which :class:`ThirdPartyError` reports instead.

Both masters couple Jacobi-style (every input from the previous step's outputs)
and step every component at the base step; see the module docstring of
``tests/test_third_party.py`` for what that implies and the measured agreement.

Process isolation: by default each run is a child process
(``python -m orchestrator.third_party_cli``, which is also the command line), with ``TMPDIR`` pointing to a private
directory that is removed afterwards.  The FMUs are pythonfmu FMUs: they run
inside the host's Python interpreter, so a Python host (libcosimpy, ecospy)
needs nothing else; the child also keeps an FMU crash from taking the caller
down and cleans up what ecos leaves behind (it unpacks every .ssp and .fmu into
``$TMPDIR/ecos_*`` and never removes them).  A *native* host (ecos's own
``ecos`` command-line program, ``proxyfmu``, libcosim's ``cosim``) has no
Python: it needs :func:`native_host_env` (``LD_PRELOAD`` of libpython,
``PYTHONHOME`` and ``PYTHONPATH``), otherwise pythonfmu's library fails to load
(``undefined symbol: _Py_NoneStruct``) or the embedded interpreter crashes.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sains.errors import SainsInputError

__all__ = ["MASTERS", "DEFAULT_VARIABLES", "MasterRun", "ThirdPartyError", "run_master", "run_libcosim",
           "run_ecos", "native_host_env", "read_experiment"]

MASTERS = ("libcosim", "ecos")

#: (component, variable) recorded after every step
DEFAULT_VARIABLES: tuple[tuple[str, str], ...] = (
    *(("ekf", n) for n in ("lat_rad", "lon_rad", "h_m", "sigma_north_m", "sigma_east_m", "sigma_up_m", "t_nav_s")),
    *(("vehicle", n) for n in ("lat_true_rad", "lon_true_rad", "h_true_m", "q_lc_true[1]", "q_lc_true[2]",
                               "q_lc_true[3]", "q_lc_true[4]", "t_tdb_s")),
    ("star_sensor", "frame_time_s"), ("altimeter", "h_time_s"), ("imu", "dt_imu_s"),
)

_REPO = Path(__file__).resolve().parents[1]


class ThirdPartyError(RuntimeError):
    """A third-party master failed, or did not run the system as described."""


@dataclass
class MasterRun:
    """What a third-party master computed: values after each of ``n_steps`` steps."""

    master: str
    ssp_path: Path
    parameter_set: str
    step_size_s: float
    n_steps: int
    time_s: np.ndarray  # the master's time after each step (libcosim: integer ns * 1e-9)
    values: dict[str, np.ndarray] = field(default_factory=dict)  # "component.variable" -> float64 per step
    parameters_checked: int = 0
    wall_s: float = 0.0

    def __getitem__(self, key: str) -> np.ndarray:
        return self.values[key]


# -- experiment and system description --------------------------------------------------------------
def read_experiment(ssp_path: Path) -> dict:
    """``experiment.json`` beside an exported ``.ssp`` (empty if there is none, or it is another package's)."""
    p = Path(ssp_path).with_name("experiment.json")
    if not p.is_file():
        return {}
    try:
        exp = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise SainsInputError("experiment", str(p), f"cannot be read ({exc})") from None
    if not isinstance(exp, dict) or exp.get("ssp", Path(ssp_path).name) != Path(ssp_path).name:
        return {}
    return exp


def _expected_parameters(ssp_path: Path, parameter_set: str | None) -> tuple[dict[str, dict[str, tuple]], str]:
    """Parameter values of the package's system description: component -> name -> (type, value)."""
    from .ssp import read_ssd

    with tempfile.TemporaryDirectory(prefix="sains_ssd_") as tmp:
        try:
            with zipfile.ZipFile(ssp_path) as z:
                z.extract("SystemStructure.ssd", tmp)
        except (OSError, KeyError, zipfile.BadZipFile) as exc:
            raise SainsInputError("ssp", str(ssp_path), f"is not an SSP package with a SystemStructure.ssd ({exc})") \
                from None
        system = read_ssd(Path(tmp) / "SystemStructure.ssd", parameter_set)
    out = {}
    for comp in system.components:
        types = {c.name: c.type for c in comp.connectors}
        out[comp.name] = {n: (types.get(n, "Real"), v) for n, v in comp.parameters.items()}
    return out, system.parameter_set


def _check_parameters(master: str, expected: dict, read_back: dict) -> int:
    """Compare read-back parameter values with the file's; returns how many were checked."""
    bad = []
    n = 0
    for comp, params in expected.items():
        for name, (typ, want) in params.items():
            got = read_back[comp][name]
            n += 1
            same = (got == want) if typ != "Real" else (float(got) == float(want) or
                                                         (math.isnan(got) and math.isnan(want)))
            if not same:
                bad.append(f"{comp}.{name} = {got!r}, the system description says {want!r}")
    if bad:
        raise ThirdPartyError(f"{master} did not apply the parameter set ({len(bad)} of {n} parameters differ; "
                              f"first: {bad[0]})")
    return n


# -- the masters (run in this process) ----------------------------------------------------------------
def _libcosim(ssp_path: Path, step_size_s: float, n_steps: int, variables, expected) -> dict:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    step_ns = int(round(step_size_s * 1e9))
    try:
        ex = CosimExecution.from_ssp_file(str(ssp_path), step_size=step_ns)
    except AssertionError as exc:
        raise ThirdPartyError(f"libcosim cannot load {ssp_path}: {exc}") from None
    index = {}
    for info in ex.slave_infos():
        index[info.name.decode()] = info.index
    var_desc = {name: {v.name.decode(): v for v in ex.slave_variables(i)} for name, i in index.items()}

    def ref(comp: str, var: str):
        try:
            return var_desc[comp][var]
        except KeyError:
            raise ThirdPartyError(f"libcosim: no variable {comp}.{var}") from None

    series = CosimObserver.create_time_series()
    last = CosimObserver.create_last_value()
    ex.add_observer(series)
    ex.add_observer(last)
    for comp, var in variables:
        v = ref(comp, var)
        if CosimVariableType(v.type) != CosimVariableType.REAL:
            raise ThirdPartyError(f"libcosim: {comp}.{var} is not a Real variable")
        series.start_time_series(index[comp], v.reference, CosimVariableType.REAL)

    wall0 = time.perf_counter()
    if not ex.step(n_steps):
        from libcosimpy._internal import get_last_error_message
        raise ThirdPartyError(f"libcosim failed at t = {ex.status().current_time * 1e-9:g} s: "
                              f"{get_last_error_message()}")
    wall = time.perf_counter() - wall0
    if ex.status().current_time != n_steps * step_ns:
        raise ThirdPartyError(f"libcosim stopped at {ex.status().current_time} ns, not {n_steps * step_ns} ns")

    # parameters, read back through the last-value observer (fixed parameters do not change)
    getters = {"Real": last.last_real_values, "Integer": last.last_integer_values,
               "Boolean": last.last_boolean_values, "String": last.last_string_values}
    read_back: dict[str, dict[str, Any]] = {}
    for comp, params in expected.items():
        read_back[comp] = {}
        for typ in ("Real", "Integer", "Boolean", "String"):
            names = [n for n, (t, _) in params.items() if t == typ]
            if not names:
                continue
            vals = getters[typ](index[comp], [ref(comp, n).reference for n in names])
            if typ == "String":
                vals = [v.decode() for v in vals]
            read_back[comp].update(zip(names, vals))
    n_checked = _check_parameters("libcosim", expected, read_back)

    out: dict[str, np.ndarray] = {}
    t_ns = None
    for comp, var in variables:
        # samples of steps 1 .. n (step 0, the initial values, is not needed and is not always kept)
        times, steps, vals = series.time_series_real_samples(index[comp], ref(comp, var).reference, from_step=1,
                                                             sample_count=n_steps)
        if list(steps) != list(range(1, n_steps + 1)):
            raise ThirdPartyError(f"libcosim returned steps {steps[:3]}... for {comp}.{var}, not 1 .. {n_steps}")
        if t_ns is None:
            t_ns = np.array(times, dtype=np.int64)
        out[f"{comp}.{var}"] = np.array(vals, dtype=np.float64)
    return {"time_s": t_ns * 1e-9, "values": out, "parameters_checked": n_checked, "wall_s": wall}


def _ecos(ssp_path: Path, step_size_s: float, n_steps: int, variables, expected, parameter_set: str) -> dict:
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("warn")
    try:
        sim = EcosSimulation(step_size=step_size_s, ssp_path=str(ssp_path))
    except Exception as exc:  # noqa: BLE001 - ecospy raises a bare Exception with the library's message
        raise ThirdPartyError(f"ecos cannot load {ssp_path}: {exc}") from None
    try:
        if not sim.init(parameter_set=parameter_set):
            raise ThirdPartyError(f"ecos failed to initialise: {EcosLib.get_last_error()}")
        getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool,
                   "String": sim.get_string}
        read_back = {comp: {n: getters[t](f"{comp}::{n}") for n, (t, _) in params.items()}
                     for comp, params in expected.items()}
        n_checked = _check_parameters("ecos", expected, read_back)
        ids = [f"{comp}::{var}" for comp, var in variables]
        get = sim.get_real
        t = np.zeros(n_steps)
        vals = np.zeros((n_steps, len(ids)))
        wall0 = time.perf_counter()
        for k in range(n_steps):
            t[k] = sim.step(1)
            vals[k] = [get(i) for i in ids]
        wall = time.perf_counter() - wall0
        if not math.isclose(t[-1], n_steps * step_size_s, rel_tol=1e-9):
            raise ThirdPartyError(f"ecos stopped at t = {t[-1]!r} s, not {n_steps * step_size_s!r} s "
                                  f"({EcosLib.get_last_error()})")
        sim.terminate()
    finally:
        sim.free()
    out = {f"{comp}.{var}": vals[:, j].copy() for j, (comp, var) in enumerate(variables)}
    return {"time_s": t, "values": out, "parameters_checked": n_checked, "wall_s": wall}


def _parameter_set(ssp_path: Path, parameter_set: str | None) -> tuple[dict, str]:
    """The package's parameter values (``parameter_set``, or its only set); refuses a name it lacks."""
    expected, set_name = _expected_parameters(ssp_path, parameter_set)
    if parameter_set is not None and set_name != parameter_set:
        raise SainsInputError("parameter set", parameter_set, f"is not in {ssp_path.name}")
    return expected, set_name


def _run_here(master: str, ssp_path: Path, step_size_s: float, n_steps: int, parameter_set: str | None,
              variables) -> MasterRun:
    expected, set_name = _parameter_set(ssp_path, parameter_set)
    if master == "libcosim":
        res = _libcosim(ssp_path, step_size_s, n_steps, variables, expected)
    elif master == "ecos":
        res = _ecos(ssp_path, step_size_s, n_steps, variables, expected, set_name)
    else:
        raise SainsInputError("master", master, "allowed values are " + ", ".join(MASTERS))
    return MasterRun(master, ssp_path, set_name, step_size_s, n_steps, res["time_s"], res["values"],
                     res["parameters_checked"], res["wall_s"])


# -- the public entry points ------------------------------------------------------------------------
def _resolve_run(ssp_path: Path, step_size_s: float | None, n_steps: int | None, parameter_set: str | None):
    ssp_path = Path(ssp_path).resolve()
    if not ssp_path.is_file():
        raise SainsInputError("ssp", str(ssp_path), "does not exist")
    exp = read_experiment(ssp_path)
    dt = float(step_size_s if step_size_s is not None else exp.get("step_size_s", float("nan")))
    if not (dt > 0 and math.isfinite(dt)):
        raise SainsInputError("step_size_s", dt, "must be a positive number (or given in experiment.json)")
    n = n_steps if n_steps is not None else exp.get("n_steps")
    if n is None and "stop_time_s" in exp:
        n = int(round(exp["stop_time_s"] / dt))
    if isinstance(n, np.integer):
        n = int(n)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise SainsInputError("n_steps", n, "must be a positive integer (or given in experiment.json)")
    pset = parameter_set if parameter_set is not None else exp.get("parameter_set")
    return ssp_path, dt, n, pset


def run_master(master: str, ssp_path: Path, n_steps: int | None = None, step_size_s: float | None = None,
               parameter_set: str | None = None, variables=DEFAULT_VARIABLES, isolate: bool = True,
               timeout_s: float = 900.0) -> MasterRun:
    """Run an exported package in ``master`` ("libcosim" or "ecos").

    ``n_steps``, ``step_size_s`` and ``parameter_set`` default to the package's
    ``experiment.json``.  With ``isolate`` (the default) the master runs in a
    child process with a private ``TMPDIR``; otherwise in this process.
    """
    if master not in MASTERS:
        raise SainsInputError("master", master, "allowed values are " + ", ".join(MASTERS))
    ssp_path, dt, n, pset = _resolve_run(ssp_path, step_size_s, n_steps, parameter_set)
    variables = tuple((str(c), str(v)) for c, v in variables)
    if not isolate:
        return _run_here(master, ssp_path, dt, n, pset, variables)
    _parameter_set(ssp_path, pset)  # a bad package or set name is the caller's error, before any child runs

    tmp = Path(tempfile.mkdtemp(prefix=f"sains_{master}_"))
    try:
        result = tmp / "result.npz"
        cmd = [sys.executable, "-m", "orchestrator.third_party_cli", master, str(ssp_path), "--n-steps", str(n),
               "--step-size-s", repr(dt), "--result", str(result),
               "--variables", ",".join(f"{c}.{v}" for c, v in variables)]
        if pset is not None:
            cmd += ["--parameter-set", pset]
        env = dict(os.environ, TMPDIR=str(tmp))
        env["PYTHONPATH"] = os.pathsep.join([str(_REPO)] + [p for p in [os.environ.get("PYTHONPATH")] if p])
        try:
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s, cwd=tmp)
        except subprocess.TimeoutExpired:
            raise ThirdPartyError(f"{master} did not finish {n} steps within {timeout_s:g} s") from None
        if proc.returncode != 0 or not result.is_file():
            tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-12:])
            raise ThirdPartyError(f"{master} run failed (exit status {proc.returncode}):\n{tail}")
        with np.load(result, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            values = {k[2:]: z[k].copy() for k in z.files if k.startswith("v:")}
            t = z["time_s"].copy()
        return MasterRun(master, ssp_path, meta["parameter_set"], dt, n, t, values, meta["parameters_checked"],
                         meta["wall_s"])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run_libcosim(ssp_path: Path, **kw) -> MasterRun:
    """:func:`run_master` in libcosim."""
    return run_master("libcosim", ssp_path, **kw)


def run_ecos(ssp_path: Path, **kw) -> MasterRun:
    """:func:`run_master` in ecos (the parameter set from experiment.json unless given)."""
    return run_master("ecos", ssp_path, **kw)


def native_host_env(base: dict | None = None) -> dict[str, str]:
    """Environment for a native (non-Python) host of the sains FMUs.

    pythonfmu's library does not link libpython; it expects the host process to
    provide the interpreter.  A native host needs libpython preloaded, and the
    embedded interpreter needs to find its standard library and this
    environment's packages (numpy, scipy, sains)::

        env = native_host_env()
        subprocess.run(["ecos", "simulate", "--path", "out/mars_mimu.ssp", "--stepSize", "0.1",
                        "--stopTime", "30", "--parameterSet", "mars_mimu", "--noParallel"], env=env)

    Measured with ecos 0.7.2's ``ecos`` program: without this environment every FMU fails to
    load and the program segfaults; with it the package runs, but only ``--noParallel`` is
    reliable (in its default parallel mode it crashed with SIGSEGV in 2 of 4 runs), and its CSV
    writer keeps 6 decimals.  The Python bindings (:func:`run_ecos`) have none of these issues.
    """
    env = dict(os.environ if base is None else base)
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    lib = sysconfig.get_config_var("LDLIBRARY") or ""
    libpython = Path(libdir) / lib
    if not (lib.endswith(".so") or ".so." in lib) or not libpython.exists():
        raise ThirdPartyError(f"this Python ({sys.executable}) has no shared libpython ({libpython}); "
                              "a native FMU host cannot embed it")
    env["LD_PRELOAD"] = " ".join([str(libpython)] + [p for p in [env.get("LD_PRELOAD")] if p])
    env["PYTHONHOME"] = sys.base_prefix
    paths = [str(_REPO)] + [p for p in sys.path if p.endswith("site-packages")]
    env["PYTHONPATH"] = os.pathsep.join(paths + [p for p in [env.get("PYTHONPATH")] if p])
    return env
