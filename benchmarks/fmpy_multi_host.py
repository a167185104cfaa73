"""A Python host of several sains FMUs at once (fmpy's FMU2Slave), as a third-party user would write it.

    python benchmarks/fmpy_multi_host.py FMU [FMU ...] [--steps N] [--simulate]

Imports only fmpy (not sains, not scipy): the FMUs import numpy/scipy themselves.  Instantiates every FMU,
sets up, initialises, steps them all N times (0.1 s), terminates and frees them, then exits; prints one
line per FMU.  With ``--simulate``: ``fmpy.simulate_fmu`` on each FMU in turn instead (each unzipped
into, and deleted from, its own temporary directory).  Used by benchmarks/native_host_soak.py and tests/test_native_host.py (exit status over
repeated runs).
"""

import sys
import tempfile


def main(argv: list[str]) -> int:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    steps = 100
    if "--steps" in argv:
        k = argv.index("--steps")
        steps = int(argv[k + 1])
        argv = argv[:k] + argv[k + 2:]
    if "--simulate" in argv:
        from fmpy import simulate_fmu

        for path in [a for a in argv if a != "--simulate"]:
            res = simulate_fmu(path, start_time=0.0, stop_time=steps * 0.1, step_size=0.1, output_interval=0.1)
            print(path, len(res), res[-1])
        return 0
    with tempfile.TemporaryDirectory(prefix="fmpy_multi_") as tmp:
        slaves = []
        for i, path in enumerate(argv):
            md = read_model_description(path)
            d = extract(path, f"{tmp}/{i}")
            s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=f"c{i}")
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            reals = [v.valueReference for v in md.modelVariables if v.type == "Real"][:3]
            slaves.append((path, s, reals))
        t = 0.0
        for _ in range(steps):
            for _, s, _ in slaves:
                s.doStep(t, 0.1)
            t += 0.1
        for path, s, reals in slaves:
            print(path, s.getReal(reals))
            s.terminate()
            s.freeInstance()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
