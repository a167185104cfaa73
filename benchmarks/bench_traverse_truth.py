"""What the traverse truth costs: the vehicle block's time within a whole run, and a hash of its outputs.

    python benchmarks/bench_traverse_truth.py [--scenario mars_traverse_ln100s] [--duration-s 3000]
        [--baseline DIR] [--repeats 1]

Runs the scenario in-process with the vehicle block's ``step`` timed (perf_counter around each
call) and prints the whole run's wall time, the vehicle's share, and the SHA-256 of every vehicle
output at every step (IMU truth, position, velocity, attitude, astronomic position, distance).
With ``--baseline DIR`` (another source tree, e.g. ``git archive`` of an older commit) the same
measurement runs there too, in a subprocess, interleaved with this tree's, and the two hashes must
agree (the speed work changes no bit of the truth).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time

OUTPUTS = ("f_ic_c_mps2", "omega_ic_c_radps", "lat_true_rad", "lon_true_rad", "h_true_m", "v_true_l_mps",
           "q_lc_true", "astro_lat_true_rad", "astro_lon_true_rad", "distance_true_m")


def measure(scenario: str, duration_s: float) -> dict:
    """One run in this process: wall time, vehicle time, hash of the vehicle's outputs."""
    import sains.blocks.vehicle as vehicle_module
    from orchestrator.run import run_scenario
    from orchestrator.scenario import load_scenario

    spent, digest = [0.0], hashlib.sha256()
    step = vehicle_module.Vehicle.step

    def timed(self, t_s, dt_s):
        t0 = time.perf_counter()
        step(self, t_s, dt_s)
        spent[0] += time.perf_counter() - t0
        for name in OUTPUTS:
            digest.update(self.out(name).tobytes())

    vehicle_module.Vehicle.step = timed
    try:
        t0 = time.perf_counter()
        run_scenario(load_scenario(scenario).with_overrides(duration_s=duration_s), None, backend="inprocess",
                     write=False, plot=False)
        wall = time.perf_counter() - t0
    finally:
        vehicle_module.Vehicle.step = step
    return {"wall_s": wall, "vehicle_s": spent[0], "sha256": digest.hexdigest()}


def in_tree(tree: str, scenario: str, duration_s: float) -> dict:
    """:func:`measure` in a subprocess with ``tree`` first on the path."""
    code = (f"import json, sys; sys.path.insert(0, {tree!r}); sys.path.insert(1, {os.path.dirname(__file__)!r}); "
            f"import bench_traverse_truth as b; print(json.dumps(b.measure({scenario!r}, {duration_s!r})))")
    env = {**os.environ, "PYTHONPATH": tree}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tree, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="mars_traverse_ln100s")
    ap.add_argument("--duration-s", type=float, default=3000.0)
    ap.add_argument("--baseline", default=None, help="another source tree to compare with")
    ap.add_argument("--repeats", type=int, default=1)
    a = ap.parse_args()
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    trees = {"this tree": here, **({"baseline": os.path.abspath(a.baseline)} if a.baseline else {})}
    res = {k: [] for k in trees}
    for _ in range(a.repeats):
        for k, tree in trees.items():
            res[k].append(in_tree(tree, a.scenario, a.duration_s))
    print(f"{a.scenario}, {a.duration_s:g} s simulated, in-process, median of {a.repeats}; "
          f"load average {os.getloadavg()[0]:.2f}")
    for k, rows in res.items():
        wall = statistics.median(r["wall_s"] for r in rows)
        veh = statistics.median(r["vehicle_s"] for r in rows)
        print(f"  {k:9s}: run {wall:6.1f} s (real-time factor {a.duration_s / wall:5.0f}), vehicle {veh:6.1f} s, "
              f"truth sha256 {rows[0]['sha256'][:16]}")
    if a.baseline:
        same = {r["sha256"] for rows in res.values() for r in rows}
        b, t = (statistics.median(r["vehicle_s"] for r in res[k]) for k in ("baseline", "this tree"))
        print(f"  vehicle speed-up {b / t:.2f}x; truth outputs {'identical' if len(same) == 1 else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
