"""A user's host script for an exported SSP, run by ``benchmarks/bare_env.py`` in a venv WITHOUT sains.

    python bare_env_host.py {libcosim,ecos} PACKAGE.ssp N_STEPS STEP_S PARAMETER_SET SPEC.json OUT.npz

It imports only numpy and the master's package (libcosimpy or ecospy), never sains or the orchestrator:
the FMUs run in this interpreter on the code they carry and the packages of their requirements.txt.
SPEC.json: {"variables": [[component, variable], ...], "parameters": {component: {name: type}}}.
OUT.npz: time_s, "v:component.variable" per step (after steps 1..N) and the parameters read back
("meta", JSON), which the caller compares with the package's values.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np


def _libcosim(ssp, n, dt, variables, params):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    step_ns = int(round(dt * 1e9))
    ex = CosimExecution.from_ssp_file(ssp, step_size=step_ns)
    index = {i.name.decode(): i.index for i in ex.slave_infos()}
    ref = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in index.items()}
    series, last = CosimObserver.create_time_series(), CosimObserver.create_last_value()
    ex.add_observer(series)
    ex.add_observer(last)
    for c, v in variables:
        series.start_time_series(index[c], ref[c][v], CosimVariableType.REAL)
    if not ex.step(n) or ex.status().current_time != n * step_ns:
        from libcosimpy._internal import get_last_error_message
        raise SystemExit(f"libcosim failed: {get_last_error_message()}")
    get = {"Real": last.last_real_values, "Integer": last.last_integer_values,
           "Boolean": last.last_boolean_values, "String": last.last_string_values}
    read_back = {}
    for c, named in params.items():
        read_back[c] = {}
        for typ in get:
            names = [k for k, t in named.items() if t == typ]
            if names:
                vals = get[typ](index[c], [ref[c][k] for k in names])
                read_back[c].update(zip(names, [x.decode() if typ == "String" else x for x in vals]))
    out, t_ns = {}, None
    for c, v in variables:
        times, steps, vals = series.time_series_real_samples(index[c], ref[c][v], from_step=1, sample_count=n)
        if list(steps) != list(range(1, n + 1)):
            raise SystemExit(f"libcosim returned steps {list(steps)[:3]}... for {c}.{v}")
        t_ns = np.array(times, dtype=np.int64)
        out[f"{c}.{v}"] = np.array(vals, dtype=np.float64)
    return t_ns * 1e-9, out, read_back


def _ecos(ssp, n, dt, variables, params, parameter_set):
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("warn")
    sim = EcosSimulation(step_size=dt, ssp_path=ssp)
    try:
        if not sim.init(parameter_set=parameter_set):
            raise SystemExit(f"ecos failed to initialise: {EcosLib.get_last_error()}")
        get = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool, "String": sim.get_string}
        read_back = {c: {k: get[t](f"{c}::{k}") for k, t in named.items()} for c, named in params.items()}
        ids = [f"{c}::{v}" for c, v in variables]
        t, vals = np.zeros(n), np.zeros((n, len(ids)))
        for k in range(n):
            t[k] = sim.step(1)
            vals[k] = [sim.get_real(i) for i in ids]
        sim.terminate()
    finally:
        sim.free()
    return t, {f"{c}.{v}": vals[:, j].copy() for j, (c, v) in enumerate(variables)}, read_back


def main(argv: list[str]) -> int:
    master, ssp, n, dt, pset, spec, out = argv
    if importlib.util.find_spec("sains") is not None:
        raise SystemExit(f"sains is importable here ({importlib.util.find_spec('sains').origin}): not a bare env")
    spec = json.loads(Path(spec).read_text())
    variables = [tuple(x) for x in spec["variables"]]
    if master == "libcosim":
        t, values, read_back = _libcosim(ssp, int(n), float(dt), variables, spec["parameters"])
    else:
        t, values, read_back = _ecos(ssp, int(n), float(dt), variables, spec["parameters"], pset)
    files = sorted({str(getattr(m, "__file__", None) or "") for m in list(sys.modules.values())} - {""})
    meta = {"read_back": read_back, "prefix": sys.prefix, "module_files": files,
            "modules_sains": sorted(m for m in sys.modules if m.startswith("sains"))}
    np.savez(out, time_s=t, meta=np.array(json.dumps(meta)), **{f"v:{k}": v for k, v in values.items()})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
