"""The system a scenario runs: its components' sources, swapped FMUs fitted to their slots, adapters.

:func:`build_system` turns a scenario into a :class:`~orchestrator.ssp.SystemDescription`;
:func:`fmu_sources` finds (building if needed) or checks the FMU of every slot;
:func:`swap_component` fits a slot to a third-party FMU and :func:`required_interface`
is what such an FMU must offer; :func:`make_adapters` instantiates the components
for a backend.
"""

from __future__ import annotations

from pathlib import Path

from sains.errors import SainsInputError

from .master import InProcessComponent, terminating
from .scenario import COMPONENTS, Scenario, resolve, step_multiples
from .ssp import standard_system

__all__ = ["make_adapters", "required_interface", "fmu_sources", "swap_component", "build_system"]


def make_adapters(system, backend: str) -> dict:
    """One adapter per component of the system, for the chosen backend."""
    if backend == "inprocess":
        from sains.blocks import BLOCKS
        return {c.name: InProcessComponent(c.name, BLOCKS[c.name]) for c in system.components}
    if backend == "fmu":
        from .fmu_backend import FmuComponent
        base = system.path.parent if system.path is not None else Path.cwd()
        adapters = {}
        with terminating(adapters):
            for c in system.components:
                src = Path(c.source)
                adapters[c.name] = FmuComponent(c.name, src if src.is_absolute() else base / src)
        return adapters
    raise SainsInputError("backend", backend, "allowed values are fmu, inprocess")


def required_interface(component: str) -> dict[str, tuple[str, str]]:
    """The variables a component slot must offer: those its connections use."""
    from sains.blocks import BLOCKS

    from .ssp import STANDARD_CONNECTIONS, expand_connections

    types = {s.name: s.port.type for s in BLOCKS[component].scalars()}
    need: dict[str, tuple[str, str]] = {}
    for a, pa, b, pb in expand_connections(BLOCKS, STANDARD_CONNECTIONS):
        if a == component:
            need[pa] = (types[pa], "output")
        if b == component:
            need[pb] = (types[pb], "input")
    return need


def fmu_sources(scn: Scenario, build_dir: Path | None = None) -> dict[str, str]:
    """Absolute FMU path of every component: built (if out of date) or the scenario's swap.

    A swapped FMU is checked before the run: it must exist, be a safe FMI 2.0
    co-simulation FMU, and offer every variable the slot's connections use.
    """
    from fmus import build as fbuild
    from fmus.build import build_fmu

    from .fmu_backend import check_interface, open_fmu

    build_dir = Path(build_dir or fbuild.build_dir())
    base = Path(scn.source).parent if scn.source != "built-in" else Path.cwd()
    out = {}
    package = None
    for comp in COMPONENTS:
        swap = scn["components"].get(comp)
        if swap is None:
            package = package or fbuild.package_hash()  # the sources they share, hashed once
            out[comp] = str(build_fmu(comp, build_dir, package=package).resolve())
            continue
        p = Path(swap)
        p = p if p.is_absolute() else (base / p)
        try:
            md = open_fmu(p)
        except SainsInputError as exc:
            raise SainsInputError(f"scenario components.{comp}", swap, exc.allowed) from None
        check_interface(comp, md, required_interface(comp))
        out[comp] = str(p.resolve())
    return out


def _fmi_value(where: str, value, typ: str, fmu_name: str):
    """``value`` as a value of FMI type ``typ``, or a SainsInputError naming ``where``."""
    ok = {"Real": isinstance(value, (int, float)) and not isinstance(value, bool),
          "Integer": isinstance(value, int) and not isinstance(value, bool),
          "Boolean": isinstance(value, bool), "String": isinstance(value, str)}.get(typ, False)
    if not ok:
        raise SainsInputError(where, value, f"must be a {typ} value (its type in {fmu_name})")
    return float(value) if typ == "Real" else value


def swap_component(spec, scn: Scenario, md, fmu_path: str) -> None:
    """Fit a system component to the FMU swapped into its slot.

    Its connectors become the FMU's variables; of the scenario's parameter values
    for the slot, only those the FMU has as parameters are kept; then the
    scenario's ``[component_parameters.<slot>]`` values are added (each must be a
    parameter of the FMU, of its type).
    """
    from .ssp import Connector

    name = Path(fmu_path).name
    params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    spec.connectors = [Connector(v.name, v.causality, v.type, getattr(v, "unit", None) or "")
                       for v in md.modelVariables if v.causality in ("parameter", "input", "output")]
    kept = {}
    for k, v in spec.parameters.items():
        if k in params:
            kept[k] = _fmi_value(f"{spec.name}.{k}", v, params[k].type, name)
    for k, v in scn["component_parameters"].get(spec.name, {}).items():
        where = f"scenario component_parameters.{spec.name}.{k}"
        if k not in params:
            known = ", ".join(sorted(params)) or "none"
            raise SainsInputError(where, v, f"is not a parameter of {name} (its parameters: {known})")
        kept[k] = _fmi_value(where, v, params[k].type, name)
    spec.parameters = kept


def build_system(scn: Scenario, sources: dict[str, str] | None = None, interfaces=None, substeps: int = 1):
    """The scenario's system; with ``sources`` (from :func:`fmu_sources`), swapped slots fit their FMUs.
    ``substeps``: steps of ``step_size_s`` per communication step (:func:`~orchestrator.scenario.run_substeps`)."""
    params = resolve(scn)
    params["vehicle"]["substeps"] = substeps
    mult = step_multiples(scn, substeps)
    system = standard_system(scn.name, params, mult, sources=sources, interfaces=interfaces,
                             sub_connections=substeps > 1)
    if sources:
        from .fmu_backend import open_fmu

        for comp in scn["components"]:
            swap_component(system.component(comp), scn, open_fmu(Path(sources[comp])), sources[comp])
    return system
