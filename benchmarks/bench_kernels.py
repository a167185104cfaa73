"""The filter's covariance kernels against their textbook forms: time per call and the change they make.

    python benchmarks/bench_kernels.py [--scenario mars_mimu] [--duration-s 1000] [--repeat 2000]

* time update: :func:`sains.ekf.propagate_blocked` (``Phi`` has identity rows for the 42
  constant states) against ``Phi P Phi^T + (Phi Q Phi^T + Q) dt / 2`` with the full 51 x 51 ``Phi``;
* measurement update: the filter's Joseph form (``sains.ekf._joseph_in_order``, expanded, its sums in
  one order) against the product form
  ``(I - K H) P (I - K H)^T + K R K^T``.

Both are timed side by side on a covariance, Jacobian and star measurement taken from a
real run (the EKF block after ``--warm-s`` of the scenario, in-process), interleaved, median
of ``--repeat`` calls.  Then the whole scenario is run three times in one process, with the
textbook forms patched in (``propagate_blocked``, and the Joseph form the updates take,
``sains.ekf._joseph_in_order``), with a pure reassociation of the textbook form (``Phi (P Phi^T)``
for ``(Phi P) Phi^T``: the size of a rounding-level reordering in this filter) and with the
filter's own forms, and the largest differences of the position errors (m) and of the sigmas
(relative) are printed.  The three runs take the Python forms, the compiled kernels switched off
(sains/native transcribes the filter's forms: the textbook ones patched in would not be used).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import sains.ekf as E
from sains import native
from orchestrator.run import ScenarioRun
from orchestrator.scenario import load_scenario

N = E.N_ERR


def propagate_full(P, phi_top, qc, dt, reassociate=False):
    phi = np.eye(N)
    phi[:E.N_DYN] = phi_top
    phi_q = phi * qc
    Qd = 0.5 * (phi_q @ phi.T + np.diag(qc)) * dt
    Pn = (phi @ (P @ phi.T) if reassociate else phi @ P @ phi.T) + Qd
    return 0.5 * (Pn + Pn.T)


def joseph_product(P, K, H, R):
    IKH = np.eye(N) - K @ H
    Pn = IKH @ P @ IKH.T + K @ R @ K.T
    return 0.5 * (Pn + Pn.T)


def median_us(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1e6


#: the compiled kernels that stand in for the forms whole_run patches (off in its runs)
_COMPILED = ("UPDATE_SMALL", "UPDATE_STARS", "PROPAGATE")


def whole_run(scn, variant):
    saved = (E._joseph_in_order, E.propagate_blocked)
    kernels = {k: getattr(native, k) for k in _COMPILED}
    try:
        for k in _COMPILED:
            setattr(native, k, None)
        if variant in ("textbook", "reassociated"):
            E._joseph_in_order = lambda P, K, H, R, PHt, S: joseph_product(P, K, H, R)
            E.propagate_blocked = (propagate_full if variant == "textbook"
                                   else lambda P, t, q, dt: propagate_full(P, t, q, dt, True))
        run = ScenarioRun(scn, None, "inprocess", plot=False, write=False)
        run.start().advance()
        t = run.finish().table
        return t
    finally:
        E._joseph_in_order, E.propagate_blocked = saved
        for k, f in kernels.items():
            setattr(native, k, f)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="mars_mimu")
    ap.add_argument("--duration-s", type=float, default=1000.0)
    ap.add_argument("--warm-s", type=float, default=100.0)
    ap.add_argument("--repeat", type=int, default=2000)
    a = ap.parse_args()
    scn = load_scenario(a.scenario)
    run = ScenarioRun(scn.with_overrides(duration_s=a.warm_s), None, "inprocess", plot=False, write=False)
    run.start().advance()
    f = run.adapters["ekf"].block.filter
    run.finish()
    P = f.P.copy()
    F = E.error_jacobian(f.body, f.gravity, f.nav, f.sens, f._last_f_meas, f._last_omega_meas)
    dt = f.cfg.cov_dt_s
    phi_top = E.transition_rows(F, dt)
    s_m = f.star_directions_pf(f.t_nav_s, E.geodetic_to_pf(f.body, f.nav.lat_rad, f.nav.lon_rad, f.nav.h_m),
                               [32349])[0]  # Sirius
    _, H = E.star_prediction(f.nav, f.sens, s_m)
    R = f._r_star * np.eye(3)
    PHt = P @ H.T
    S = H @ PHt + R
    K = PHt @ np.linalg.inv(S)
    K[E.CONSIDER] = 0.0
    load0 = os.getloadavg()[0]
    t = {k: [] for k in ("prop_full", "prop_blocked", "jos_prod", "jos_exp", "jacobian")}
    for _ in range(5):  # interleaved rounds
        t["prop_full"].append(median_us(lambda: propagate_full(P, phi_top, f._qc_diag, dt), a.repeat // 5))
        t["prop_blocked"].append(median_us(lambda: E.propagate_blocked(P, phi_top, f._qc_diag, dt), a.repeat // 5))
        t["jos_prod"].append(median_us(lambda: joseph_product(P, K, H, R), a.repeat // 5))
        t["jos_exp"].append(median_us(lambda: E._joseph_in_order(P, K, H, R, PHt, S), a.repeat // 5))
        t["jacobian"].append(median_us(lambda: E.error_jacobian(f.body, f.gravity, f.nav, f.sens, f._last_f_meas,
                                                                f._last_omega_meas), a.repeat // 20))
    m = {k: statistics.median(v) for k, v in t.items()}
    d_prop = np.max(np.abs(propagate_full(P, phi_top, f._qc_diag, dt) - E.propagate_blocked(P, phi_top, f._qc_diag, dt))
                    / np.sqrt(np.outer(np.diag(P), np.diag(P))).clip(1e-300))
    d_jos = np.max(np.abs(joseph_product(P, K, H, R) - E._joseph_in_order(P, K, H, R, PHt, S))
                   / np.sqrt(np.outer(np.diag(P), np.diag(P))).clip(1e-300))
    print(f"{a.scenario}: kernels on the EKF's state after {a.warm_s:g} s; {os.cpu_count()} cores, "
          f"load average {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    print(f"  time update   textbook {m['prop_full']:7.1f} us  blocked  {m['prop_blocked']:7.1f} us  "
          f"({m['prop_full'] / m['prop_blocked']:.1f}x); max |dP| / sqrt(P_ii P_jj) = {d_prop:.1e}")
    print(f"  star update   product  {m['jos_prod']:7.1f} us  expanded {m['jos_exp']:7.1f} us  "
          f"({m['jos_prod'] / m['jos_exp']:.1f}x); max |dP| / sqrt(P_ii P_jj) = {d_jos:.1e}")
    print(f"  error_jacobian {m['jacobian']:7.1f} us (7 field evaluations: the gravity gradient by differences)")
    full = scn.with_overrides(duration_s=a.duration_s)
    tables = {v: whole_run(full, v) for v in ("textbook", "reassociated", "filter's forms")}
    ref = tables["textbook"]
    print(f"  whole run, {a.duration_s:g} s, against the textbook forms:")
    for v in ("reassociated", "filter's forms"):
        tb = tables[v]
        dpos = max(float(np.nanmax(np.abs(ref[k] - tb[k]))) for k in ("error_north_m", "error_east_m", "error_up_m"))
        dsig = max(float(np.nanmax(np.abs(ref[k] - tb[k]) / np.abs(ref[k]))) for k in
                   ("sigma_north_m", "sigma_east_m", "sigma_up_m"))
        dlat = max(float(np.nanmax(np.abs(ref[k] - tb[k]))) for k in ("lat_rad", "lon_rad"))
        print(f"    {v:14s}: max |d position error| {dpos:.1e} m (lat/lon {dlat:.1e} rad), "
              f"max relative d sigma {dsig:.1e}")


if __name__ == "__main__":
    main()
