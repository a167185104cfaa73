"""The exported mars_mimu package in two third-party masters, libcosim and ecos, against our own master.

What the coupling order implies (and what is measured here, 30 s of mars_mimu, seed 1, step 0.1 s):

* libcosim and ecos couple Jacobi-style: every input is the previous step's output, and they step
  every component at the base step (they ignore our multi-rate step multiples).  Our blocks sample
  on their own clocks, so step multiples change nothing (asserted bit for bit below, both
  couplings).  Running the same FMUs, with the same inputs, in the same order of floating-point
  operations, libcosim and ecos must reproduce our master's Jacobi run exactly: measured
  **bit-identical** (0.0 difference in every filter output at every step), so that is asserted.
  The parameter set is read back from the running FMUs and compared with the file (110 values).
* Against our Gauss-Seidel run: under Jacobi the filter receives the IMU increments one step late
  and integrates them over the interval they report, measurements carry their own time tags, so
  the Jacobi estimates are the Gauss-Seidel ones one step later (compared by ``t_nav_s``, which
  must then agree exactly).  The one thing that is not delayed the same way is the IMU's *input*:
  under Jacobi the IMU integrates the vehicle truth of the previous step (its mid-point
  ``t - dt/2`` rather than ``t + dt/2``).  The stationary vehicle's truth changes only through the
  IAU rotation model (precession of the spin axis): 5e-16 m/s2 in f_y and 2e-18 rad/s in
  omega_x, omega_z per step.  That lag is the *whole* difference: Gauss-Seidel with the
  vehicle->IMU values delayed one step is bit-identical to Jacobi one step later, and with a
  uniformly rotating planet (constant truth) plain Gauss-Seidel is (both asserted).  The filter,
  converging from a 10 km initial error with km-sized corrections, maps the lag to
  micrometres: measured 2.2e-6 m in position (R*dlat, R*cos(lat)*dlon, dh) and 1.1e-12 relative
  in the sigmas over 30 s (8.1e-5 m and 1.8e-11 over the full 1000 s, libcosim).  Asserted:
  1e-5 m and 1e-11 relative (about 5x and 10x the measured values, for other CPUs' round-off);
  sigma_north is ~900 m at 30 s, so that is 1e-8 of a sigma.

Clock drift: ecos advances its clock by repeated addition (``t += dt``): 1.6e-13 s off at 30 s,
1.6e-10 s at 1000 s.  With the blocks' first clock tolerance (1e-9 of a sample, 1e-11 s at
100 Hz) one IMU sample slipped into the next step at t = 251.9 s (9 samples, then 11), and ecos
stopped matching bit for bit (0.15 m in position at 1000 s); the 1 Hz sensors slipped at 2305 s.
The blocks now count samples with a tolerance of 1e-6 of the sample interval
(``sains.blocks.periodic.CLOCK_TOL``); the two ``*_on_an_ecos_clock`` tests step the IMU and the
altimeter on ecos's exact clock for 260 s and 2400 s.  libcosim's clock is integer nanoseconds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from orchestrator.export import export_ssp
from orchestrator.master import InProcessComponent
from orchestrator.run import run_scenario
from orchestrator.scenario import COMPONENTS, load_scenario, parse_scenario
from orchestrator.third_party import ThirdPartyError, _check_parameters, run_master
from sains.blocks import BLOCKS
from sains.bodies import get_body
from sains.geodesy import radii_of_curvature

DURATION_S = 30.0
EKF = ("lat_rad", "lon_rad", "h_m", "sigma_north_m", "sigma_east_m", "sigma_up_m", "t_nav_s")
TRUTH = ("lat_true_rad", "lon_true_rad", "h_true_m", "q_lc_true[1]", "q_lc_true[2]", "q_lc_true[3]", "q_lc_true[4]")
#: Gauss-Seidel vs Jacobi one step later (see the module docstring): position in metres, sigmas relative
GS_POSITION_TOL_M = 1e-5
GS_SIGMA_RTOL = 1e-11


def _have(module: str) -> bool:
    """A master importable in a fresh interpreter (ecospy needs Debian's libtbb12)."""
    r = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True, timeout=120)
    return r.returncode == 0


needs_libcosim = pytest.mark.skipif(not _have("libcosimpy.CosimExecution"), reason="libcosimpy not importable")
needs_ecos = pytest.mark.skipif(not _have("ecospy"), reason="ecospy not importable (apt-get install libtbb12)")


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("mars_mimu").with_overrides(duration_s=DURATION_S)


