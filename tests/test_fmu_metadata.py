"""The FMUs' metadata: Modelica unit names with their BaseUnits, DefaultExperiment, tunable parameters.

* Every port unit is a Modelica unit expression (the grammar of :mod:`sains.si_units`); the forms used
  before (``m/(s2.Hz0.5)``, ``rad/s0.5``) are not.  Each FMU's BaseUnit is the parse of its unit's name;
  a unit has none exactly when an exponent is rational (BaseUnit exponents are ``xs:int``).
* A built FMU carries a DefaultExperiment (the default scenario's); the GUID ignores it.
* The sensors' noise switches and measurement sigmas are ``tunable``, and a change through
  ``fmi2SetReal``/``fmi2SetBoolean`` between two steps acts from the next step: the noise's sum of squares
  lies in its chi-square band before and after, and is exactly zero with the noise off.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from fmus.build import STANDARD, build_fmu, content_guid, default_experiment, set_default_experiment
from sains.blocks import BLOCKS
from sains.si_units import base_unit, parse_unit

REPO = Path(__file__).resolve().parents[1]
BUILD_DIR = REPO / "build" / "fmus"
P_BAND = 1e-4  #: two-sided chi-square band probability (a false failure once in 10 000 runs)

#: the parameters a sensor block takes mid-run
TUNABLE = {
    "imu": {"noise_enabled", "accel_noise_mps2_per_rthz", "gyro_noise_radps_per_rthz"},
    "star_sensor": {"noise_enabled", "noise_sigma_rad"},
    "altimeter": {"noise_enabled", "sigma_m", "dropout_probability"},
    "odometer": {"noise_enabled", "sigma_mps", "dropout_probability"},
}


def _in_band(sum_sq_over_var: float, dof: int) -> bool:
    lo, hi = chi2.ppf(P_BAND / 2, dof), chi2.ppf(1 - P_BAND / 2, dof)
    return lo <= sum_sq_over_var <= hi


def _md(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.fixture(scope="module")
def fmus() -> dict[str, Path]:
    return {n: build_fmu(n, BUILD_DIR).resolve() for n in STANDARD}


def test_port_units_are_modelica_unit_expressions():
    for name, cls in BLOCKS.items():
        for p in cls.PORTS:
            if p.type == "Real":
                parse_unit(p.unit)  # raises on a bad one
    assert parse_unit("m/(s2.Hz(1/2))") == {"m": 1, "s": -1.5}
    assert parse_unit("rad/(s.Hz(1/2))") == {"rad": 1, "s": -0.5}
    assert parse_unit("kg.m.s-2") == parse_unit("N") == {"kg": 1, "m": 1, "s": -2}
    for bad in ("m/(s2.Hz0.5)", "rad/s0.5", "m/s2/Hz0.5", "m s", "m/", "Hz(1/0)", "furlong"):
        with pytest.raises(ValueError):
            parse_unit(bad)


@pytest.mark.parametrize("name", STANDARD)
def test_unit_definitions_have_the_base_units_of_their_names(fmus, name):
    root = _md(fmus[name])
    units = root.findall("UnitDefinitions/Unit")
    used = {next(iter(sv)).get("unit") for sv in root.iter("ScalarVariable")} - {None}
    assert {u.get("name") for u in units} == used
    for u in units:
        exps = parse_unit(u.get("name"))
        b = u.find("BaseUnit")
        if all(v.denominator == 1 for v in exps.values()):
            assert b is not None and {k: int(v) for k, v in b.attrib.items()} == {k: int(v) for k, v in exps.items()}
        else:
            assert b is None and base_unit(u.get("name")) is None, u.get("name")


@pytest.mark.parametrize("name", STANDARD)
def test_default_experiment_and_tunable_parameters_are_declared(fmus, name):
    root = _md(fmus[name])
    de = root.find("DefaultExperiment")
    start, stop, step = default_experiment()
    assert de is not None and float(de.get("startTime")) == start and float(de.get("stopTime")) == stop
    assert float(de.get("stepSize")) == step
    tunable = {sv.get("name") for sv in root.iter("ScalarVariable") if sv.get("variability") == "tunable"}
    assert tunable == TUNABLE.get(name, set())
    assert all(sv.get("causality") == "parameter" for sv in root.iter("ScalarVariable")
               if sv.get("variability") == "tunable")


def test_the_guid_does_not_depend_on_the_default_experiment(fmus):
    with zipfile.ZipFile(fmus["altimeter"]) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    guid = _md(fmus["altimeter"]).get("guid")
    entries["documentation/index.html"] = b""  # as hashed at build (the page quotes the GUID)
    assert content_guid(entries) == guid
    entries["modelDescription.xml"] = set_default_experiment(entries["modelDescription.xml"], 5.0, 60.0, 0.5)
    assert b'<DefaultExperiment startTime="5.0" stopTime="60.0" stepSize="0.5"/>' in entries["modelDescription.xml"]
    assert entries["modelDescription.xml"].count(b"<DefaultExperiment") == 1
    assert content_guid(entries) == guid
    entries["resources/requirements.txt"] += b"x\n"
    assert content_guid(entries) != guid


class _Slave:
    def __init__(self, path: Path, tmp: Path, instance: str):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp)),
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance)
        self.f.instantiate()

    def init(self, **booleans):
        self.f.setupExperiment(startTime=0.0)
        for k, v in booleans.items():
            self.f.setBoolean([self.vr[k]], [v])
        self.f.enterInitializationMode()
        self.f.exitInitializationMode()

    def vrs(self, port: str, n: int = 3) -> list[int]:
        return [self.vr[f"{port}[{k + 1}]"] for k in range(n)]


def test_altimeter_sigma_and_noise_switch_set_mid_run_act_from_the_next_step(fmus, tmp_path):
    s = _Slave(fmus["altimeter"], tmp_path / "alt", "alt")
    s.init()
    f, vr = s.f, s.vr
    h = 1234.5
    f.setReal([vr["h_true_m"]], [h])
    phases = [(1.0, True), (0.0, True), (7.5, True), (7.5, False), (2.0, True)]  # (sigma_m, noise_enabled)
    n, t = 300, 0.0
    for k, (sigma, on) in enumerate(phases):
        if k:  # between two steps, as a host tunes a running model
            f.setReal([vr["sigma_m"]], [sigma])
            f.setBoolean([vr["noise_enabled"]], [on])
        err = []
        for _ in range(n):
            f.doStep(t, 1.0)  # 1 Hz altimeter, 1 s steps: one sample a step
            t += 1.0
            err.append(f.getReal([vr["h_meas_m"]])[0] - h)
        err = np.array(err)
        if sigma == 0.0 or not on:
            assert np.all(err == 0.0), (k, np.abs(err).max())
        else:
            assert _in_band(float(err @ err) / sigma**2, n), (k, sigma, err.std())
    f.terminate()
    f.freeInstance()


def test_imu_noise_switch_and_root_psd_set_mid_run_act_from_the_next_step(fmus, tmp_path):
    from sains.instruments import IMU_GRADES

    s = _Slave(fmus["imu"], tmp_path / "imu", "imu")
    s.init(errors_enabled=False)  # noise only: the increments are truth + noise
    f = s.f
    force = [0.3, -0.2, 3.711]
    f.setReal(s.vrs("f_ic_c_mps2"), force)
    f.setReal(s.vrs("omega_ic_c_radps"), [0.0, 0.0, 0.0])
    dt, n, t = 0.1, 200, 0.0
    grade = IMU_GRADES["mimu"]
    n_acc, n_gyr = grade.accel_noise_mps2_per_rthz, grade.gyro_noise_radps_per_rthz
    for k in range(3):
        if k == 1:
            f.setBoolean([s.vr["noise_enabled"]], [False])
        if k == 2:
            n_gyr *= 10.0
            f.setBoolean([s.vr["noise_enabled"]], [True])
            f.setReal([s.vr["gyro_noise_radps_per_rthz"]], [n_gyr])
        dv, dth = [], []
        for _ in range(n):
            f.doStep(t, dt)
            t += dt
            dv.append(np.array(f.getReal(s.vrs("dv_c_mps"))) - np.array(force) * dt)
            dth.append(f.getReal(s.vrs("dtheta_c_rad")))
        dv, dth = np.array(dv).ravel(), np.array(dth).ravel()
        if k == 1:
            assert np.abs(dv).max() <= 1e-15 and np.all(dth == 0.0)
        else:  # one step's increment noise: root PSD x sqrt(step)
            assert _in_band(float(dv @ dv) / (n_acc**2 * dt), dv.size), (k, dv.std() / (n_acc * math.sqrt(dt)))
            assert _in_band(float(dth @ dth) / (n_gyr**2 * dt), dth.size), (k, dth.std() / (n_gyr * math.sqrt(dt)))
    f.terminate()
    f.freeInstance()


def test_a_bad_tunable_value_mid_run_is_an_fmi_error_and_a_fixed_one_is_refused(fmus, tmp_path):
    from fmpy.fmi1 import FMICallException

    s = _Slave(fmus["odometer"], tmp_path / "odo", "odo")
    s.init()
    s.f.doStep(0.0, 1.0)
    with pytest.raises(FMICallException) as info:
        s.f.setReal([s.vr["sigma_mps"]], [-1.0])  # outside [0, 100]
    assert int(info.value.status) == 3
    s.f.terminate()
    s.f.freeInstance()
    s = _Slave(fmus["odometer"], tmp_path / "odo2", "odo2")
    s.init()
    with pytest.raises(FMICallException):
        s.f.setReal([s.vr["rate_hz"]], [5.0])  # fixed
    s.f.freeInstance()


def test_in_process_blocks_take_the_same_mid_run_changes():
    from sains.blocks.imu import Imu

    a = Imu("imu")
    a.set("errors_enabled", False)
    a.initialize(0.0)
    a.v["f_ic_c_mps2"][:] = [0.0, 0.0, 1.0]
    a.do_step(0.0, 0.1)
    assert np.any(a.value("dv_c_mps") != [0.0, 0.0, 0.1])
    a.set("noise_enabled", False)
    a.do_step(0.1, 0.1)
    assert np.array_equal(a.value("dv_c_mps"), [0.0, 0.0, 0.1])
    with pytest.raises(Exception) as info:
        a.set("accel_noise_mps2_per_rthz", -1.0)
    assert "allowed range" in str(info.value)
