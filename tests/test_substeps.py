"""Sub-steps: one communication step of n steps of ``step_size_s`` (the vehicle's sub-interval means,
the IMU's increments and the filter's mechanization exchanged as arrays) gives the results of n
single steps, bit for bit; ``[scenario] substeps = "auto"`` takes the most that keep every other
exchange on a communication point, and a number that does not is one line and exit 2."""

from __future__ import annotations

import subprocess
import sys
import tomllib

import numpy as np
import pytest

from orchestrator.run import ScenarioRun
from orchestrator.scenario import load_scenario, parse_scenario, run_substeps, step_multiples
from sains.errors import SainsInputError

TRAVERSE = """
[scenario]
name = "sub_traverse"
body = "mars"
imu_grade = "ln100s"
duration_s = 60.0
[ekf]
odometer_body_update = true
[vehicle]
terrain_slope_deg = 1.0
terrain_roughness_deg = 0.5
attitude_profile = "index"
index_angles_deg = [0.0, 90.0]
index_dwell_s = 2.0
index_rate_deg_s = 10.0
[[traverse.legs]]
stop_s = 12.0
index = true
[[traverse.legs]]
heading_deg = 60.0
speed_mps = 0.2
duration_s = 48.0
"""


def _table(scn, substeps: int) -> dict[str, np.ndarray]:
    run = ScenarioRun(scn, None, backend="inprocess", write=False, plot=False, substeps=substeps)
    run.start().advance()
    assert run.status.error is None, run.status.error
    return run.finish().table


def _assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    assert len(a["time_s"]) == len(b["time_s"]) > 10
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), k


@pytest.mark.parametrize("name, duration_s", [("mars_mimu", 60.0), ("moon_ln100s_indexed", 60.0)])
def test_ten_substeps_are_ten_steps_bit_for_bit(name, duration_s):
    """A stationary case (the paper's; truth = the filter's models) and an indexing one (the case
    turns, the world independent of the filter): every recorded column equal, not close."""
    scn = load_scenario(name).with_overrides(duration_s=duration_s)
    assert run_substeps(scn) == 10
    _assert_same(_table(scn, 1), _table(scn, 10))


def test_substeps_on_a_traverse_with_indexing_are_single_steps_bit_for_bit():
    """A rover that indexes, turns to its heading and drives on rough terrain: the truth's Gauss-Legendre
    step means, taken per sub-interval, and the odometer's body-velocity updates."""
    scn = parse_scenario(tomllib.loads(TRAVERSE), "sub_traverse", "test", TRAVERSE)
    assert run_substeps(scn) == 10
    a, b = _table(scn, 1), _table(scn, 10)
    assert a["distance_true_m"][-1] > 5.0  # it drove
    _assert_same(a, b)


def test_auto_takes_the_most_that_keep_every_exchange_on_a_communication_point():
    base = load_scenario("mars_mimu")
    assert run_substeps(base) == 10
    assert step_multiples(base, 10)["star_sensor"] == 2 and step_multiples(base, 10)["altimeter"] == 1
    assert run_substeps(base.with_overrides(duration_s=1000.5)) == 5  # the end at 1000.5 s
    assert run_substeps(base.with_overrides(record_interval_s=0.5)) == 5
    assert run_substeps(base.with_overrides(record_interval_s=0.3)) == 1  # 0.3 s: the 1 Hz altimeter is no multiple
    assert run_substeps(base, checkpoint_every_s=0.2) == 2
    assert run_substeps(base, single=True) == 1  # a paced run, a live rig, a sensor log: every step
    assert run_substeps(base.with_overrides(coupling="jacobi")) == 1  # an input a communication step late
    assert run_substeps(base.with_overrides(record_interval_s=0.1)) == 1


@pytest.mark.parametrize("scenario_lines, extra, where", [
    ("substeps = 10", "[altimeter]\nrate_hz = 3.0\n", "altimeter sample interval"),
    ("substeps = 10\nrecord_interval_s = 0.5", "", "scenario.record_interval_s"),  # 0.5 s: no multiple of 1 s
])
def test_a_substeps_number_that_moves_a_sample_is_one_line_exit_2(tmp_path, scenario_lines, extra, where):
    text = load_scenario("mars_mimu").text.replace('imu_grade = "mimu"', f'imu_grade = "mimu"\n{scenario_lines}')
    p = tmp_path / "s.toml"
    p.write_text(text + extra)
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", str(p), "--no-plot", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "scenario.substeps" in lines[0] and where in lines[0], r.stderr
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_substeps_is_a_whole_number():
    scn = load_scenario("mars_mimu")
    values = scn.as_dict()
    values["scenario"]["substeps"] = 2.5
    with pytest.raises(SainsInputError, match="whole number"):
        run_substeps(parse_scenario(values, "x", "test"))


@pytest.mark.parametrize("block, port", [("imu", "sub_count"), ("ekf", "imu_sub_count")])
@pytest.mark.parametrize("count", [-1, 11])
def test_a_sub_count_outside_the_arrays_is_an_error_naming_it(block, port, count):
    """The IMU and the filter take 0 (not connected) to SUB_MAX sub-intervals; a count the arrays cannot
    hold is an error naming the input, never a silent clamp that drops increments."""
    from sains.blocks import BLOCKS
    from sains.blocks.common import SUB_MAX

    assert SUB_MAX == 10
    b = BLOCKS[block]()
    b.initialize(0.0)
    b.set(port, count)
    with pytest.raises(SainsInputError, match=rf"input {port}={count}: allowed range is 0 to {SUB_MAX}"):
        b.do_step(0.0, 1.0)