@pytest.fixture(scope="module")
def package(scenario, tmp_path_factory):
    ssp, exp = export_ssp(scenario, tmp_path_factory.mktemp("export"))
    return ssp, json.loads(exp.read_text())


def _ours(scn, coupling: str, backend: str = "fmu", adapters_factory=None) -> dict[str, np.ndarray]:
    """Our master, every step recorded."""
    scn = scn.with_overrides(coupling=coupling, record_interval_s=scn["scenario"]["step_size_s"])
    return run_scenario(scn, None, backend=backend, write=False, plot=False, adapters_factory=adapters_factory).table


@pytest.fixture(scope="module")
def ours(scenario):
    """Our master on the same FMUs (FMU backend, default multi-rate step multiples)."""
    return {c: _ours(scenario, c) for c in ("jacobi", "gauss-seidel")}


@pytest.fixture(scope="module")
def libcosim_run(package):
    return run_master("libcosim", package[0])


@pytest.fixture(scope="module")
def ecos_run(package):
    return run_master("ecos", package[0])


def _check_bit_identical_to_jacobi(run, jac, experiment):
    n = experiment["n_steps"]
    assert run.n_steps == n == len(jac["time_s"]) - 1
    assert run.parameter_set == experiment["parameter_set"] == "mars_mimu"
    assert run.parameters_checked >= 100  # every bound parameter read back and equal to the file
    # our row k+1 and the master's sample k are both "after step k+1"
    np.testing.assert_allclose(run.time_s, jac["time_s"][1:], rtol=0, atol=1e-9)
    # precondition of bit-identity: the IMU sampled at the same instants (10 samples every step)
    np.testing.assert_array_equal(run["imu.dt_imu_s"], np.full(n, 0.1))
    for name in EKF:
        np.testing.assert_array_equal(run[f"ekf.{name}"], jac[name][1:], err_msg=f"{run.master} ekf.{name}")
    for name in TRUTH:
        np.testing.assert_array_equal(run[f"vehicle.{name}"], jac[name][1:], err_msg=f"{run.master} {name}")


@needs_libcosim
def test_libcosim_reproduces_our_jacobi_run_bit_for_bit(libcosim_run, ours, package):
    _check_bit_identical_to_jacobi(libcosim_run, ours["jacobi"], package[1])
    # libcosim's clock is integer nanoseconds
    np.testing.assert_array_equal(np.round(libcosim_run.time_s * 1e9), 1e8 * np.arange(1, package[1]["n_steps"] + 1))


@needs_ecos
def test_ecos_reproduces_our_jacobi_run_bit_for_bit(ecos_run, ours, package):
    _check_bit_identical_to_jacobi(ecos_run, ours["jacobi"], package[1])


def _check_gauss_seidel_one_step_earlier(run, gs):
    # the Jacobi estimate after step k+1 is the Gauss-Seidel estimate after step k: same filter time
    np.testing.assert_array_equal(run["ekf.t_nav_s"], gs["t_nav_s"][:-1])
    rm, rp = radii_of_curvature(get_body("mars"), 0.0)
    lat = gs["lat_true_rad"][:-1]
    d_north = np.abs(run["ekf.lat_rad"] - gs["lat_rad"][:-1]) * (rm + gs["h_true_m"][:-1])
    d_east = np.abs(run["ekf.lon_rad"] - gs["lon_rad"][:-1]) * (rp + gs["h_true_m"][:-1]) * np.cos(lat)
    d_up = np.abs(run["ekf.h_m"] - gs["h_m"][:-1])
    assert max(d_north.max(), d_east.max(), d_up.max()) < GS_POSITION_TOL_M
    for name in ("sigma_north_m", "sigma_east_m", "sigma_up_m"):
        np.testing.assert_allclose(run[f"ekf.{name}"], gs[name][:-1], rtol=GS_SIGMA_RTOL, atol=0)


