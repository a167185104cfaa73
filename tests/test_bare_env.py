"""The FMUs and the exported SSP in a venv WITHOUT sains, holding only the FMUs' requirements.txt.

The venv (made with pip from the package index, kept under build/bare_env/<hash of the requirements>) must
not import sains.  In it: every standard FMU in the native C host (exit 0, the outputs of the project's
python), and the exported mars_mimu package (2 s) in libcosim and ecos hosted by the bare python (bit-identical
to our master's Jacobi run, every parameter read back) and in ecos's native program with SAINS_FMU_PYTHON
pointing at the bare python (its CSV equal to our run at its 6 decimals).  The checks are
``benchmarks/bare_env.py``'s; they take about 60 s with the venv made (about 45 s more the first time, with
network access to PyPI), hence slow.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _importable(module: str) -> bool:
    return subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, timeout=120).returncode == 0


@pytest.mark.slow
def test_a_venv_with_only_the_fmus_requirements_runs_every_fmu_and_the_ssp_like_orchestrate(tmp_path):
    if not shutil.which("gcc"):
        pytest.skip("gcc is needed to compile the native host")
    for module in ("libcosimpy.CosimExecution", "ecospy"):
        if not _importable(module):
            pytest.skip(f"{module} is not importable")
    spec = importlib.util.spec_from_file_location("bare_env", BENCH / "bare_env.py")
    bare_env = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bare_env)
    check = bare_env.run(duration_s=2.0, cached=True, tmp=tmp_path)
    names = [what for what, _, _ in check.rows]
    # every FMU and every master was reached (a check that never ran cannot pass)
    for fmu in ("vehicle", "imu", "star_sensor", "altimeter", "odometer", "ekf"):
        assert f"native C host, {fmu}: outputs = project python's" in names, names
    for master in ("libcosim", "ecos"):
        assert f"{master}: 14 outputs x 20 steps bit-identical to our Jacobi run" in names, names
    assert any(n.startswith("ecos program: CSV rows") for n in names), names
    assert check.ok, "\n" + check.table()
