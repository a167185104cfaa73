"""``orchestrate export``: the SSP 1.0 package and experiment.json, and what export refuses."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from fmus.build import build_fmu
from orchestrator.export import export_ssp
from orchestrator.fmu_backend import open_fmu
from orchestrator.run import build_system
from orchestrator.scenario import COMPONENTS, component_seeds, load_scenario, step_multiples
from orchestrator.ssp import STANDARD_CONNECTIONS, expand_connections, read_ssd
from sains.blocks import BLOCKS
from sains.errors import SainsInputError

EXPERIMENT_KEYS = ("step_size_s", "stop_time_s", "seed", "parameter_set", "scenario", "coupling", "n_steps",
                   "start_time_s")


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("mars_mimu").with_overrides(duration_s=30.0, seed=7)


@pytest.fixture(scope="module")
def exported(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    (out / "notes.txt").write_text("keep me")  # export writes into an existing directory ...
    ssp, exp = export_ssp(scenario, out)
    return out, ssp, exp


def test_package_is_a_zip_with_the_ssd_and_the_six_fmus(exported, scenario, tmp_path):
    out, ssp, exp = exported
    assert ssp == out / "mars_mimu.ssp" and exp == out / "experiment.json"
    assert zipfile.is_zipfile(ssp)
    with zipfile.ZipFile(ssp) as z:
        assert z.testzip() is None
        names = set(z.namelist())
        assert names == ({"SystemStructure.ssd", "resources/mars_mimu.ssv"}
                         | {f"resources/{c}.fmu" for c in COMPONENTS})
        z.extractall(tmp_path)
    mult = step_multiples(scenario)
    for c in COMPONENTS:  # the FMUs our own master runs, entry for entry but the scenario's DefaultExperiment
        fmu = tmp_path / "resources" / f"{c}.fmu"
        with zipfile.ZipFile(fmu) as a, zipfile.ZipFile(build_fmu(c)) as b:
            assert a.namelist() == b.namelist()
            for n in a.namelist():
                if n != "modelDescription.xml":
                    assert a.read(n) == b.read(n), (c, n)
        md = open_fmu(fmu)
        assert md.fmiVersion == "2.0" and md.coSimulation is not None
        assert md.guid == open_fmu(build_fmu(c)).guid
        de = md.defaultExperiment
        assert (float(de.startTime), float(de.stopTime)) == (0.0, 30.0)
        assert float(de.stepSize) == pytest.approx(0.1 * mult[c], rel=1e-15)
        from fmpy.validation import validate_fmu
        assert validate_fmu(str(fmu)) == [], c  # what `fmpy validate` checks
    # ... and leaves what was there alone, with no temporary files behind
    assert (out / "notes.txt").read_text() == "keep me"
    assert sorted(p.name for p in out.iterdir()) == ["experiment.json", "mars_mimu.ssp", "notes.txt"]


def test_ssd_holds_components_connections_and_the_scenario_parameter_set(exported, scenario, tmp_path):
    with zipfile.ZipFile(exported[1]) as z:
        z.extract("SystemStructure.ssd", tmp_path)
    system = read_ssd(tmp_path / "SystemStructure.ssd", parameter_set="mars_mimu")
    assert system.name == system.parameter_set == "mars_mimu"
    assert [c.name for c in system.components] == list(COMPONENTS)
    assert system.stop_time_s == 30.0 and system.step_size_s == 0.1 and system.start_time_s == 0.0
    want = build_system(scenario)
    mult = step_multiples(scenario)
    for comp, ref in zip(system.components, want.components):
        assert comp.source == f"resources/{comp.name}.fmu"
        assert comp.parameters == ref.parameters and comp.parameters  # every value, exactly (repr round trip)
        assert [(c.name, c.kind, c.type, c.unit) for c in comp.connectors] == \
            [(s.name, s.port.causality, s.port.type, s.port.unit) for s in BLOCKS[comp.name].scalars()]
        assert comp.step_multiple == mult[comp.name]
    assert system.connections == expand_connections(BLOCKS, STANDARD_CONNECTIONS)
    # the seed override reaches the blocks' own seeds
    seeds = component_seeds(7)
    for c in ("imu", "star_sensor", "altimeter", "odometer", "ekf"):
        assert system.component(c).parameters["seed"] == seeds[c]


def test_experiment_json_has_the_run_settings(exported):
    e = json.loads(exported[2].read_text())
    for key in EXPERIMENT_KEYS:
        assert key in e
    assert e["step_size_s"] == 0.1 and e["stop_time_s"] == 30.0 and e["n_steps"] == 300
    assert e["seed"] == 7 and e["scenario"] == e["parameter_set"] == "mars_mimu"
    assert e["coupling"] == "gauss-seidel" and e["step_size_ns"] == 100_000_000
    assert e["ssp"] == "mars_mimu.ssp"


def test_an_existing_package_is_never_overwritten(exported, scenario):
    out, ssp, exp = exported
    before = ssp.stat().st_mtime_ns, exp.read_bytes()
    with pytest.raises(SainsInputError) as info:
        export_ssp(scenario.with_overrides(seed=8), out)
    assert info.value.field == "out" and "mars_mimu.ssp" in str(info.value)
    assert (ssp.stat().st_mtime_ns, exp.read_bytes()) == before


def test_an_existing_experiment_json_is_never_overwritten(scenario, tmp_path):
    (tmp_path / "experiment.json").write_text("{}")
    with pytest.raises(SainsInputError) as info:
        export_ssp(scenario, tmp_path)
    assert info.value.field == "out"
    assert (tmp_path / "experiment.json").read_text() == "{}" and not (tmp_path / "mars_mimu.ssp").exists()


def test_out_must_be_a_directory(scenario, tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(SainsInputError) as info:
        export_ssp(scenario, f)
    assert info.value.field == "out"


def _orchestrate(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=600)


def test_cli_export_then_refuses_again(tmp_path):
    out = tmp_path / "pkg"
    r = _orchestrate("export", "mars_mimu", "--out", str(out), "--duration-s", "2", "--seed", "3")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(out / "mars_mimu.ssp"), str(out / "experiment.json")]
    assert json.loads((out / "experiment.json").read_text())["seed"] == 3
    r = _orchestrate("export", "mars_mimu", "--out", str(out), "--duration-s", "2")
    assert r.returncode == 2 and "out=" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = _orchestrate("export", "mars_imu", "--out", str(tmp_path / "other"))
    assert r.returncode == 2 and "scenario='mars_imu'" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not Path(tmp_path / "other").exists()


@pytest.mark.parametrize("schemas", ["pyssp_standard", "fmpy"])
def test_ssd_and_ssv_are_valid_ssp_1_0(exported, schemas):
    """Against the SSP 1.0 schemas (pyssp-standard's copy, and fmpy's)."""
    etree = pytest.importorskip("lxml.etree")
    mod = pytest.importorskip(schemas)
    schema_dir = Path(mod.__file__).parent / ("resources" if schemas == "pyssp_standard" else "ssp/schema")
    with zipfile.ZipFile(exported[1]) as z:
        for doc_name, xsd in (("SystemStructure.ssd", "SystemStructureDescription.xsd"),
                              ("resources/mars_mimu.ssv", "SystemStructureParameterValues.xsd")):
            schema = etree.XMLSchema(etree.parse(str(schema_dir / xsd)))
            assert "Version: 1.0" in (schema_dir / xsd).read_text()
            doc = etree.fromstring(z.read(doc_name))
            assert schema.validate(doc), (doc_name, [e.message for e in list(schema.error_log)[:5]])


def test_ssd_units_default_experiment_and_the_ssv_file(exported, scenario):
    """ssd:Units defines every connector unit it can (integer exponents), the DefaultExperiment is the
    scenario's, and the .ssv bound to the system holds exactly the inline sets' values, read by fmpy."""
    from fmpy.ssp.ssd import read_ssd as fmpy_read_ssd

    from orchestrator.ssp import NS
    from sains.si_units import base_unit, parse_unit

    with zipfile.ZipFile(exported[1]) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    defined = {u.get("name"): {k: int(v) for k, v in u.find("ssc:BaseUnit", NS).attrib.items()}
               for u in root.findall("ssd:Units/ssc:Unit", NS)}
    used = {t.get("unit") for t in root.iter() if t.get("unit")}
    assert set(defined) == {u for u in used if base_unit(u) is not None}
    assert used - set(defined) == {"m/(s2.Hz(1/2))", "rad/(s.Hz(1/2))"}
    for u, b in defined.items():
        assert b == {k: int(v) for k, v in parse_unit(u).items()}
    de = root.find("ssd:DefaultExperiment", NS)
    assert (float(de.get("startTime")), float(de.get("stopTime"))) == (0.0, 30.0)
    binding = root.find("ssd:System/ssd:ParameterBindings/ssd:ParameterBinding", NS)
    assert binding.get("source") == "resources/mars_mimu.ssv"
    inline = {f"{c.name}.{k}": v for c in read_ssd_from(exported[1]).components for k, v in c.parameters.items()}
    ssd = fmpy_read_ssd(str(exported[1]))  # fmpy reads (and schema-checks) the referenced .ssv
    (ps,) = ssd.system.parameterBindings[0].parameterValues
    assert ps.name == "mars_mimu"
    from_file = {p.name: p.value for p in ps.parameters}
    assert set(from_file) == set(inline) and len(inline) > 50
    for k, v in inline.items():
        text = from_file[k]
        if isinstance(v, bool):
            assert text == ("true" if v else "false"), k
        elif isinstance(v, (int, float)):
            assert type(v)(text) == v, k
        else:
            assert text == v, k


def read_ssd_from(ssp: Path):
    import tempfile

    with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(ssp) as z:
        z.extract("SystemStructure.ssd", tmp)
        return read_ssd(Path(tmp) / "SystemStructure.ssd")


def test_descriptions_with_the_earlier_annotation_element_still_read(exported, tmp_path):
    """Earlier sains versions put the annotations in ssc:Annotations (SSP 1.0 says ssd:Annotations)."""
    with zipfile.ZipFile(exported[1]) as z:
        text = z.read("SystemStructure.ssd").decode()
    assert "<ssd:Annotations>" in text and "<ssc:Annotations>" not in text
    old = tmp_path / "old.ssd"
    old.write_text(text.replace("ssd:Annotations>", "ssc:Annotations>"))
    new = tmp_path / "new.ssd"
    new.write_text(text)
    a, b = read_ssd(old), read_ssd(new)
    assert a.step_size_s == b.step_size_s == 0.1
    assert [c.step_multiple for c in a.components] == [c.step_multiple for c in b.components] == [1, 1, 20, 10, 10, 1]
