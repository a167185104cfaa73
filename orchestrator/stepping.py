"""How the master groups time: steps of ``step_size_s`` per communication step (sub-steps) and
the communication-step multiple of each component (multi-rate)."""

from __future__ import annotations

from sains.blocks.common import SUB_MAX
from sains.errors import SainsInputError

from .schema import COMPONENTS

__all__ = ["run_substeps", "step_multiples"]


def _sample_intervals(scn) -> dict[str, float]:
    """The sample interval of each periodic sensor (s)."""
    return {"star_sensor": scn["star_sensor"]["frame_interval_s"], "altimeter": 1.0 / scn["altimeter"]["rate_hz"],
            "odometer": 1.0 / scn["odometer"]["rate_hz"]}


def _whole(interval_s: float, dt: float) -> int:
    """``interval_s / dt`` when that is a whole number >= 1, else 0."""
    m = round(interval_s / dt)
    return m if m >= 1 and abs(m * dt - interval_s) < 1e-9 * max(interval_s, 1.0) else 0


def run_substeps(scn, checkpoint_every_s: float | None = None, single: bool = False) -> int:
    """Steps of ``step_size_s`` in one communication step (``[scenario] substeps``).

    The vehicle, the IMU and the filter step through them inside one communication step and
    exchange their arrays, so the results are those of single steps as long as every other
    exchange falls on a communication point: each sensor's samples, the recorded rows, the
    checkpoints and the end of the run.  ``auto`` takes the most (up to ``SUB_MAX``) that do;
    1 when ``single`` (a paced run, a live rig or a recorded sensor log: one exchange per step),
    with a swapped component (its FMU need not sample on the scenario's clocks nor carry the
    arrays), with Jacobi coupling (an input is a communication step late), or when
    ``[step_multiple]`` counts communication steps itself.  A number is checked against the
    same rules.
    """
    s = scn["scenario"]
    dt = s["step_size_s"]
    given = s.get("substeps", "auto")
    points = {f"{c} sample interval": v for c, v in _sample_intervals(scn).items()}
    points["scenario.record_interval_s"] = s["record_interval_s"]
    points["scenario.duration_s"] = s["duration_s"]
    if checkpoint_every_s is not None:
        points["checkpoint-every-s"] = checkpoint_every_s

    def fits(n: int) -> str | None:
        for what, interval in points.items():
            if not _whole(interval, n * dt):
                return f"{what} ({interval:g} s)"
        return None

    if given == "auto":
        if single or scn["step_multiple"] or scn["components"] or s["coupling"] != "gauss-seidel":
            return 1
        return next(n for n in range(SUB_MAX, 0, -1) if n == 1 or fits(n) is None)
    n = int(given)
    if n != given:
        raise SainsInputError("scenario scenario.substeps", given, f'must be "auto" or a whole number in [1, {SUB_MAX}]')
    bad = fits(n) if n > 1 else None
    if bad is not None:
        raise SainsInputError("scenario scenario.substeps", n, f"the {bad} must be a whole number of communication "
                              f"steps of {n} x {dt:g} s (or substeps = \"auto\")")
    if n > 1 and scn["components"]:
        raise SainsInputError("scenario scenario.substeps", n, "must be 1 with a swapped component (its FMU "
                              "need not sample on the scenario's clocks, nor carry the sub-step arrays)")
    if n > 1 and s["coupling"] != "gauss-seidel":
        raise SainsInputError("scenario scenario.substeps", n, "must be 1 with coupling = jacobi (each input "
                              "is then a communication step late: the results depend on that step)")
    if n > 1 and single:
        raise SainsInputError("scenario scenario.substeps", n, "must be 1 for a paced run, a live rig or a "
                              "recorded sensor log (one exchange per step)")
    return n


def step_multiples(scn, substeps: int = 1) -> dict[str, int]:
    """Communication-step multiple of each component (multi-rate master).

    A periodic sensor only changes its outputs at its own samples, so stepping it
    once per sample interval (when that is a whole number of steps) gives the same
    results as stepping it every step, with fewer calls.  ``[step_multiple]``
    overrides.  ``substeps``: steps of ``step_size_s`` per communication step.
    """
    dt = scn["scenario"]["step_size_s"] * substeps

    auto = {c: 1 for c in COMPONENTS}
    for c, interval in _sample_intervals(scn).items():
        auto[c] = max(1, _whole(interval, dt))
    auto.update(scn["step_multiple"])
    return auto
