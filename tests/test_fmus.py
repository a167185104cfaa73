"""Every FMU (the six blocks and the swap variants) against the FMI checkers and the FMI error contract.

* ``fmpy validate`` prints "No problems found"; ``fmutool -input X.fmu -check``
  (fmu-manipulation-toolbox) logs no ERROR line and reports no semantic error.
* The model description has what the checkers do not all catch: unit
  definitions, a description on every variable, InitialUnknowns for every
  output, fixed/tunable parameters, discrete Integer/Boolean outputs, and the
  FMU-state capabilities.
* A bad parameter set through FMI gives fmi2Error (3) at initialisation with a
  logged message naming the variable; the host survives, frees the instance and
  instantiates a new one.
"""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from fmus.build import FMU_SCRIPTS, STANDARD, build_fmu

REPO = Path(__file__).resolve().parents[1]
BUILD_DIR = REPO / "build" / "fmus"
BIN = Path(sys.executable).parent
SWAPS = ("replay_imu", "replay_star_sensor", "replay_altimeter", "replay_odometer", "perfect_imu")


@pytest.fixture(scope="session")
def fmus() -> dict[str, Path]:
    """Every FMU of fmus/build.py, built once into build/fmus."""
    return {name: build_fmu(name, BUILD_DIR).resolve() for name in FMU_SCRIPTS}


def test_every_standard_fmu_and_swap_variant_is_built(fmus):
    assert set(STANDARD) | set(SWAPS) <= set(fmus)
    assert "replay_sensors" not in FMU_SCRIPTS


def _checkers(path: Path) -> tuple[subprocess.CompletedProcess, subprocess.CompletedProcess]:
    v = subprocess.run([str(BIN / "fmpy"), "validate", str(path)], capture_output=True, text=True, timeout=120)
    c = subprocess.run([str(BIN / "fmutool"), "-input", str(path), "-check"], capture_output=True, text=True,
                       timeout=120)
    return v, c


def test_fmpy_validate_and_fmutool_check_find_no_problems(fmus):
    names = [*STANDARD, *SWAPS]
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = dict(zip(names, pool.map(lambda n: _checkers(fmus[n]), names)))
    for name, (v, c) in results.items():
        assert v.returncode == 0 and "No problems found" in v.stdout, (name, v.stdout, v.stderr)
        log = (c.stdout + c.stderr).splitlines()
        errors = [line for line in log if line.startswith(("ERROR", "CRITICAL")) or "| ERROR" in line]
        assert c.returncode == 0 and not errors, (name, errors)
        assert any("No semantic error against the FMI-2 standard" in line for line in log), (name, log)
        assert any("seems to be compliant with FMI-2.0" in line for line in log), (name, log)


def _model_description(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("name", [*STANDARD, *SWAPS])
def test_model_description_is_complete(fmus, name):
    root = _model_description(fmus[name])
    cs = root.find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate") == "true" and cs.get("canSerializeFMUstate") == "true"
    units = {u.get("name") for u in root.findall("UnitDefinitions/Unit")}
    assert units, "no UnitDefinitions"
    svs = root.findall("ModelVariables/ScalarVariable")
    outputs = []
    for k, sv in enumerate(svs, start=1):
        name_ = sv.get("name")
        typ = next(iter(sv))
        assert sv.get("description"), f"{name_} has no description"
        if typ.tag == "Real" and typ.get("unit"):
            assert typ.get("unit") in units, name_
        if sv.get("causality") == "parameter":
            assert sv.get("variability") in ("fixed", "tunable"), name_
        if sv.get("causality") == "output":
            outputs.append(k)
            if typ.tag in ("Integer", "Boolean", "String"):
                assert sv.get("variability") == "discrete", name_
    reals = [sv for sv in svs if next(iter(sv)).tag == "Real"]
    assert all(next(iter(sv)).get("unit") for sv in reals), "a Real variable without a unit"
    listed = [int(u.get("index")) for u in root.findall("ModelStructure/Outputs/Unknown")]
    initial = [int(u.get("index")) for u in root.findall("ModelStructure/InitialUnknowns/Unknown")]
    assert listed == outputs and initial == outputs


# -- the FMI error contract, through fmpy's FMU2Slave directly ---------------------------------

class _Instance:
    """One FMU2Slave instance with a logger that keeps (status, message)."""

    def __init__(self, path: Path, unzip_dir: Path, instance_name: str):
        from fmpy import read_model_description
        from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def logger(env, instance, status, category, message):
            self.messages.append((int(status), message.decode() if message else ""))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unzip_dir),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.fmu.instantiate(loggingOn=True, callbacks=cb)

    def initialised(self):
        """The FMU, through setupExperiment and initialisation mode (start time 0)."""
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self.fmu

    def status(self, call, *args) -> int:
        """The FMI status of a call (fmpy raises on a status worse than fmi2Warning)."""
        from fmpy.fmi1 import FMICallException

        try:
            call(*args)
            return 0
        except FMICallException as exc:
            return int(exc.status)

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s >= 3]


