"""Export a scenario as an SSP 1.0 package for third-party co-simulation masters.

:func:`export_ssp` writes two files into ``out_dir``:

* ``<scenario>.ssp``: a zip with ``SystemStructure.ssd`` (the SAINS system of
  :func:`orchestrator.ssp.standard_system`: components with
  ``source="resources/<name>.fmu"``, typed connectors with units, the scalar
  connections, and the scenario's parameter values as one inline
  ``ssv:ParameterSet`` per component, named after the scenario), ``ssd:Units``,
  ``ssd:DefaultExperiment``; ``resources/<scenario>.ssv``, the same values in one
  parameter-set file (names ``component.variable``) bound to the system, for tools
  that read only files (fmpy's ``read_ssd`` loads it; fmpy 0.3's ``simulate_ssp``
  cannot apply it: it sets no String variable and takes every Boolean literal as
  true); and ``resources/<name>.fmu``, the six FMUs
  (built by :func:`fmus.build.build_fmu` when out of date, or the scenario's
  swapped FMUs), each with the scenario's DefaultExperiment (start 0, stop the
  duration, step the base step times the component's step multiple);
* ``experiment.json``: ``step_size_s``, ``stop_time_s``, ``n_steps``, ``seed``,
  the parameter-set name, the scenario name and its coupling.

The package is what ``orchestrate`` itself runs, so libcosim (OSP) and ecos
(Vico) reproduce our Jacobi run exactly (see :mod:`orchestrator.third_party`).
Both take the step size from the caller, not from the file; ecos applies the
parameter set only when its name (``experiment.json`` ``parameter_set``) is
passed to ``init()``.

Nothing is overwritten: ``out_dir`` may exist and hold other files, but an
existing ``<scenario>.ssp`` or ``experiment.json`` is refused
(:class:`~sains.errors.SainsInputError` naming ``out``).  Both files are written
under temporary names and renamed into place, so a failed export leaves nothing
behind.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import zipfile
from pathlib import Path

from sains.errors import SainsInputError

from .results import make_writable_dir
from .scenario import COMPONENTS, Scenario, step_multiples
from .ssp import write_ssd, write_ssv

__all__ = ["export_ssp", "EXPERIMENT_FILE", "SSD_NAME"]

EXPERIMENT_FILE = "experiment.json"
SSD_NAME = "SystemStructure.ssd"


def _refuse_existing(out_dir: Path, ssp_name: str) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise SainsInputError("out", str(out_dir), "is not a directory")
    for name in (ssp_name, EXPERIMENT_FILE):
        if (out_dir / name).exists():
            raise SainsInputError("out", str(out_dir), f"already holds {name}; choose a new directory "
                                  "(an export is never overwritten)")


def _make_dir(out_dir: Path) -> None:
    make_writable_dir(out_dir)


def _publish(tmp: Path, final: Path) -> None:
    """Move a finished file into place, refusing to replace one that appeared meanwhile."""
    refused = SainsInputError("out", str(final.parent), f"already holds {final.name}; choose a new directory "
                              "(an export is never overwritten)")
    try:
        os.link(tmp, final)  # atomic, and fails if final exists
    except FileExistsError:
        raise refused from None
    except OSError:  # a file system without hard links
        if final.exists():
            raise refused from None
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)


def export_ssp(scn: Scenario, out_dir: Path) -> tuple[Path, Path]:
    """Write ``out_dir/<scenario>.ssp`` and ``out_dir/experiment.json``; returns their paths."""
    from fmus.build import with_default_experiment

    from .run import build_system, fmu_sources

    s = scn["scenario"]
    dt = float(s["step_size_s"])
    n_steps = int(round(s["duration_s"] / dt))
    if abs(n_steps * dt - s["duration_s"]) > 1e-9 * max(1.0, s["duration_s"]):
        raise SainsInputError("scenario scenario.duration_s", s["duration_s"],
                              f"must be a whole number of steps of {dt:g} s")
    if not math.isclose(round(dt * 1e9) * 1e-9, dt, rel_tol=1e-12):
        raise SainsInputError("scenario scenario.step_size_s", dt, "must be a whole number of nanoseconds "
                              "(libcosim's clock)")
    ssp_name = f"{scn.name}.ssp"
    if Path(ssp_name).name != ssp_name or scn.name in ("", ".", ".."):
        raise SainsInputError("scenario scenario.name", scn.name, "must be usable as a file name")
    out_dir = Path(out_dir)
    _refuse_existing(out_dir, ssp_name)

    sources = fmu_sources(scn)  # builds our FMUs if out of date, checks swapped ones
    # the system our own master runs (a swapped slot fitted to its FMU), with package-relative sources
    system = build_system(scn, sources=sources)
    fmus = {}
    for comp in system.components:
        fmus[comp.name] = Path(sources[comp.name])
        comp.source = f"resources/{comp.name}.fmu"
    mult = step_multiples(scn)
    _make_dir(out_dir)

    ssp_path = out_dir / ssp_name
    exp_path = out_dir / EXPERIMENT_FILE
    with tempfile.TemporaryDirectory(dir=out_dir, prefix=".export-") as tmp:
        tmp = Path(tmp)
        ssv_source = f"resources/{system.parameter_set}.ssv"
        ssd = write_ssd(system, tmp / SSD_NAME, 0.0, float(s["duration_s"]), dt, ssv_source=ssv_source)
        ssv = write_ssv(system, tmp / "parameters.ssv")
        tmp_ssp = tmp / ssp_name
        with zipfile.ZipFile(tmp_ssp, "w", zipfile.ZIP_DEFLATED) as z:
            z.write(ssd, SSD_NAME)
            z.write(ssv, ssv_source)
            for comp in system.components:  # (pythonfmu stores most FMU entries uncompressed: 17 MB -> 5 MB)
                # each FMU with the scenario's DefaultExperiment (its own step: the base step x its multiple)
                fmu = with_default_experiment(fmus[comp.name], tmp / f"{comp.name}.fmu", 0.0, float(s["duration_s"]),
                                              dt * int(mult.get(comp.name, 1)))
                z.write(fmu, comp.source)
        experiment = {
            "scenario": scn.name,
            "scenario_source": scn.source,
            "ssp": ssp_name,
            "parameter_set": system.parameter_set,
            "parameter_file": ssv_source,
            "start_time_s": 0.0,
            "step_size_s": dt,
            "stop_time_s": float(s["duration_s"]),
            "n_steps": n_steps,
            "step_size_ns": int(round(dt * 1e9)),
            "seed": scn.seed,
            "coupling": s["coupling"],
            "step_multiples": {c: int(mult[c]) for c in COMPONENTS},
            "components": {c.name: c.source for c in system.components},
            "note": ("libcosim and ecos step every component at step_size_s with Jacobi coupling (each input "
                     "from the previous step's outputs); ecos needs parameter_set passed to init(). "
                     "step_multiples is what orchestrate uses; the blocks sample on their own clocks, so "
                     "stepping every component at the base step gives the same results."),
        }
        tmp_exp = tmp / EXPERIMENT_FILE
        tmp_exp.write_text(json.dumps(experiment, indent=1) + "\n")
        _publish(tmp_ssp, ssp_path)
        try:
            _publish(tmp_exp, exp_path)
        except BaseException:
            ssp_path.unlink(missing_ok=True)
            raise
    return ssp_path, exp_path
