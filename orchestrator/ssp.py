"""The system description: SSP 1.0 ``SystemStructure.ssd`` and parameter sets.

One description serves every backend.  :func:`standard_system` is the SAINS
connection graph (vehicle -> sensors -> filter); :func:`write_ssd` writes it
as SSP 1.0 XML with each component's connectors (typed, with units), the
connections, the units (``ssd:Units``), and the scenario's parameter values as
an inline SSV parameter set bound to each component (what ecos and libcosim
apply) and, with :func:`write_ssv`, as one ``.ssv`` file bound to the system
(for tools that read only files); :func:`read_ssd` reads such a file back (ours
or a user's edited copy, inline sets) into a :class:`SystemDescription` that
the masters run.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sains.blocks.ekf import SUB_INPUTS
from sains.errors import SainsInputError

__all__ = ["Connector", "ComponentSpec", "SystemDescription", "standard_system", "write_ssd", "write_ssv", "read_ssd",
           "STANDARD_CONNECTIONS", "SUB_CONNECTIONS", "NS"]

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
for _p, _u in NS.items():
    ET.register_namespace(_p, _u)

#: (source component, source port, destination component, destination port), at port level
STANDARD_CONNECTIONS = (
    ("vehicle", "f_ic_c_mps2", "imu", "f_ic_c_mps2"),
    ("vehicle", "omega_ic_c_radps", "imu", "omega_ic_c_radps"),
    ("vehicle", "lat_true_rad", "star_sensor", "lat_true_rad"),
    ("vehicle", "lon_true_rad", "star_sensor", "lon_true_rad"),
    ("vehicle", "h_true_m", "star_sensor", "h_true_m"),
    ("vehicle", "q_lc_true", "star_sensor", "q_lc_true"),
    ("vehicle", "omega_ic_c_radps", "star_sensor", "omega_ic_c_radps"),
    ("vehicle", "h_true_m", "altimeter", "h_true_m"),
    ("vehicle", "v_true_l_mps", "odometer", "v_true_l_mps"),
    ("imu", "dv_c_mps", "ekf", "dv_c_mps"),
    ("imu", "dtheta_c_rad", "ekf", "dtheta_c_rad"),
    ("imu", "dt_imu_s", "ekf", "dt_imu_s"),
    ("star_sensor", "star_hip", "ekf", "star_hip"),
    ("star_sensor", "s_c", "ekf", "s_c"),
    ("star_sensor", "star_valid", "ekf", "star_valid"),
    ("star_sensor", "frame_count", "ekf", "frame_count"),
    ("star_sensor", "frame_time_s", "ekf", "frame_time_s"),
    ("altimeter", "h_meas_m", "ekf", "h_meas_m"),
    ("altimeter", "h_valid", "ekf", "h_valid"),
    ("altimeter", "h_count", "ekf", "h_count"),
    ("odometer", "speed_mps", "ekf", "speed_mps"),
    ("odometer", "speed_valid", "ekf", "speed_valid"),
    ("odometer", "wheels_still", "ekf", "wheels_still"),
    ("odometer", "speed_count", "ekf", "speed_count"),
)

#: The sub-interval arrays (``substeps``): one step of n sub-intervals carries the truth's means and the
#: IMU's increments of each, so that the filter mechanizes at the sub-interval.  Connected only when the
#: vehicle has substeps > 1 (never with a swapped component: orchestrator.stepping.run_substeps); unconnected,
#: the IMU and the filter take the step as one interval.
SUB_CONNECTIONS = (
    ("vehicle", "f_sub_ic_c_mps2", "imu", "f_sub_ic_c_mps2"),
    ("vehicle", "omega_sub_ic_c_radps", "imu", "omega_sub_ic_c_radps"),
    ("vehicle", "sub_count", "imu", "sub_count"),
    *(("imu", name, "ekf", name) for name in SUB_INPUTS),
)


@dataclass(frozen=True)
class Connector:
    name: str
    kind: str  # "input" | "output" | "parameter"
    type: str  # "Real" | "Integer" | "Boolean" | "String"
    unit: str = ""


@dataclass
class ComponentSpec:
    name: str
    source: str  # FMU path relative to the .ssd (resources/<name>.fmu), or absolute
    connectors: list[Connector] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)  # scalar name -> value
    step_multiple: int = 1


@dataclass
class SystemDescription:
    name: str
    components: list[ComponentSpec]
    connections: list[tuple[str, str, str, str]]  # scalar level
    parameter_set: str = ""
    start_time_s: float = 0.0
    stop_time_s: float = float("nan")
    step_size_s: float = float("nan")
    path: Path | None = None

    def component(self, name: str) -> ComponentSpec:
        for c in self.components:
            if c.name == name:
                return c
        raise SainsInputError("component", name, "not in the system; components are "
                              + ", ".join(c.name for c in self.components))


def _scalarize_params(block_cls, values: dict[str, Any]) -> dict[str, Any]:
    """Port-level parameter values -> FMI scalar names (vectors expand to x[1] ...)."""
    lay = block_cls.layout()
    out: dict[str, Any] = {}
    for name, v in values.items():
        if name not in lay.ports:
            raise SainsInputError(f"{block_cls.NAME} parameter", name, "is not a parameter of this block")
        p = lay.ports[name]
        if p.causality != "parameter":
            raise SainsInputError(f"{block_cls.NAME} parameter", name, "is not a parameter")
        names = p.scalar_names()
        vals = [v] if not p.shape else list(v)
        if len(vals) != len(names):
            raise SainsInputError(f"{block_cls.NAME}.{name}", v, f"needs {len(names)} values")
        out.update(zip(names, vals))
    return out


def block_connectors(block_cls) -> list[Connector]:
    return [Connector(s.name, s.port.causality, s.port.type, s.port.unit) for s in block_cls.scalars()]


def expand_connections(blocks: dict[str, type], port_connections) -> list[tuple[str, str, str, str]]:
    out = []
    for a, pa, b, pb in port_connections:
        na = blocks[a].layout().ports[pa].scalar_names()
        nb = blocks[b].layout().ports[pb].scalar_names()
        if len(na) != len(nb):
            raise ValueError(f"connection {a}.{pa} -> {b}.{pb}: sizes differ")
        out += [(a, x, b, y) for x, y in zip(na, nb)]
    return out


def standard_system(name: str, parameters: dict[str, dict[str, Any]], step_multiple: dict[str, int] | None = None,
                    sources: dict[str, str] | None = None, interfaces: dict[str, list[Connector]] | None = None,
                    sub_connections: bool = False) -> SystemDescription:
    """The SAINS system with the given per-component port-level parameter values; ``sub_connections``:
    with :data:`SUB_CONNECTIONS` (a vehicle with substeps > 1; with one, the step's values say it all)."""
    from sains.blocks import BLOCKS

    comps = []
    for cname, cls in BLOCKS.items():
        src = (sources or {}).get(cname, f"resources/{cname}.fmu")
        conns = (interfaces or {}).get(cname) or block_connectors(cls)
        comps.append(ComponentSpec(cname, src, conns, _scalarize_params(cls, parameters.get(cname, {})),
                                   int((step_multiple or {}).get(cname, 1))))
    connections = STANDARD_CONNECTIONS + (SUB_CONNECTIONS if sub_connections else ())
    return SystemDescription(name, comps, expand_connections(BLOCKS, connections), parameter_set=name)


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _type_of(v: Any, declared: str | None) -> str:
    if declared:
        return declared
    if isinstance(v, bool):
        return "Boolean"
    if isinstance(v, int):
        return "Integer"
    if isinstance(v, float):
        return "Real"
    return "String"


def _q(ns: str, tag: str) -> str:
    return f"{{{NS[ns]}}}{tag}"


def _units(parent: ET.Element, units) -> None:
    """ssc:Unit definitions (SSP 1.0 TUnits) of the units with integer base-unit exponents.

    A root PSD (``m/(s2.Hz(1/2))``) has a rational exponent, which a BaseUnit (``xs:int``, and required
    in SSP) cannot hold: it is left out, its connectors keep the exact Modelica unit name."""
    from sains.si_units import BASE_SYMBOLS, base_unit

    defs = [(u, b) for u in sorted(set(units)) if (b := base_unit(u)) is not None]
    if defs:
        el = ET.SubElement(parent, _q("ssv" if parent.tag.startswith(f"{{{NS['ssv']}}}") else "ssd", "Units"))
        for u, b in defs:
            ue = ET.SubElement(el, _q("ssc", "Unit"), {"name": u})
            ET.SubElement(ue, _q("ssc", "BaseUnit"), {k: str(b[k]) for k in BASE_SYMBOLS if k in b})


def _write_xml(root: ET.Element, path: Path) -> Path:
    ET.indent(root)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    ET.ElementTree(root).write(tmp, encoding="UTF-8", xml_declaration=True)
    tmp.replace(path)
    return path


def write_ssv(system: SystemDescription, path: Path) -> Path:
    """The system's parameter values as one SSP 1.0 parameter set file (``.ssv``), named like the inline
    sets, with names qualified by component (``imu.seed``), as a system-level ParameterBinding names them."""
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": system.parameter_set or system.name})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    units = []
    for comp in system.components:
        declared = {c.name: c for c in comp.connectors}
        for name, v in comp.parameters.items():
            par = ET.SubElement(params, _q("ssv", "Parameter"), {"name": f"{comp.name}.{name}"})
            c = declared.get(name)
            typ = _type_of(v, c.type if c else None)
            attrs = {"value": _fmt(v)}
            if typ == "Real" and c is not None and c.unit:
                attrs["unit"] = c.unit
                units.append(c.unit)
            ET.SubElement(par, _q("ssv", typ), attrs)
    _units(root, units)
    return _write_xml(root, path)


def write_ssd(system: SystemDescription, path: Path, start_time_s: float = 0.0, stop_time_s: float | None = None,
              step_size_s: float | None = None, ssv_source: str | None = None) -> Path:
    """Write the system as an SSP 1.0 SystemStructure.ssd; ``ssv_source``: the .ssv file (relative to the
    .ssd) a system-level ParameterBinding references, beside the inline per-component sets."""
    q = _q
    root = ET.Element(q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": system.name})
    sysel = ET.SubElement(root, q("ssd", "System"), {"name": system.name})
    if ssv_source:
        pbs = ET.SubElement(sysel, q("ssd", "ParameterBindings"))
        ET.SubElement(pbs, q("ssd", "ParameterBinding"), {"source": ssv_source})
    elements = ET.SubElement(sysel, q("ssd", "Elements"))
    for comp in system.components:
        ce = ET.SubElement(elements, q("ssd", "Component"),
                           {"name": comp.name, "source": comp.source, "type": "application/x-fmu-sharedlibrary"})
        conns = ET.SubElement(ce, q("ssd", "Connectors"))
        declared = {}
        for c in comp.connectors:
            el = ET.SubElement(conns, q("ssd", "Connector"), {"name": c.name, "kind": c.kind})
            attrs = {"unit": c.unit} if c.type == "Real" and c.unit else {}
            ET.SubElement(el, q("ssc", c.type), attrs)
            declared[c.name] = c.type
        if comp.parameters:
            pbs = ET.SubElement(ce, q("ssd", "ParameterBindings"))
            pb = ET.SubElement(pbs, q("ssd", "ParameterBinding"))
            pv = ET.SubElement(pb, q("ssd", "ParameterValues"))
            ps = ET.SubElement(pv, q("ssv", "ParameterSet"), {"version": "1.0", "name": system.parameter_set})
            params = ET.SubElement(ps, q("ssv", "Parameters"))
            for name, v in comp.parameters.items():
                par = ET.SubElement(params, q("ssv", "Parameter"), {"name": name})
                typ = _type_of(v, declared.get(name))
                ET.SubElement(par, q("ssv", typ), {"value": _fmt(v)})
        if comp.step_multiple != 1:
            ann = ET.SubElement(ce, q("ssd", "Annotations"))  # SSP 1.0: ssd:Annotations of ssc:Annotation
            a = ET.SubElement(ann, q("ssc", "Annotation"), {"type": "org.sains.multirate"})
            ET.SubElement(a, "StepMultiple", {"value": str(comp.step_multiple)})
    connections = ET.SubElement(sysel, q("ssd", "Connections"))
    for a, pa, b, pb in system.connections:
        ET.SubElement(connections, q("ssd", "Connection"),
                      {"startElement": a, "startConnector": pa, "endElement": b, "endConnector": pb})
    _units(root, [c.unit for comp in system.components for c in comp.connectors if c.type == "Real" and c.unit])
    de = {"startTime": repr(float(start_time_s))}
    if stop_time_s is not None:
        de["stopTime"] = repr(float(stop_time_s))
    ET.SubElement(root, q("ssd", "DefaultExperiment"), de)
    if step_size_s is not None:
        ann = ET.SubElement(root, q("ssd", "Annotations"))
        a = ET.SubElement(ann, q("ssc", "Annotation"), {"type": "org.sains.experiment"})
        ET.SubElement(a, "FixedStep", {"stepSize": repr(float(step_size_s))})
    return _write_xml(root, path)


def _parse_value(typ: str, text: str, where: str):
    try:
        if typ == "Real":
            v = float(text)
            if not math.isfinite(v):
                raise ValueError
            return v
        if typ == "Integer":
            return int(text)
        if typ == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise ValueError
            return text in ("true", "1")
        return text
    except ValueError:
        raise SainsInputError(where, text, f"is not a valid {typ} value") from None


def _annotation(el: ET.Element, typ: str, child: str) -> ET.Element | None:
    """``child`` of the annotation of type ``typ`` under ``el``: in ``ssd:Annotations`` (SSP 1.0), or in
    ``ssc:Annotations`` (where earlier sains versions wrote it)."""
    for container in ("ssd:Annotations", "ssc:Annotations"):
        found = el.find(f"{container}/ssc:Annotation[@type='{typ}']/{child}", NS)
        if found is not None:
            return found
    return None


def read_ssd(path: Path, parameter_set: str | None = None) -> SystemDescription:
    """Read an SSP 1.0 SystemStructure.ssd (inline parameter sets)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except OSError:
        raise SainsInputError("system description", str(path), "cannot be read") from None
    except ET.ParseError as exc:
        raise SainsInputError("system description", str(path), f"is not well-formed XML ({exc})") from None
    if root.tag != f"{{{NS['ssd']}}}SystemStructureDescription":
        raise SainsInputError("system description", str(path), "is not an SSP 1.0 SystemStructureDescription")
    sysel = root.find("ssd:System", NS)
    if sysel is None:
        raise SainsInputError("system description", str(path), "has no ssd:System")
    comps = []
    chosen_set = ""
    for ce in sysel.findall("ssd:Elements/ssd:Component", NS):
        name, source = ce.get("name"), ce.get("source")
        if not name or not source:
            raise SainsInputError("system description", str(path), "a Component lacks name or source")
        conns = []
        for c in ce.findall("ssd:Connectors/ssd:Connector", NS):
            typ_el = next(iter(c), None)
            typ = typ_el.tag.split("}")[1] if typ_el is not None else "Real"
            unit = typ_el.get("unit", "") if typ_el is not None else ""
            conns.append(Connector(c.get("name"), c.get("kind"), typ, unit))
        params: dict[str, Any] = {}
        for ps in ce.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet", NS):
            if parameter_set is not None and ps.get("name") != parameter_set:
                continue
            chosen_set = ps.get("name", "")
            for par in ps.findall("ssv:Parameters/ssv:Parameter", NS):
                val_el = next(iter(par), None)
                if val_el is None:
                    continue
                typ = val_el.tag.split("}")[1]
                params[par.get("name")] = _parse_value(typ, val_el.get("value", ""), f"{name}.{par.get('name')}")
        mult = 1
        sm = _annotation(ce, "org.sains.multirate", "StepMultiple")
        if sm is not None:
            mult = int(sm.get("value", "1"))
        comps.append(ComponentSpec(name, source, conns, params, mult))
    connections = []
    for c in sysel.findall("ssd:Connections/ssd:Connection", NS):
        connections.append((c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                            c.get("endConnector")))
    de = root.find("ssd:DefaultExperiment", NS)
    start = float(de.get("startTime", "0")) if de is not None else 0.0
    stop = float(de.get("stopTime", "nan")) if de is not None else float("nan")
    fs = _annotation(root, "org.sains.experiment", "FixedStep")
    step = float(fs.get("stepSize")) if fs is not None else float("nan")
    return SystemDescription(root.get("name", "system"), comps, connections, chosen_set, start, stop, step, path)
