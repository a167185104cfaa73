"""The position error budget (the paper's Tables 3 and 4) by linear covariance analysis.

    orchestrate budget SCENARIO [--out DIR] [--duration-s T] [--seed N]   (orchestrator.cli)

As in the paper, the filter is run once (in-process) and its operation
sequence is recorded: every covariance propagation's ``Phi``, continuous
process-noise diagonal ``Qc`` and ``dt``, and every accepted update's ``H``,
``R`` and the gain ``K`` actually used, in order (rejected measurements are
not applied, so they are not recorded).  Each error source is propagated
alone through that stored-gain filter (:class:`Analysis`, which applies each
operation as the filter makes it, so nothing grows with the run's length),

    P- = Phi P+ Phi^T + Qd,   Qd = (Phi Qc Phi^T + Qc) dt / 2
    P+ = (I - K H) P- (I - K H)^T + K R K^T,

starting from the source's part of ``P0`` (``P0 = T D T^T`` with ``D``
diagonal, so the part of source ``s`` is ``T D_s T^T``), its part of ``Qc``,
or its part of ``R``.  The recursion is linear in ``(P0, Qc, R)`` jointly, so
the rows sum to the filter's own final covariance (to rounding): that is the
check.  The paper's Table 3 sums to within 11% of its total; here the
difference is ~1e-13 relative.

Rows: the velocity and attitude white noise (Q), the instrument-error random
walks (their own row, ``Q_e``: the small process noise the filter gives its
constant parameters), the star noise R_s (camera noise and almanac term), the
altimeter R_h, the zero-velocity and speed updates R_v, the six IMU
instrument errors and three star-sensor errors (their parts of ``P0``), the
model states, the odometer's scale-factor and the turntable's home-angle errors,
the initial position, velocity and attitude errors, and the truth-minus-filter
gravity model.  The last is not in the filter's covariance: when the world's
gravity (``[truth]``) and the filter's (``[ekf]``) differ, ``delta g = g_truth - g_filter`` along the
trajectory forces the same stored-gain error dynamics as a deterministic
error ``e- = Phi e+ + (Phi + I)/2 B delta g dt``, ``e+ = (I - K H) e-``, and
its square is the row's variance.  It is reported beside, not inside, the
sum that is checked against the filter's total.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from sains.ekf import IDX, N_ERR
from sains.errors import SainsInputError

__all__ = ["run_budget", "compute_budget", "record_run", "analyse", "Analysis", "PAPER_TABLE3", "PAPER_TABLE4",
           "SOURCES", "VKEYS"]

#: the paper's Table 3 (Mars, LN-100S, 1000 s): variances lat rad^2, lon rad^2, h m^2
PAPER_TABLE3 = {
    "Q": (2.7169e-11, 1.2151e-10, 1.8394e-4),
    "R_s": (8.1780e-10, 8.0183e-10, 3.4554e-6),
    "R_h": (8.7556e-13, 4.7900e-12, 7.0243e-4),
    "IMU": (1.0388e-11, 1.4292e-11, 1.2419e-7),
    "Sum": (8.5631e-10, 9.4251e-10, 8.9002e-4),
    "Total": (9.5905e-10, 1.0425e-9, 8.8977e-4),  # printed "1.0425e x 10^-9"
}
#: the paper's Table 4: percentages of the total, lat, lon, h
PAPER_TABLE4 = {
    "Q": (2.8, 11.7, 20.7),
    "R_s": (85.3, 76.9, 0.4),
    "R_h": (0.1, 0.5, 78.9),
    "IMU": (1.1, 1.4, 0.0),
}

# error-state slices
_POS, _VEL, _ATT = IDX["pos"], IDX["vel"], IDX["att"]
_I = IDX

#: (key, label, paper group, kind, what): kind "p0" -> slice of D; "q" -> slice of Qc; "r" -> update kinds
SOURCES = (
    ("q_vel", "Q: velocity white noise (accelerometer)", "Q", "q", _VEL),
    ("q_att", "Q: attitude white noise (gyro)", "Q", "q", _ATT),
    ("q_instr", "Q_e: instrument-error random walks", "Q", "q", slice(9, N_ERR)),
    ("r_star", "R_s: star measurement noise (camera + almanac)", "R_s", "r", ("star",)),
    ("r_alt", "R_h: altimeter noise", "R_h", "r", ("alt",)),
    ("r_vel", "R_v: zero-velocity and speed updates", "R_v", "r", ("zupt", "speed")),
    ("imu_ba", "IMU: accelerometer bias", "IMU", "p0", _I["ba"]),
    ("imu_bg", "IMU: gyro bias", "IMU", "p0", _I["bg"]),
    ("imu_xa", "IMU: accelerometer scale factor", "IMU", "p0", _I["xa"]),
    ("imu_xg", "IMU: gyro scale factor", "IMU", "p0", _I["xg"]),
    ("imu_na", "IMU: accelerometer non-orthogonality", "IMU", "p0", _I["na"]),
    ("imu_ng", "IMU: gyro non-orthogonality", "IMU", "p0", _I["ng"]),
    ("star_bs", "Star sensor: bias", "star sensor", "p0", _I["bs"]),
    ("star_xs", "Star sensor: scale factor", "star sensor", "p0", _I["xs"]),
    ("star_ns", "Star sensor: non-orthogonality", "star sensor", "p0", _I["ns"]),
    ("model_dfl", "Model: deflection of the vertical the filter's field omits", "models", "p0", _I["dfl"]),
    ("model_dgu", "Model: vertical gravity disturbance the filter's field omits", "models", "p0", _I["dgu"]),
    ("model_rot", "Model: planet-fixed frame rotation (rotation model, time tags)", "models", "p0", _I["rot"]),
    ("odo_scale", "Odometer: scale-factor error", "rover", "p0", _I["odo"]),
    ("tt_home", "Turntable: home-angle error (the IMU's heading to the rover body)", "rover", "p0", _I["tt"]),
    ("ic_pos", "Initial position error", "initial conditions", "p0", _POS),
    ("ic_vel", "Initial velocity error", "initial conditions", "p0", _VEL),
    ("ic_att", "Initial attitude error", "initial conditions", "p0", _ATT),
)
#: the deterministic, unmodelled row (not part of the filter's covariance)
GRAVITY_ROW = ("gravity", "Gravity model: truth minus filter (deterministic, unmodelled)", "gravity")
_KINDS = ("star", "alt", "zupt", "speed")


# -- the run ------------------------------------------------------------------------------------------
def _load(scenario):
    from .scenario import Scenario, load_scenario

    return scenario if isinstance(scenario, Scenario) else load_scenario(str(scenario))


def record_run(scn) -> dict:
    """Run ``scn`` in-process with the filter's recorder on; the operations and what the analysis needs."""
    from .master import terminating
    from .run import ScenarioRun

    if scn["components"]:
        name = next(iter(scn["components"]))
        raise SainsInputError(f"scenario components.{name}", scn["components"][name],
                              "the error budget runs the in-process filter; remove the component swap")
    run = ScenarioRun(scn, None, backend="inprocess", write=False, plot=False, keep_table=False)
    try:
        with terminating(run.adapters):
            run.start()
            if run.status.error is not None:
                raise SainsInputError("scenario", scn.name, f"failed to initialise: {run.status.error}")
            blk = run.adapters["ekf"].block
            f = blk.filter
            lat0, h0 = float(blk.param("lat0_rad")), float(blk.param("h0_m"))
            T = f.initial_transform(lat0)
            D = f.initial_sigmas(lat0, h0) ** 2
            P0 = (T * D) @ T.T
            if not np.allclose(P0, f.P, rtol=1e-12, atol=0.0):  # the block's P0 must be T D T^T
                raise RuntimeError("the filter's initial covariance is not initial_transform diag(sigma^2) T^T")
            P0 = f.P.copy()
            ops = Analysis(T, D, f, run.adapters["vehicle"].block.gravity, f.gravity)  # applied as recorded
            f.recorder = ops
            run.advance()
    finally:
        if "ekf" in run.adapters:
            run.adapters["ekf"].block.filter.recorder = None
    res = run.finish()
    if res.summary["error"] is not None:
        e = res.summary["error"]
        raise SainsInputError("scenario", scn.name, f"run stopped at t = {res.summary['duration_s']:g} s: "
                              f"component {e['component']}: {e['message']}")
    return {"ops": ops, "T": T, "D": D, "P0": P0, "P_final": f.P.copy(), "filter": f,
            "gravity_truth": run.adapters["vehicle"].block.gravity, "gravity_filter": f.gravity,
            "summary": res.summary, "lat0_rad": lat0, "h0_m": h0, "t_final_s": float(f.t_nav_s)}