@pytest.fixture(scope="module")
def altimeter_dir(fmus, tmp_path_factory):
    from fmpy import extract
    return Path(extract(str(fmus["altimeter"]), str(tmp_path_factory.mktemp("alt_unzipped"))))


def test_bad_parameter_gives_fmi2error_naming_the_variable_and_the_host_survives(fmus, altimeter_dir):
    a = _Instance(fmus["altimeter"], altimeter_dir, "altimeter_bad")
    f = a.fmu
    f.setReal([a.vr["sigma_m"]], [-1.0])
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    assert a.status(f.exitInitializationMode) == 3  # fmi2Error, not fmi2Fatal
    errs = a.errors()
    assert errs and errs[0] == "altimeter_bad: initialisation: altimeter_bad.sigma_m=-1.0: allowed range is [0, 10000]"
    assert "\n" not in errs[0]
    # the failed instance refuses to step, and the host can still terminate and free it
    assert a.status(f.doStep, 0.0, 1.0) == 3
    f.terminate()
    f.freeInstance()
    # a new instance of the same FMU in the same process works
    b = _Instance(fmus["altimeter"], altimeter_dir, "altimeter_good")
    g = b.fmu
    g.setReal([b.vr["sigma_m"]], [2.0])
    g.setupExperiment(startTime=0.0)
    g.enterInitializationMode()
    g.exitInitializationMode()
    g.setReal([b.vr["h_true_m"]], [100.0])
    g.doStep(0.0, 1.0)
    assert g.getInteger([b.vr["h_count"]]) == [1] and g.getBoolean([b.vr["h_valid"]]) == [True]
    assert not b.errors()
    g.terminate()
    g.freeInstance()


def test_fixed_parameter_set_after_initialisation_is_an_error_naming_it(fmus, altimeter_dir):
    a = _Instance(fmus["altimeter"], altimeter_dir, "altimeter_fixed")
    f = a.initialised()
    assert a.status(f.setReal, [a.vr["rate_hz"]], [5.0]) == 3
    assert "altimeter_fixed.rate_hz" in a.errors()[0] and "fixed parameter" in a.errors()[0]
    f.freeInstance()


def test_unreadable_fmu_state_is_an_error_not_a_crash(fmus, altimeter_dir):
    import ctypes

    a = _Instance(fmus["altimeter"], altimeter_dir, "altimeter_state")
    f = a.initialised()
    junk = (ctypes.c_char * 8).from_buffer_copy(b"notstate")
    state = ctypes.c_void_p()
    assert a.status(f.fmi2DeSerializeFMUstate, f.component, junk, 8, ctypes.byref(state)) == 0
    assert a.status(f.fmi2SetFMUstate, f.component, state) == 3
    assert "is not a serialized sains FMU state" in a.errors()[0]
    f.fmi2FreeFMUstate(f.component, ctypes.byref(state))
    f.terminate()
    f.freeInstance()


