"""The ``sains`` command: outputs with units in their keys, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sains.cli", *args], capture_output=True, text=True, timeout=120)


def test_almanac_json_and_table():
    r = run("almanac", "--body", "mars", "--utc", "2030-01-01T00:00:00", "--lat-deg", "4.5", "--lon-deg", "137.4",
            "--mag-max", "2", "--json")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert len(rows) > 5
    for row in rows:
        assert set(row) >= {"hip", "mag", "s_pf", "azimuth_deg", "elevation_deg"}
        assert abs(np.linalg.norm(row["s_pf"]) - 1.0) < 1e-12
        assert row["elevation_deg"] > 0.0 and row["mag"] <= 2.0
    r = run("almanac", "--body", "mars", "--utc", "2030-01-01T00:00:00", "--lat-deg", "4.5", "--lon-deg", "137.4",
            "--mag-max", "2")
    assert r.returncode == 0 and "IAU 2000" in r.stdout and "HIP" in r.stdout


def test_almanac_hip_selection_includes_stars_below_the_horizon():
    args = ["almanac", "--body", "moon", "--utc", "2030-01-01T00:00:00", "--lat-deg", "0", "--lon-deg", "0", "--json"]
    r = run(*args, "--hip", "32349", "--hip", "30438", "--hip", "71683")
    rows = json.loads(r.stdout)
    assert [row["hip"] for row in rows] == [32349, 30438, 71683]
    visible = run(*args, "--mag-max", "1.5")
    seen = {row["hip"] for row in json.loads(visible.stdout)}
    below = [row for row in rows if row["hip"] not in seen]
    assert all(row["elevation_deg"] < 0 for row in below)


def test_gravity_and_frames_json():
    r = run("gravity", "--body", "mars", "--lat-deg", "0", "--lon-deg", "0", "--h-m", "0", "--degree", "5", "--json")
    g = json.loads(r.stdout)
    assert set(g) >= {"gravity_l_mps2", "magnitude_mps2", "deflection_north_arcsec", "deflection_east_arcsec"}
    assert 3.70 < g["magnitude_mps2"] < 3.72
    r = run("frames", "--body", "moon", "--utc", "2030-01-01T00:00:00", "--json")
    f = json.loads(r.stdout)
    m = np.array(f["mat_pf_j2000"])
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-14)
    assert "IAU 2000" in f["rotation_model"] and {"pole_ra_deg", "pole_dec_deg", "w_deg"} <= set(f)


@pytest.mark.parametrize("args, field", [
    (["almanac", "--body", "venus", "--utc", "2030-01-01", "--lat-deg", "0", "--lon-deg", "0"], "body="),
    (["almanac", "--body", "mars", "--utc", "2030-01-01", "--lat-deg", "91", "--lon-deg", "0"], "lat-deg="),
    (["almanac", "--body", "mars", "--utc", "2030-01-32T00:00", "--lat-deg", "0", "--lon-deg", "0"], "utc="),
    (["almanac", "--body", "mars", "--utc", "2030-01-01", "--lat-deg", "0", "--lon-deg", "0", "--hip", "999999"],
     "hip=999999"),
    (["gravity", "--body", "mars", "--lat-deg", "0", "--lon-deg", "0", "--degree", "121"], "degree=121"),
    (["gravity", "--body", "moon", "--lat-deg", "0", "--lon-deg", "0", "--degree", "21"], "degree=21"),
    (["frames", "--body", "mars", "--utc", "2030-01-01", "--pck", "/no/such.tpc"], "kernel file="),
])
def test_bad_input_is_one_line_exit_2(args, field):
    r = run(*args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and field in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_malformed_kernel_and_gravity_files(tmp_path):
    bad_pck = tmp_path / "bad.tpc"
    bad_pck.write_text("\\begindata\nBODY499_POLE_RA = ( 317.68 -0.1061\n")
    r = run("frames", "--body", "mars", "--utc", "2030-01-01", "--pck", str(bad_pck))
    assert r.returncode == 2 and "malformed" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    bad_grav = tmp_path / "bad.tab"
    bad_grav.write_text("3396.0, 42828.37, 0.0, 2, 2, 1, 0.0, 0.0\n2, 0, abc, 0.0, 0.0, 0.0\n")
    r = run("gravity", "--body", "mars", "--lat-deg", "0", "--lon-deg", "0", "--field", str(bad_grav))
    assert r.returncode == 2 and "bad.tab" in r.stderr and len(r.stderr.strip().splitlines()) == 1