# -- the linear covariance analysis ---------------------------------------------------------------
class Analysis:
    """Each source propagated alone through the stored-gain filter, one filter operation at a time.

    The filter's recorder (``SainsEkf.recorder``): it ``append``-s each operation as the filter makes
    it, and the operation is applied to every source at once and dropped, so what is held is the
    ``(sources, N_ERR, N_ERR)`` covariances, whatever the run's length (a recorded list of every
    ``Phi`` grew by 20 kB per propagation).
    """

    def __init__(self, T: np.ndarray, D: np.ndarray, f, gravity_truth, gravity_filter):
        n = N_ERR
        self.star_noise_var = f.cfg.star_noise_sigma_rad ** 2
        # sources: the 18 rows, then two details (the R_s split into camera noise and almanac)
        keys = [s[0] for s in SOURCES] + ["r_star_camera", "r_star_almanac"]
        S = len(keys)
        self.P = np.zeros((S, n, n))
        self.q_masks: list[tuple[int, np.ndarray]] = []
        self.r_of_kind: dict[str, int] = {}
        for j, (key, _, _, kind, what) in enumerate(SOURCES):
            if kind == "p0":
                Ds = np.zeros(n)
                Ds[what] = D[what]
                self.P[j] = (T * Ds) @ T.T
            elif kind == "q":
                self.q_masks.append((j, np.zeros(n, dtype=bool)))
                self.q_masks[-1][1][what] = True
            else:
                for k in what:
                    self.r_of_kind[k] = j
        self.j_cam, self.j_alm = S - 2, S - 1
        self.gt, self.gf = gravity_truth, gravity_filter
        self.same_gravity = gravity_truth.describe() == gravity_filter.describe()
        self.e = np.zeros(n)
        self.eye = np.eye(n)
        self.n_prop = self.n_upd = 0
        self.accepted = {k: 0 for k in _KINDS}

    def append(self, op: tuple) -> None:
        """Apply one recorded operation (``propagate``, ``update`` or ``reset``) to every source."""
        P, e = self.P, self.e
        if op[0] == "propagate":
            _, phi, qc, dt, _t, (lat, lon, h) = op
            P = phi @ P @ phi.T
            for j, mask in self.q_masks:
                qs = np.where(mask, qc, 0.0)
                P[j] += 0.5 * ((phi * qs) @ phi.T + np.diag(qs)) * dt
            e = phi @ e
            if not self.same_gravity:
                dg = np.asarray(self.gt.gravitation_l(lat, lon, h), dtype=float) - np.asarray(
                    self.gf.gravitation_l(lat, lon, h), dtype=float)
                e += 0.5 * ((phi[:, 3:6] @ dg) + self.eye[:, 3:6] @ dg) * dt
            self.n_prop += 1
        elif op[0] == "update":
            _, kind, H, R, K = op
            if kind not in self.r_of_kind:
                raise RuntimeError(f"update of unknown kind {kind!r} in the filter's recording")
            HP = H @ P                         # (S, m, n)
            KHP = K @ HP                       # (S, n, n)
            P = P - KHP - KHP.transpose(0, 2, 1) + K @ (HP @ H.T) @ K.T  # (I-KH) P (I-KH)^T
            KRK = K @ R @ K.T
            P[self.r_of_kind[kind]] += KRK
            if kind == "star":
                Kc = self.star_noise_var * (K @ K.T)
                P[self.j_cam] += Kc
                P[self.j_alm] += KRK - Kc
            P = 0.5 * (P + P.transpose(0, 2, 1))
            e = e - K @ (H @ e)
            self.n_upd += 1
            self.accepted[kind] = self.accepted.get(kind, 0) + 1
        elif op[0] == "reset":  # the error state re-expressed about the moved estimate: J P J^T
            a = op[1]
            P[:, 6:9, :] = a @ P[:, 0:9, :]
            P[:, :, 6:9] = P[:, :, 0:9] @ a.T
            e[6:9] = a @ e[0:9]
        else:
            raise RuntimeError(f"unknown operation {op[0]!r} in the filter's recording")
        self.P, self.e = P, e

    def result(self) -> dict:
        P = self.P
        return {"P": P[:len(SOURCES)], "P_details": {"r_star_camera": P[self.j_cam], "r_star_almanac": P[self.j_alm]},
                "e_gravity": self.e, "same_gravity": self.same_gravity, "n_prop": self.n_prop,
                "n_update": self.n_upd, "accepted": dict(self.accepted)}