@pytest.mark.parametrize("case", ["missing", "directory", "binary", "no_column"])
def test_replay_fmu_with_a_bad_log_fails_initialisation_with_one_line(fmus, tmp_path, case):
    from fmpy import extract

    log = tmp_path / "sensor_log.csv"
    expect = {"missing": "does not exist", "directory": "cannot be read", "binary": "cannot be read as CSV",
              "no_column": "lacks column 'imu.dtheta_c_rad[1]'"}[case]
    if case == "directory":
        log.mkdir()
    elif case == "binary":
        log.write_bytes(b"\xff\xfe\x00garbage\x00\xff")
    elif case == "no_column":
        log.write_text("time_s,imu.dv_c_mps[1],imu.dv_c_mps[2],imu.dv_c_mps[3]\n0.0,0.0,0.0,0.0\n")
    a = _Instance(fmus["replay_imu"], Path(extract(str(fmus["replay_imu"]), str(tmp_path / "unzipped"))), "imu")
    f = a.fmu
    f.setString([a.vr["log_file"]], [str(log)])
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    assert a.status(f.exitInitializationMode) == 3
    first = a.errors()[0]
    assert first.startswith(f"imu: initialisation: imu.log_file='{log}': ") and expect in first, first
    assert "\n" not in first
    f.terminate()
    f.freeInstance()


# -- what each FMU declares about itself ------------------------------------------------------

@pytest.mark.parametrize("name", [*STANDARD, *SWAPS])
def test_requirements_documentation_and_build_record(fmus, name):
    import importlib.metadata as md
    import json

    with zipfile.ZipFile(fmus[name]) as z:
        names = set(z.namelist())
        reqs = z.read("resources/requirements.txt").decode().split()
        doc = z.read("documentation/index.html").decode()
        record = dict(line.split("=", 1) for line in z.read("resources/sains_fmu.txt").decode().splitlines())
        build = json.loads(z.read("resources/sains_build.json"))
        slave = z.read("resources/slavemodule.txt").decode().strip()
    # exact pins of what is installed here, for `pythonfmu deploy` / `pip install -r`
    pins = dict(r.split("==") for r in reqs)
    assert {"numpy", "scipy"} <= set(pins), reqs
    for dist, version in pins.items():
        assert md.version(dist) == version, dist
    assert "pythonfmu" not in pins  # the FMU carries its own copy
    # the code is carried under the build's tag
    tag = build["tag"]
    assert record["tag"] == tag and len(tag) == 12 and slave.endswith("_" + tag)
    assert f"resources/sains_{tag}/__init__.py" in names and f"resources/sains_fmi_{tag}.py" in names
    assert not any(n.startswith("resources/sains/") for n in names)
    assert Path(record["python"]).name.startswith("python")
    # the documentation lists every variable, the runtime needs and the lookup order
    root = _model_description(fmus[name])
    for sv in root.findall("ModelVariables/ScalarVariable"):
        assert f"<td>{sv.get('name')}</td>" in doc, sv.get("name")
    for r in reqs:
        assert r in doc
    assert "SAINS_FMU_PYTHON" in doc and "python3 on PATH" in doc and root.get("guid") in doc


def test_a_sub_count_beyond_the_arrays_is_fmi2error_naming_it(fmus, tmp_path):
    """A source that claims more sub-intervals than the sub-step arrays hold (a foreign vehicle FMU sending
    sub_count 12) would have lost two of them: the IMU FMU refuses the step with fmi2Error and says why."""
    from fmpy import extract

    from sains.blocks.common import SUB_MAX

    a = _Instance(fmus["imu"], Path(extract(str(fmus["imu"]), str(tmp_path / "imu"))), "imu_sub")
    f = a.initialised()
    f.setInteger([a.vr["sub_count"]], [SUB_MAX + 2])
    assert a.status(f.doStep, 0.0, 1.0) == 3
    assert a.errors()[0].startswith(f"imu_sub: doStep at t=0 s: imu_sub input sub_count={SUB_MAX + 2}: "
                                    f"allowed range is 0 to {SUB_MAX}")
    f.terminate()
    f.freeInstance()


def _python_path(a: "_Instance"):
    """pythonfmu's own fmi2Get/Set entry points and its component under the shim (the first field of the
    shim's instance): the Python path, which the shim's direct access must reproduce bit for bit."""
    import ctypes

    ident = a.md.coSimulation.modelIdentifier
    inner = ctypes.CDLL(str(Path(a.fmu.unzipDirectory) / "binaries" / "linux64" / f"{ident}_pythonfmu.so"))
    py = ctypes.cast(a.fmu.component, ctypes.POINTER(ctypes.c_void_p))[0]
    fns = {}
    for name, ctype in (("Real", ctypes.c_double), ("Integer", ctypes.c_int), ("Boolean", ctypes.c_int)):
        for op in ("Get", "Set"):
            fn = getattr(inner, f"fmi2{op}{name}")
            fn.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t, ctypes.POINTER(ctype)]
            fn.restype = ctypes.c_int
            fns[op, name] = (fn, ctype)

    def call(op: str, kind: str, vrs: list[int], values=None) -> list:
        fn, ctype = fns[op, kind]
        v = (ctype * len(vrs))(*(values or []))
        assert fn(py, (ctypes.c_uint * len(vrs))(*vrs), len(vrs), v) == 0
        return list(v)
    return call


