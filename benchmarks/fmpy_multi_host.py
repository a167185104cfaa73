"""A Python host of several sains FMUs at once (fmpy's FMU2Slave), as a third-party user would write it.

    python benchmarks/fmpy_multi_host.py FMU [FMU ...] [--steps N] [--simulate]
    python benchmarks/fmpy_multi_host.py --ssp SYSTEM.ssp [--steps N]

Imports only fmpy (not sains, not scipy): the FMUs import numpy/scipy themselves.  Instantiates every FMU,
sets up, initialises, steps them all N times (0.1 s), terminates and frees them, then exits; prints one
line per FMU.  With ``--simulate``: ``fmpy.simulate_fmu`` on each FMU in turn instead (each unzipped
into, and deleted from, its own temporary directory).  With ``--ssp`` (a package written by
``orchestrate export``, or its unzipped folder): the whole connected system, its parameter set applied
before initialisation, every connection copied after each step (Jacobi), all components at 0.1 s.  Used by benchmarks/native_host_soak.py and tests/test_native_host.py (exit status over
repeated runs).
"""

import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


def run_ssp(ssp: str, steps: int, tmp: str) -> int:
    """The connected system of an SSP, stepped with fmpy only (no sains in this process)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    root_dir = Path(ssp)
    if zipfile.is_zipfile(ssp):
        root_dir = Path(tmp) / "ssp"
        with zipfile.ZipFile(ssp) as z:
            z.extractall(root_dir)
    ssd = ET.parse(root_dir / "SystemStructure.ssd").getroot()
    comps = {}
    for k, c in enumerate(ssd.iter(f"{{{NS['ssd']}}}Component")):
        path = str(root_dir / c.get("source"))
        md = read_model_description(path)
        vars_ = {v.name: v for v in md.modelVariables}
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, f"{tmp}/c{k}"),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=c.get("name"))
        s.instantiate()
        for par in c.iter(f"{{{NS['ssv']}}}Parameter"):
            typed = next(iter(par))
            kind, raw = typed.tag.split("}")[1], typed.get("value")
            vr = [vars_[par.get("name")].valueReference]
            if kind == "Real":
                s.setReal(vr, [float(raw)])
            elif kind == "Integer":
                s.setInteger(vr, [int(raw)])
            elif kind == "Boolean":
                s.setBoolean(vr, [raw in ("true", "1")])
            else:
                s.setString(vr, [raw])
        comps[c.get("name")] = (s, vars_)
    links = []
    for con in ssd.iter(f"{{{NS['ssd']}}}Connection"):
        a, b = comps[con.get("startElement")], comps[con.get("endElement")]
        va, vb = a[1][con.get("startConnector")], b[1][con.get("endConnector")]
        links.append((a[0], va.valueReference, b[0], vb.valueReference, va.type))
    for s, _ in comps.values():
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
    get = {"Real": "getReal", "Integer": "getInteger", "Boolean": "getBoolean"}
    put = {"Real": "setReal", "Integer": "setInteger", "Boolean": "setBoolean"}
    t = 0.0
    for n in range(steps):
        values = [getattr(a, get[typ])([va])[0] for a, va, _, _, typ in links]
        for (_, _, b, vb, typ), v in zip(links, values):
            getattr(b, put[typ])([vb], [v])
        for s, _ in comps.values():
            s.doStep(t, 0.1)
        t = (n + 1) * 0.1
    for name, (s, vars_) in comps.items():
        reals = [v.valueReference for v in vars_.values() if v.type == "Real" and v.causality == "output"][:3]
        print(name, s.getReal(reals))
        s.terminate()
        s.freeInstance()
    return 0


def main(argv: list[str]) -> int:
    import argparse
    import os

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("fmus", nargs="*", metavar="FMU", help="FMU files, all instantiated at once")
    ap.add_argument("--steps", type=int, default=100, help="communication steps of 0.1 s (default 100)")
    ap.add_argument("--simulate", action="store_true", help="fmpy.simulate_fmu on each FMU in turn instead")
    ap.add_argument("--ssp", metavar="SYSTEM.ssp", help="step the connected system of an SSP package or folder")
    a = ap.parse_args(argv)
    if a.steps < 0:
        ap.error(f"--steps {a.steps}: must be 0 or more")
    if a.ssp is not None:
        if not os.path.exists(a.ssp):
            ap.error(f"--ssp {a.ssp}: no such file or directory")
        with tempfile.TemporaryDirectory(prefix="fmpy_ssp_") as tmp:
            return run_ssp(a.ssp, a.steps, tmp)
    if not a.fmus:
        ap.error("give FMU files, or --ssp SYSTEM.ssp")
    for path in a.fmus:
        if not zipfile.is_zipfile(path):
            ap.error(f"FMU {path}: not an FMU file (no such file, or not a zip archive)")
    steps, argv = a.steps, a.fmus
    if a.simulate:
        from fmpy import simulate_fmu

        for path in argv:
            res = simulate_fmu(path, start_time=0.0, stop_time=steps * 0.1, step_size=0.1, output_interval=0.1)
            print(path, len(res), res[-1])
        return 0
    with tempfile.TemporaryDirectory(prefix="fmpy_multi_") as tmp:
        slaves = open_slaves(argv, tmp)
        t = 0.0
        for _ in range(steps):
            for _, s, _, _ in slaves:
                s.doStep(t, 0.1)
            t += 0.1
        for path, s, md, _ in slaves:
            print(path, s.getReal([v.valueReference for v in md.modelVariables if v.type == "Real"][:3]))
            s.terminate()
            s.freeInstance()
    return 0


def open_slaves(paths, tmp: str) -> list:
    """Every FMU of ``paths`` unzipped into ``tmp/<i>``, instantiated (instance ``c<i>``), set up at
    t = 0 and initialised: ``[(path, FMU2Slave, model description, unzip directory), ...]``."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves = []
    for i, path in enumerate(paths):
        md = read_model_description(path)
        d = extract(path, f"{tmp}/{i}")
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"c{i}")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves.append((path, s, md, d))
    return slaves


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