def analyse(rec: dict) -> dict:
    """Propagate each source alone through the stored-gain filter.

    ``rec["ops"]`` is the :class:`Analysis` that recorded the run (:func:`record_run`), or a list of
    the filter's operations in order.  Returns ``{"P": (n_sources, N_ERR, N_ERR) final covariances in
    SOURCES order, "P_details": {...}, "e_gravity": (N_ERR,) deterministic error, "n_prop", "n_update",
    "accepted"}``.
    """
    ops = rec["ops"]
    if not isinstance(ops, Analysis):
        an = Analysis(rec["T"], rec["D"], rec["filter"], rec["gravity_truth"], rec["gravity_filter"])
        for op in ops:
            an.append(op)
        ops = an
    return ops.result()


# -- outputs ---------------------------------------------------------------------------------------
def _pos_vars(M: np.ndarray) -> dict:
    return {"var_lat_rad2": float(M[0, 0]), "var_lon_rad2": float(M[1, 1]), "var_h_m2": float(M[2, 2])}


VKEYS = ("var_lat_rad2", "var_lon_rad2", "var_h_m2")
_PKEYS = ("pct_lat", "pct_lon", "pct_h")


def _row(key: str, label: str, group: str, v: dict, total: dict, modelled: bool, radii) -> dict:
    out = {"source": label, "key": key, "group": group, "modelled": modelled, **v}
    for vk, pk in zip(VKEYS, _PKEYS):
        out[pk] = 100.0 * v[vk] / total[vk] if total[vk] > 0 else float("nan")
    rn, re = radii
    out["sigma_north_m"] = math.sqrt(max(v["var_lat_rad2"], 0.0)) * rn
    out["sigma_east_m"] = math.sqrt(max(v["var_lon_rad2"], 0.0)) * re
    out["sigma_up_m"] = math.sqrt(max(v["var_h_m2"], 0.0))
    return out