def _direct(a: "_Instance") -> int:
    import ctypes

    fn = a.fmu.dll.sains_shim_direct
    fn.argtypes, fn.restype = [ctypes.c_void_p], ctypes.c_int
    return fn(a.fmu.component)


@pytest.mark.parametrize("name", ["altimeter", "imu", "ekf"])
def test_the_shim_serves_values_from_the_block_stores_as_the_python_path_does(fmus, tmp_path, name):
    """fmi2Get/Set of Reals, Integers and Booleans are served by the shim from the block's stores: every
    value equals pythonfmu's path bit for bit, in both directions, including a NaN, a negative Integer and a
    Boolean set as 2; parameters and bad references still take the Python path with its checks; after
    fmi2Reset the new slave's stores are attached (a stale address would read freed memory)."""
    import struct

    from fmpy import extract

    a = _Instance(fmus[name], Path(extract(str(fmus[name]), str(tmp_path / name))), f"{name}_direct")
    assert _direct(a) == 1
    py = _python_path(a)
    f = a.initialised()
    by_kind: dict[str, list] = {"Real": [], "Integer": [], "Boolean": []}
    for v in a.md.modelVariables:
        if v.type in by_kind:
            by_kind[v.type].append(v)
    get = {"Real": f.getReal, "Integer": f.getInteger, "Boolean": f.getBoolean}
    sets = {"Real": f.setReal, "Integer": f.setInteger, "Boolean": f.setBoolean}
    bits = (lambda xs: [struct.pack("<d", x) for x in xs])

    def same(kind: str) -> None:
        vrs = [v.valueReference for v in by_kind[kind]]
        direct = get[kind](vrs)
        python = py("Get", kind, vrs)
        if kind == "Real":
            assert bits(direct) == bits(python)
        else:
            assert [int(x) for x in direct] == [int(x) for x in python]

    for kind in by_kind:
        same(kind)
    inputs = {k: [v for v in vs if v.causality == "input"] for k, vs in by_kind.items()}
    trial = {"Real": [float("nan"), -0.0, 1.0e300, 5e-324], "Integer": [-7, 3, 0, 2**31 - 1],
             "Boolean": [2, 0, 1, 1]}
    def state() -> bytes:  # the whole block state: what a set stored, not only what a get shows of it
        s = f.getFMUstate()
        try:
            return bytes(f.serializeFMUstate(s))
        finally:
            f.freeFMUstate(s)

    for kind, vs in inputs.items():
        if not vs:
            continue
        vrs = [v.valueReference for v in vs]
        vals = (trial[kind] * len(vrs))[:len(vrs)]
        py("Set", kind, vrs, vals)
        stored = state()
        sets[kind](vrs, [0] * len(vrs))
        sets[kind](vrs, vals)  # direct
        assert state() == stored
        back = py("Get", kind, vrs)
        if kind == "Real":
            assert bits(back) == bits(vals)
        else:
            assert back == [(1 if x else 0) if kind == "Boolean" else x for x in vals]
        py("Set", kind, vrs, list(reversed(vals)))  # the Python path, read back directly
        if kind == "Real":
            assert bits(get[kind](vrs)) == bits(list(reversed(vals)))
        else:
            assert [int(x) for x in get[kind](vrs)] == [(1 if x else 0) if kind == "Boolean" else x
                                                       for x in reversed(vals)]
    # a parameter still goes through Python: a fixed one set now is refused with its message
    fixed = [v for v in by_kind["Real"] if v.causality == "parameter" and v.variability == "fixed"]
    if fixed:
        assert a.status(f.setReal, [fixed[0].valueReference], [1.0]) == 3
        assert f"{name}_direct.{fixed[0].name}" in a.errors()[0]
    # a reference of another type is refused by the Python path, not read from the wrong store
    if by_kind["Integer"]:
        n0 = len(a.messages)
        assert a.status(f.getReal, [by_kind["Integer"][0].valueReference]) == 3
        assert any("are not r-type variables" in m for _, m in a.messages[n0:])
    # fmi2Reset: pythonfmu makes a new slave, which attaches its own stores; the start values come back
    f.reset()
    assert _direct(a) == 1
    for kind in by_kind:
        same(kind)
    starts = [(v.valueReference, float(v.start)) for v in by_kind["Real"] if v.start is not None
              and v.causality != "parameter"]
    assert bits(f.getReal([r for r, _ in starts])) == bits([s for _, s in starts])
    f.terminate()
    f.freeInstance()


