"""One declaration per parameter: a block's ports are the only source of a parameter.

* A parameter added to one block's ``PORTS`` (in a copy of the sources) appears,
  with no other edit, in the scenario schema (settable from a scenario file, in
  its user unit), in ``orchestrate --describe``, in the FMU's
  modelDescription and in the exported SSD.
* One parameter of every block, edited in an exported SSD, takes effect when a
  third-party master (libcosim) runs the package.
* Renamed scenario keys are refused with one line naming the new key.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.scenario import load_scenario, parse_scenario, resolve
from orchestrator.schema import RENAMED, SCHEMA
from sains.blocks import BLOCKS
from sains.errors import SainsInputError

REPO = Path(__file__).resolve().parents[1]

_NEW_PORT = '''        real("lag_sigma_rad", "parameter", 2e-5, "rad", "a parameter added by the test", min=0.0, max=1e-3,
             user_unit="arcsec"),
'''


@pytest.fixture(scope="module")
def patched_tree(tmp_path_factory):
    """A copy of the sources with one new altimeter parameter, and nothing else changed."""
    root = tmp_path_factory.mktemp("patched")
    for d in ("sains", "fmus", "orchestrator"):
        shutil.copytree(REPO / d, root / d, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    alt = root / "sains" / "blocks" / "altimeter.py"
    text = alt.read_text()
    anchor = '        real("rate_hz", "parameter"'
    assert anchor in text
    alt.write_text(text.replace(anchor, _NEW_PORT + anchor, 1))
    return root


def _run(root: Path, code: str, cwd: Path) -> str:
    env = dict(os.environ, PYTHONPATH=str(root), SAINS_BUILD_DIR=str(cwd / "build"))
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_a_new_port_reaches_schema_describe_model_description_and_ssd(patched_tree, tmp_path):
    out = _run(patched_tree, """
        import json, sys, zipfile
        import sains
        from orchestrator.schema import SCHEMA
        from orchestrator.scenario import parse_scenario, resolve
        from orchestrator.describe import describe_block
        from orchestrator.export import export_ssp
        f = SCHEMA["altimeter"]["lag_sigma_arcsec"]
        scn = parse_scenario({"scenario": {"name": "t", "duration_s": 1.0},
                              "altimeter": {"lag_sigma_arcsec": 3.0}}, "t", "test")
        print("SI", repr(resolve(scn)["altimeter"]["lag_sigma_rad"]))
        print("DEFAULT", repr(resolve(parse_scenario({}, "d", "test"))["altimeter"]["lag_sigma_rad"]))
        print("DESCRIBE", [l for l in describe_block("altimeter").splitlines() if "lag_sigma" in l][0])
        ssp, _ = export_ssp(scn, "exp")
        with zipfile.ZipFile(ssp) as z:
            print("SSD", "lag_sigma_rad" in z.read("SystemStructure.ssd").decode())
            z.extract("resources/altimeter.fmu", "x")
        with zipfile.ZipFile("x/resources/altimeter.fmu") as z:
            md = z.read("modelDescription.xml").decode()
        print("MD", 'name="lag_sigma_rad"' in md)
        print("FILE", sains.__file__)
    """, tmp_path)
    assert f"FILE {patched_tree}" in out  # the copy ran, not the installed package
    si = float(re.search(r"^SI (.+)$", out, re.M).group(1))
    assert si == pytest.approx(3.0 * np.pi / 648000, rel=1e-15)  # 3 arcsec in the user unit, in rad
    assert float(re.search(r"^DEFAULT (.+)$", out, re.M).group(1)) == 2e-5  # the port's default, untouched
    describe = re.search(r"^DESCRIBE (.+)$", out, re.M).group(1)
    assert "lag_sigma_arcsec" in describe and "lag_sigma_rad" in describe and "arcsec" in describe
    assert "SSD True" in out and "MD True" in out
    # and the unpatched sources have no such parameter: the test sees what it added
    assert "lag_sigma_arcsec" not in SCHEMA["altimeter"]


def _edit_ssd(ssp: Path, out: Path, edits: dict[tuple[str, str], str]) -> None:
    """Copy an SSP package, changing parameter values in its SystemStructure.ssd."""
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                for (comp, name), value in edits.items():
                    # the component's block, then the parameter's value attribute inside it
                    start = text.index(f'<ssd:Component name="{comp}"')
                    end = text.index("</ssd:Component>", start)
                    block = text[start:end]
                    pat = re.compile(r'(<ssv:Parameter name="' + re.escape(name) + r'">\s*<ssv:\w+ value=")([^"]*)(")')
                    assert pat.search(block), (comp, name)
                    text = text[:start] + pat.sub(lambda m: m.group(1) + value + m.group(3), block, 1) + text[end:]
                data = text.encode()
            zout.writestr(item, data)


@pytest.mark.slow
def test_an_edit_of_one_parameter_per_block_in_an_exported_ssd_takes_effect(tmp_path):
    from orchestrator.export import export_ssp
    from orchestrator.third_party import run_master

    scn = load_scenario("mars_ln100s").with_overrides(duration_s=3.0)
    ssp, exp = export_ssp(scn, tmp_path / "pkg")
    edited = tmp_path / "pkg" / "edited.ssp"
    ssd = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    assert "grade" not in ssd  # no parameter that would silently override the sigmas
    _edit_ssd(ssp, edited, {
        ("vehicle", "h_m"): "250.0",
        ("imu", "accel_bias_sigma_mps2"): repr(100 * resolve(scn)["imu"]["accel_bias_sigma_mps2"]),
        ("star_sensor", "bias_sigma"): repr(10 * resolve(scn)["star_sensor"]["bias_sigma"]),
        ("altimeter", "bias_m"): "40.0",
        ("odometer", "noise_enabled"): "false",
        ("ekf", "init_sigma_up_m"): "7.0",
    })
    variables = [("vehicle", "h_true_m"), ("imu", "accel_bias_true_mps2[2]"), ("star_sensor", "star_bias_true[1]"),
                 ("altimeter", "h_meas_m"), ("odometer", "speed_mps"), ("ekf", "sigma_h_m")]
    kw = dict(n_steps=30, step_size_s=0.1, parameter_set=scn.name, variables=variables)
    base = run_master("libcosim", ssp, **kw)
    new = run_master("libcosim", edited, **kw)
    assert base["vehicle.h_true_m"][-1] == 0.0 and new["vehicle.h_true_m"][-1] == 250.0
    np.testing.assert_allclose(new["imu.accel_bias_true_mps2[2]"], 100 * base["imu.accel_bias_true_mps2[2]"],
                               rtol=1e-12)
    np.testing.assert_allclose(new["star_sensor.star_bias_true[1]"], 10 * base["star_sensor.star_bias_true[1]"],
                               rtol=1e-12)
    assert base["star_sensor.star_bias_true[1]"][-1] != 0.0
    # altimeter: the same noise draws, 40 m higher (1 sample per second, 1 m noise)
    d = new["altimeter.h_meas_m"][-1] - new["vehicle.h_true_m"][-1] - (base["altimeter.h_meas_m"][-1])
    assert d == pytest.approx(40.0, abs=1e-9)
    assert np.any(base["odometer.speed_mps"] != 0.0) and np.all(new["odometer.speed_mps"] == 0.0)
    # the filter's height sigma starts from the edited prior (no altimeter sample in the first step)
    assert base["ekf.sigma_h_m"][0] == pytest.approx(100.0, rel=1e-3)
    assert new["ekf.sigma_h_m"][0] == pytest.approx(7.0, rel=1e-3)


@pytest.mark.parametrize("section,old", sorted(RENAMED))
def test_a_renamed_key_names_its_new_name(section, old):
    new = RENAMED[(section, old)]
    if " " in new:  # retired, replaced by keys of other sections
        with pytest.raises(SainsInputError, match="was retired: use the " + re.escape(new)):
            parse_scenario({section: {old: 1.0}}, "t", "test")
        return
    assert new in SCHEMA[section]
    with pytest.raises(SainsInputError, match=rf"use {section}\.{new}"):
        parse_scenario({section: {old: 1.0}}, "t", "test")


def test_every_block_parameter_is_in_the_schema_or_set_by_the_assembly():
    """No parameter is silently unreachable from a scenario file."""
    from orchestrator.traverse import vehicle_values

    for name, cls in BLOCKS.items():
        keys = {f.port for f in SCHEMA[name].values()}
        resolved = resolve(parse_scenario({}, "d", "test"))[name]
        for p in cls.ports("parameter"):
            truth_ports = {f.port for f in SCHEMA["truth"].values()}
            counts = {q.count_port for q in cls.ports("parameter") if q.count_port and q.name in keys}
            legs = set(vehicle_values([{"stop_s": 1.0, "index": False}], {}, "mars")) if name == "vehicle" else set()
            assert p.name in keys or p.origin in ("scenario", "site", "seed") or (
                p.origin == "truth" and p.name in truth_ports) or (
                p.origin == "count" and p.name in counts) or (
                p.origin == "traverse" and p.name in legs), (name, p.name)
            if p.origin in ("scenario", "site", "truth", "seed"):
                assert p.name in resolved, (name, p.name)


def test_the_filter_mirrors_the_sensors_unless_told_otherwise():
    scn = parse_scenario({"scenario": {"imu_grade": "ln100s"}, "imu": {"accel_bias_sigma_mg": 0.0025},
                          "star_sensor": {"noise_sigma_arcsec": 2.0}, "altimeter": {"sigma_m": 3.0},
                          "ekf": {"gyro_bias_sigma_deg_per_h": 0.002}}, "t", "test")
    r = resolve(scn)
    g0 = 9.80665  # m/s^2 per g (3rd CGPM)
    assert r["imu"]["accel_bias_sigma_mps2"] == pytest.approx(0.0025e-3 * g0, rel=1e-15)
    assert r["ekf"]["accel_bias_sigma_mps2"] == r["imu"]["accel_bias_sigma_mps2"]
    assert r["imu"]["gyro_bias_sigma_radps"] == pytest.approx(0.001 * np.pi / 180 / 3600, rel=1e-15)  # Table 2
    assert r["ekf"]["gyro_bias_sigma_radps"] == pytest.approx(0.002 * np.pi / 180 / 3600, rel=1e-15)
    assert r["ekf"]["star_noise_sigma_rad"] == pytest.approx(2.0 * np.pi / 648000, rel=1e-15)
    assert r["ekf"]["altimeter_sigma_m"] == 3.0
    # a sensor with its systematic errors off leaves nothing for the filter to estimate
    off = resolve(parse_scenario({"imu": {"errors_enabled": False}}, "t", "test"))["ekf"]
    assert off["accel_bias_sigma_mps2"] == 0.0 and off["gyro_nonorth_sigma_rad"] == 0.0
    assert off["accel_noise_mps2_per_rthz"] > 0.0  # noise is not a systematic error


def test_describe_lists_every_parameter_with_unit_default_and_range():
    from orchestrator.cli import main

    for name, cls in BLOCKS.items():
        from orchestrator.describe import describe_block
        text = describe_block(name)
        for p in cls.ports("parameter"):
            assert re.search(rf"\s{re.escape(p.name)}\s", text), (name, p.name)
    assert main(["--describe", "gyro"]) == 2