@needs_libcosim
def test_a_plain_fmpy_host_reproduces_our_jacobi_run_bit_for_bit(package, ours):
    """benchmarks/fmpy_multi_host.py --ssp, a host written with fmpy alone (no sains in its process):
    it applies the package's parameter set, copies every connection after each step and steps all six
    FMUs at 0.1 s. At the end it prints each component's first three Real outputs; the filter's are
    its position estimate, which must be our Jacobi run's, bit for bit (as for libcosim and ecos)."""
    import io
    import zipfile
    from pathlib import Path

    from fmpy import read_model_description

    ssp, experiment = package
    host = Path(__file__).resolve().parents[1] / "benchmarks" / "fmpy_multi_host.py"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, str(host), "--ssp", str(ssp), "--steps", str(experiment["n_steps"])],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    printed = {name: json.loads(values) for name, values in (line.split(" ", 1) for line in r.stdout.splitlines())}
    assert sorted(printed) == sorted(COMPONENTS)
    with zipfile.ZipFile(ssp) as z:
        md = read_model_description(io.BytesIO(z.read("resources/ekf.fmu")))
    names = [v.name for v in md.modelVariables if v.type == "Real" and v.causality == "output"][:3]
    assert names == ["lat_rad", "lon_rad", "h_m"]
    jac = ours["jacobi"]
    assert printed["ekf"] == [float(jac[n][-1]) for n in names]
    # and the bad input of that host: one line, exit 2
    r = subprocess.run([sys.executable, str(host), "--ssp", str(ssp) + ".missing"], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].endswith("no such file or directory"), r.stderr


def test_libcosim_is_our_gauss_seidel_run_one_step_later(libcosim_run, ours):
    _check_gauss_seidel_one_step_earlier(libcosim_run, ours["gauss-seidel"])


@needs_ecos
def test_ecos_is_our_gauss_seidel_run_one_step_later(ecos_run, ours):
    _check_gauss_seidel_one_step_earlier(ecos_run, ours["gauss-seidel"])


def _lagged_vehicle_factory(system):
    """In-process adapters; the vehicle's specific force and rate reach the IMU one step late."""
    lagged = [f"f_ic_c_mps2[{i}]" for i in (1, 2, 3)] + [f"omega_ic_c_radps[{i}]" for i in (1, 2, 3)]

    class LaggedVehicle(InProcessComponent):
        previous: np.ndarray | None = None

        def get(self, kind, refs):
            values = super().get(kind, refs).copy()
            slots = [self.block.layout().by_name[n].slot for n in lagged]
            if kind != "r" or not np.isin(slots, refs).all():
                return values  # not the master's fetch of the connected outputs (e.g. the recorder)
            current = values.copy()
            if self.previous is not None:
                mask = np.isin(refs, slots)
                values[mask] = self.previous[mask]
            self.previous = current
            return values

    return {c.name: (LaggedVehicle if c.name == "vehicle" else InProcessComponent)(c.name, BLOCKS[c.name])
            for c in system.components}


def _assert_one_step_later(jac, gs):
    for name in EKF:
        np.testing.assert_array_equal(jac[name][1:], gs[name][:-1], err_msg=name)


def test_jacobi_is_gauss_seidel_with_the_imu_truth_one_step_late(scenario):
    """The whole Gauss-Seidel/Jacobi difference is the one-step lag of the IMU's truth input."""
    jac = _ours(scenario, "jacobi", backend="inprocess")
    gs_lagged = _ours(scenario, "gauss-seidel", backend="inprocess", adapters_factory=_lagged_vehicle_factory)
    _assert_one_step_later(jac, gs_lagged)
    gs = _ours(scenario, "gauss-seidel", backend="inprocess")
    assert not np.array_equal(jac["lat_rad"][1:], gs["lat_rad"][:-1])  # the lag does matter, at round-off level


def test_with_a_constant_truth_jacobi_is_gauss_seidel_one_step_later(scenario):
    d = scenario.as_dict()
    d["vehicle"]["rotation"] = "uniform"  # the planet turns at its mean rate: f and omega constant in the case
    scn = parse_scenario(d, scenario.name, scenario.source)
    _assert_one_step_later(_ours(scn, "jacobi", backend="inprocess"), _ours(scn, "gauss-seidel", backend="inprocess"))


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_step_multiples_change_nothing(scenario, coupling):
    """Our blocks sample on their own clocks: every component at the base step (as libcosim and ecos
    step them) gives the same results as the multi-rate default (star camera every 20 steps ...)."""
    d = scenario.as_dict()
    d["step_multiple"] = {c: 1 for c in COMPONENTS}
    base = parse_scenario(d, scenario.name, scenario.source)
    from orchestrator.scenario import step_multiples
    assert step_multiples(scenario)["star_sensor"] == 20 and set(step_multiples(base).values()) == {1}
    a = _ours(scenario, coupling, backend="inprocess")
    b = _ours(base, coupling, backend="inprocess")
    for name in EKF + TRUTH:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_parameter_check_reports_a_value_that_was_not_applied():
    expected = {"ekf": {"seed": ("Integer", 480482724), "body": ("String", "mars"), "h0_m": ("Real", 0.0)}}
    assert _check_parameters("m", expected, {"ekf": {"seed": 480482724, "body": "mars", "h0_m": 0.0}}) == 3
    with pytest.raises(ThirdPartyError, match=r"1 of 3 parameters differ; first: ekf.seed = 1"):
        _check_parameters("m", expected, {"ekf": {"seed": 1, "body": "mars", "h0_m": 0.0}})