@pytest.mark.parametrize("name", ["imu", "star_sensor", "ekf"])
def test_the_shim_makes_the_steps_as_pythonfmu_does(fmus, tmp_path, name):
    """fmi2DoStep is made by the shim's direct call of the slave ("Direct steps" in fmus/shim): from one
    FMU state, ten steps that way and ten through pythonfmu's own doStep end in the same serialized state,
    byte for byte; fmi2LastSuccessfulTime is the end of the last step either way; a step that fails is
    fmi2Error with the block's message first, as is the next one, and the instance still terminates and
    is freed."""
    import ctypes

    from fmpy import extract

    a = _Instance(fmus[name], Path(extract(str(fmus[name]), str(tmp_path / name))), f"{name}_step")
    f = a.initialised()
    fn = a.fmu.dll.sains_shim_direct_step
    fn.argtypes, fn.restype = [ctypes.c_void_p], ctypes.c_int
    assert fn(a.fmu.component) == 1
    ident = a.md.coSimulation.modelIdentifier
    inner = ctypes.CDLL(str(Path(a.fmu.unzipDirectory) / "binaries" / "linux64" / f"{ident}_pythonfmu.so"))
    py = ctypes.cast(a.fmu.component, ctypes.POINTER(ctypes.c_void_p))[0]
    py_step = inner.fmi2DoStep
    py_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    py_step.restype = ctypes.c_int
    status = a.fmu.dll.fmi2GetRealStatus
    status.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_double)]
    status.restype = ctypes.c_int

    def last_ok() -> float:
        v = ctypes.c_double(-1.0)
        assert status(a.fmu.component, 2, ctypes.byref(v)) == 0  # 2: fmi2LastSuccessfulTime
        return v.value

    def serialized() -> bytes:
        s = f.getFMUstate()
        try:
            return bytes(f.serializeFMUstate(s))
        finally:
            f.freeFMUstate(s)

    start = f.getFMUstate()
    for k in range(10):
        f.doStep(k * 1.0, 1.0)
    assert last_ok() == 10.0
    direct = serialized()
    f.setFMUstate(start)
    for k in range(10):
        assert py_step(py, k * 1.0, 1.0, 1) == 0
    assert last_ok() == 10.0  # through the shim's fmi2GetRealStatus, from pythonfmu's own record now
    assert serialized() == direct
    f.setFMUstate(start)
    f.freeFMUstate(start)
    f.doStep(0.0, 1.0)
    assert last_ok() == 1.0
    # a step that fails: a negative step size is refused by the block, with its message first
    n0 = len(a.messages)
    assert a.status(f.doStep, 1.0, -1.0) == 3
    first = [m for s, m in a.messages[n0:] if s >= 3]
    assert first and first[0].startswith(f"{name}_step: doStep at t=1 s: ")
    assert last_ok() == 1.0  # a failed step leaves the last successful time where it was
    n1 = len(a.messages)
    assert a.status(f.doStep, 1.0, 1.0) == 3  # the instance holds its failure, and names it again
    assert any(first[0] in m for s, m in a.messages[n1:] if s >= 3)
    # fmi2Reset: pythonfmu makes a new slave, which hands the shim its own step function (the old one's
    # slave is gone); it steps again from the start
    f.reset()
    assert fn(a.fmu.component) == 1
    a.initialised()
    f.doStep(0.0, 1.0)
    assert last_ok() == 1.0
    f.terminate()
    f.freeInstance()