def compute_budget(scn) -> dict:
    """Run, record and analyse ``scn``; the budget as a dict (what budget.json holds)."""
    from sains.geodesy import radii_of_curvature

    from .results import versions

    t0 = time.perf_counter()
    rec = record_run(scn)
    t_run = time.perf_counter() - t0
    t1 = time.perf_counter()
    an = analyse(rec)
    t_an = time.perf_counter() - t1
    f = rec["filter"]
    lat, h = f.nav.lat_rad, f.nav.h_m
    rm, rp = radii_of_curvature(f.body, lat)
    radii = (rm + h, (rp + h) * math.cos(lat))
    total = _pos_vars(rec["P_final"])
    rows = [_row(key, label, group, _pos_vars(an["P"][j]), total, True, radii)
            for j, (key, label, group, _, _) in enumerate(SOURCES)]
    eg = an["e_gravity"]
    grav = _row(GRAVITY_ROW[0], GRAVITY_ROW[1], GRAVITY_ROW[2],
                {"var_lat_rad2": float(eg[0] ** 2), "var_lon_rad2": float(eg[1] ** 2), "var_h_m2": float(eg[2] ** 2)},
                total, False, radii)
    grav["deterministic_error"] = {"d_lat_rad": float(eg[0]), "d_lon_rad": float(eg[1]), "d_h_m": float(eg[2]),
                                   "north_m": float(eg[0] * radii[0]), "east_m": float(eg[1] * radii[1])}
    rows.append(grav)
    P_sum = an["P"].sum(axis=0)
    ssum = _pos_vars(P_sum)
    check = {k: (ssum[k] / total[k] - 1.0) if total[k] > 0 else float("nan") for k in VKEYS}
    pf = rec["P_final"]
    check["max_abs_matrix_diff_over_max_abs"] = float(np.max(np.abs(P_sum - pf)) / np.max(np.abs(pf)))
    # the paper's grouping (Tables 3, 4): Q = all process noise, IMU = all six IMU instrument errors
    groups = {}
    for g in ("Q", "R_s", "R_h", "IMU", "R_v", "star sensor", "models", "rover", "initial conditions"):
        v = {k: sum(r[k] for r in rows if r["group"] == g and r["modelled"]) for k in VKEYS}
        groups[g] = _row(g, g, g, v, total, True, radii)
    details = [_row(k, lab, "R_s", _pos_vars(an["P_details"][k]), total, True, radii)
               for k, lab in (("r_star_camera", "R_s part: star-camera noise"),
                              ("r_star_almanac", "R_s part: almanac error"))]
    s = rec["summary"]
    fl = s["analytic_floor"]
    tilt = fl["north_m"] / radii[0] if radii[0] > 0 else float("nan")
    floor = {"var_lat_rad2": (fl["north_m"] / radii[0]) ** 2, "var_lon_rad2": (fl["east_m"] / radii[1]) ** 2,
             "north_m": fl["north_m"], "east_m": fl["east_m"], "tilt_rad": tilt,
             "specific_force_mps2": fl["specific_force_mps2"]}
    ba = rows[[r["key"] for r in rows].index("imu_ba")]
    for k, axis in (("var_lat_rad2", "lat"), ("var_lon_rad2", "lon")):  # no floor (errors off): no ratio
        floor[f"accel_bias_row_over_floor_{axis}"] = ba[k] / floor[k] if floor[k] > 0 else float("nan")
    return {
        "scenario": scn.name, "scenario_source": scn.source, "seed": scn.seed,
        "description": scn["scenario"].get("description", ""),
        "duration_s": rec["t_final_s"], "body": scn["scenario"]["body"], "imu": s["imu"],
        "gravity": {"truth": rec["gravity_truth"].describe(), "filter": rec["gravity_filter"].describe(),
                    "same": an["same_gravity"]},
        "rows": rows, "total": total, "sum": ssum, "sum_minus_total_relative": check,
        "sum_note": "sum of the modelled rows (every row but the gravity-model row, which the filter's "
                    "covariance does not contain); by linearity it equals the total to rounding",
        "sum_including_unmodelled": {k: ssum[k] + grav[k] for k in VKEYS},
        "paper_groups": groups, "details": details,
        "paper": {"table3": {k: dict(zip(VKEYS, v)) for k, v in PAPER_TABLE3.items()},
                  "table4": {k: dict(zip(_PKEYS, v)) for k, v in PAPER_TABLE4.items()}},
        "accel_bias_floor": floor,
        "radii_m": {"north": radii[0], "east": radii[1]},
        "run_final_error_m": {"north": s["final"].get("error_north_m"), "east": s["final"].get("error_east_m"),
                              "up": s["final"].get("error_up_m"), "note": "estimate minus truth, the run's own"},
        "star_noise": {"noise_sigma_arcsec": scn["star_sensor"]["noise_sigma_arcsec"],
                       "almanac_error_sigma_arcsec": scn["star_sensor"]["almanac_error_sigma_arcsec"]},
        "final_sigma_m": {"north": math.sqrt(total["var_lat_rad2"]) * radii[0],
                          "east": math.sqrt(total["var_lon_rad2"]) * radii[1], "up": math.sqrt(total["var_h_m2"])},
        "operations": {"propagations": an["n_prop"], "updates": an["n_update"],
                       "accepted": {k: an["accepted"].get(k, 0) for k in _KINDS},
                       "rejected": {k: int(f.counts.get(f"{k}_rejected", 0)) for k in _KINDS}},
        "notes": {
            "Q": "process noise is split into the velocity white noise (accelerometer), the attitude white "
                 "noise (gyro), and Q_e, the small random walks the filter gives its 44 model "
                 "parameters (instrument_q_fraction_per_s of their prior variance per second); the paper-form "
                 "group Q is all three",
            "IMU": "the six IMU rows are the parts of P0 of the accelerometer and gyro biases, scale factors "
                   "and non-orthogonalities; the paper-form group IMU is their sum",
            "R_s": "includes the almanac term of R (details: camera noise and almanac parts)",
        },
        "wall_s": {"run": t_run, "analysis": t_an},
        "versions": versions(),
    }


def run_budget(scenario, out_dir: Path | None, command: str | None = None) -> dict:
    """The error budget of ``scenario`` (a name, path or Scenario); writes DIR/budget.json and DIR/budget.md."""
    from .budget_doc import budget_markdown
    from .results import write_json

    scn = _load(scenario)
    b = compute_budget(scn)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        if command:
            b["command"] = command
        write_json(out_dir / "budget.json", b)
        from .outdir import write_bytes_atomic
        write_bytes_atomic(out_dir / "budget.md", budget_markdown(b, command=command).encode())
    return b
