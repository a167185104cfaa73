"""The block interface: declarations, validation, and state that round-trips bit for bit."""

from __future__ import annotations

import pickle
import re

import numpy as np
import pytest

from orchestrator.master import InProcessComponent, Master
from orchestrator.scenario import load_scenario
from orchestrator.run import build_system
from sains.block import Block
from sains.blocks import BLOCKS
from sains.errors import SainsInputError

NAME = re.compile(r"^[a-z][a-z0-9_]*(\[\d+(,\d+)?\])?$")


@pytest.mark.parametrize("name, cls", BLOCKS.items())
def test_declarations(name, cls):
    assert cls.NAME == name and cls.DESCRIPTION
    names = [s.name for s in cls.scalars()]
    assert len(names) == len(set(names))
    for s in cls.scalars():
        assert NAME.match(s.name), s.name
        assert s.port.description, s.name
        assert s.port.causality in ("parameter", "input", "output")
        if s.port.causality == "parameter":
            assert s.port.fmi_variability in ("fixed", "tunable")
        elif s.port.type != "Real":
            assert s.port.fmi_variability == "discrete"
        if s.port.type == "Real":
            assert s.port.unit, s.name  # every Real carries a unit ("1" when dimensionless)


def test_vector_ports_use_fmi_structured_names():
    names = {s.name for s in BLOCKS["star_sensor"].scalars()}
    assert {"s_c[1,1]", "s_c[10,3]", "star_hip[1]", "star_valid[10]", "q_lc_true[4]"} <= names
    assert {"f_ic_c_mps2[1]", "f_ic_c_mps2[3]"} <= {s.name for s in BLOCKS["imu"].scalars()}


@pytest.mark.parametrize("block, param, value, allowed", [
    ("imu", "accel_bias_sigma_mps2", -1e-3, "allowed range"),
    ("imu", "sample_rate_hz", float("nan"), "finite"),
    ("altimeter", "sigma_m", -1.0, "allowed range"),
    ("star_sensor", "fov_half_angle_rad", 3.0, "allowed range"),
    ("ekf", "gravity_field", "egm96", "allowed values"),
    ("vehicle", "lat_rad", 2.0, "allowed range"),
    ("vehicle", "body", "venus", "allowed values"),
    ("ekf", "epoch_utc", "yesterday", "ISO 8601"),
])
def test_parameters_are_checked_at_initialisation(block, param, value, allowed):
    b = BLOCKS[block]()
    b.set(param, value)
    with pytest.raises(SainsInputError) as exc:
        b.initialize(0.0)
    msg = str(exc.value)
    assert msg.startswith(f"{block}.{param}=") and allowed in msg and "\n" not in msg


def test_fixed_parameters_cannot_change_after_initialisation():
    b = BLOCKS["altimeter"]()
    b.initialize(0.0)
    with pytest.raises(SainsInputError, match="fixed parameter"):
        b.set("rate_hz", 2.0)
    b.set("sigma_m", 2.0)  # tunable (issue 11): taken mid-run
    assert b.value("sigma_m") == 2.0


def _system(duration_s=30.0):
    scn = load_scenario("mars_mimu").with_overrides(duration_s=duration_s)
    system = build_system(scn)
    adapters = {c.name: InProcessComponent(c.name, BLOCKS[c.name]) for c in system.components}
    m = Master(system, adapters, scn["scenario"]["step_size_s"])
    m.initialize(0.0)
    return m, adapters


def test_state_round_trip_continues_bit_for_bit():
    """Snapshot every block at 10 s; a fresh system restored from it ends like the uninterrupted one."""
    m1, a1 = _system()
    m1.run(100)
    snap = pickle.dumps(m1.get_state())
    m1.run(200)
    m2, a2 = _system()
    m2.set_state(pickle.loads(snap))
    m2.run(200)
    for name in BLOCKS:
        np.testing.assert_array_equal(a1[name].block.r, a2[name].block.r, err_msg=name)
        np.testing.assert_array_equal(a1[name].block.i, a2[name].block.i, err_msg=name)
    st = a2["ekf"].block.get_state()["internal"]["filter"]
    assert np.array_equal(st["P"], a1["ekf"].block.get_state()["internal"]["filter"]["P"])


def test_state_of_another_block_is_refused():
    a, b = BLOCKS["imu"](), BLOCKS["altimeter"]()
    a.initialize(0.0)
    with pytest.raises(SainsInputError, match="must be a state of a Altimeter block"):
        b.set_state(a.get_state())


def test_base_class_is_abstract():
    class Empty(Block):
        NAME = "empty"
    with pytest.raises(NotImplementedError):
        Empty().initialize(0.0)
