"""Which instrument errors each indexing pattern makes observable (issue 10).

    python benchmarks/observability.py [--duration-s 3600] [--base mars_ln100s_indexed]

Runs the base scenario (in-process) with each attitude pattern below and prints, as a Markdown
table, the filter's 1-sigma of the accelerometer and gyro biases, scale factors and
non-orthogonalities, and the star camera's (its bias is the camera-to-IMU misalignment: the camera
rides the turntable with the IMU), before (the prior, eq. 25) and at the end of the run.  Biases and scale
factors per axis (x/y/z), non-orthogonalities as the largest of the six.  The patterns:

* static: the case at rest (the paper's);
* carousel: continuous rotation about the case z axis (vertical) at 1 deg/s;
* index 2: 0/180 deg about the vertical, 300 s dwells, 5 deg/s turns;
* index 4: 0/90/180/270 deg about the vertical (the _indexed scenarios);
* tilted index 4: the same about a turntable axis tilted 45 deg from the vertical (in the x-z plane).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from orchestrator.master import terminating
from orchestrator.run import ScenarioRun
from orchestrator.scenario import load_scenario, parse_scenario
from sains.constants import ARCSEC
from sains.ekf import IDX

PATTERNS = {
    "static": {"attitude_profile": "static"},
    "carousel": {"attitude_profile": "rotate", "profile_rate_deg_s": 1.0},
    "index 2": {"attitude_profile": "index", "index_angles_deg": [0.0, 180.0]},
    "index 4": {"attitude_profile": "index", "index_angles_deg": [0.0, 90.0, 180.0, 270.0]},
    "tilted index 4": {"attitude_profile": "index", "index_angles_deg": [0.0, 90.0, 180.0, 270.0],
                       "profile_axis_c": [math.sqrt(0.5), 0.0, math.sqrt(0.5)]},
}
#: (state, unit factor from SI, unit)
GROUPS = (("ba", 1e6 / 9.80665, "ug"), ("bg", 3600.0 * 180.0 / math.pi, "deg/h"), ("xa", 1e6, "ppm"),
          ("xg", 1e6, "ppm"), ("na", 1.0 / ARCSEC, "arcsec"), ("ng", 1.0 / ARCSEC, "arcsec"),
          # the star camera rides the turntable with the IMU: its bias (a unit-vector bias, i.e. a small
          # angle) is the camera-to-IMU misalignment
          ("bs", 1.0 / ARCSEC, "arcsec"), ("xs", 1e6, "ppm"), ("ns", 1.0 / ARCSEC, "arcsec"))


def final_sigmas(scn) -> tuple[np.ndarray, np.ndarray, dict]:
    run = ScenarioRun(scn, None, "inprocess", False, None, None, False, False, None, False, None)
    with terminating(run.adapters):
        run.start()
        f = run.master.adapters["ekf"].block.filter
        prior = f.sigmas().copy()
        run.advance()
        post = f.sigmas().copy()
        res = run.finish()
    return prior, post, res.summary["final"]


def fmt(sig: np.ndarray, key: str, k: float) -> str:
    v = sig[IDX[key]] * k
    if len(v) == 3:
        return "/".join(f"{x:.3g}" for x in v)
    return f"{v.max():.3g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration-s", type=float, default=3600.0)
    ap.add_argument("--base", default="mars_ln100s_indexed")
    a = ap.parse_args()
    base = load_scenario(a.base)
    cols, prior, finals = {}, None, {}
    for name, veh in PATTERNS.items():
        data = base.as_dict()
        data["scenario"]["duration_s"] = a.duration_s
        v = {k: x for k, x in data.get("vehicle", {}).items() if not k.startswith(("index_angles", "profile"))}
        v.update(veh)
        if veh["attitude_profile"] != "index":
            v = {k: x for k, x in v.items() if not k.startswith("index_")}
        data["vehicle"] = v
        data = {k: x for k, x in data.items() if x or k == "scenario"}
        scn = parse_scenario(data, f"{a.base}_{name.replace(' ', '_')}", base.source)
        prior, cols[name], finals[name] = final_sigmas(scn)
    head = "| state | unit | prior | " + " | ".join(cols) + " |"
    print(f"{a.base}, {a.duration_s:g} s, seed {base.seed}: filter 1-sigma at the end of the run")
    print(head)
    print("|" + "---|" * (3 + len(cols)))
    for key, k, unit in GROUPS:
        print(f"| {key} | {unit} | {fmt(prior, key, k)} | " + " | ".join(fmt(c, key, k) for c in cols.values()) + " |")
    print("| sigma_H | m | - | " + " | ".join(f"{f['sigma_horizontal_m']:.1f}" for f in finals.values()) + " |")
    print("| error_H | m | - | " + " | ".join(f"{f['error_horizontal_m']:.1f}" for f in finals.values()) + " |")


if __name__ == "__main__":
    main()