@needs_ecos
def test_ecos_ignoring_a_wrong_parameter_set_name_is_caught(package):
    """ecos runs on the FMUs' defaults when init() gets a name it does not know: the read-back says so."""
    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from orchestrator.third_party import DEFAULT_VARIABLES, ThirdPartyError, _ecos, _expected_parameters\n"
        "ssp = Path(sys.argv[1])\n"
        "expected, name = _expected_parameters(ssp, 'mars_mimu')\n"
        "try:\n"
        "    _ecos(ssp, 0.1, 1, DEFAULT_VARIABLES, expected, 'not_' + name)\n"
        "except ThirdPartyError as exc:\n"
        "    print(exc)\n"
        "    sys.exit(0)\n"
        "sys.exit(1)\n")
    r = subprocess.run([sys.executable, "-c", code, str(package[0])], capture_output=True, text=True, timeout=300,
                       env=_env_with_private_tmp(package[0].parent))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "ecos did not apply the parameter set" in r.stdout


def _env_with_private_tmp(parent):
    import os
    tmp = parent / "tmp"
    tmp.mkdir(exist_ok=True)
    return dict(os.environ, TMPDIR=str(tmp))


def test_unknown_parameter_set_and_master_are_refused(package):
    from sains.errors import SainsInputError
    with pytest.raises(SainsInputError, match="parameter set"):
        run_master("ecos", package[0], n_steps=1, parameter_set="nope")
    with pytest.raises(SainsInputError, match="master"):
        run_master("fmpy", package[0])
    with pytest.raises(SainsInputError, match="does not exist"):
        run_master("libcosim", package[0].with_name("missing.ssp"))
    not_ssp = package[0].with_name("not.ssp")
    not_ssp.write_text("hello")
    with pytest.raises(SainsInputError, match="is not an SSP package"):
        run_master("libcosim", not_ssp, n_steps=1, step_size_s=0.1)


@needs_ecos
def test_ecos_native_program_runs_the_fmus_with_no_python_preloaded(package, tmp_path):
    """ecos's own program (no Python inside): the FMUs start their own interpreter (fmus/shim), so it
    runs them with libpython preloaded (native_host_env) and just as well without."""
    import shutil
    from pathlib import Path

    import ecospy

    from orchestrator.third_party import native_host_env

    exe = tmp_path / "ecos"
    shutil.copyfile(Path(ecospy.__file__).parent / "binaries" / "ecos", exe)  # the wheel ships it without +x
    exe.chmod(0o755)
    # (ecos 0.7.2's program dies of SIGFPE for a stop time below 1 s, and of SIGSEGV at times in parallel mode)
    cmd = [str(exe), "simulate", "--path", str(package[0]), "--stepSize", "0.1", "--stopTime", "1",
           "--parameterSet", "mars_mimu", "--noParallel", "--noCsv", "-l", "warn"]
    try:
        env = native_host_env(_env_with_private_tmp(tmp_path))
    except ThirdPartyError as exc:  # a Python without a shared libpython cannot be embedded at all
        pytest.skip(str(exc))
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    plain = {k: v for k, v in env.items() if k not in ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH")}
    r = subprocess.run(cmd, env=plain, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0 and "undefined symbol" not in r.stderr, r.stderr[-2000:]


def _ecos_clock(n_steps: int, dt: float = 0.1):
    """The communication points ecos passes to doStep: it advances its clock by repeated addition."""
    t = 0.0
    for _ in range(n_steps):
        yield t
        t += dt


def _block(name: str, scenario):
    from orchestrator.scenario import resolve

    b = BLOCKS[name](name)
    for k, v in resolve(scenario)[name].items():
        b.set(k, v)
    b.initialize(0.0)
    return b


def test_imu_takes_ten_samples_every_step_on_an_ecos_clock(scenario):
    imu = _block("imu", scenario)
    counts = []
    for t in _ecos_clock(2600):
        imu.do_step(t, 0.1)
        counts.append(imu.value("imu_sample_count"))
    assert counts == [10] * 2600


def test_altimeter_samples_once_a_second_on_an_ecos_clock(scenario):
    alt = _block("altimeter", scenario)
    counts = []
    for k, t in enumerate(_ecos_clock(24000)):
        alt.do_step(t, 0.1)
        if k % 10 == 9:
            counts.append(alt.value("h_count"))
    assert counts == list(range(1, 2401))
