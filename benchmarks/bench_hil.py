"""Latency and deadline misses of the live sensor bridge at 100 Hz and 1 kHz IMU rates (loopback).

    PYTHONPATH=. python benchmarks/bench_hil.py [--duration-s 20] [--rates 100 1000]

For each rate: moon_mimu with a communication step of 1/rate and the IMU sampling at that rate, its
sensors recorded in-process, then played in real time by ``orchestrate rig --log`` (a separate
process) into the filter run with ``--hil`` (this process, :func:`orchestrator.hil.run_hil`), on
127.0.0.1.  Prints, per rate: the end-to-end latency (the rig sending a step's IMU packet to the
navigation packet of that step going out) p50/p99/max, the transport latency (sent to received),
the deadline misses (end-to-end latency above one step, or a packet not in time), lost packets, and
whether the estimates equal the replay of the same log bit for bit.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from orchestrator.hil import PORT_OFFSETS, run_hil, stream_adapters  # noqa: E402
from orchestrator.run import run_scenario  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402


def scenario_at(rate_hz: float, tmp: Path) -> Path:
    text = (REPO / "orchestrator" / "scenarios" / "moon_mimu.toml").read_text()
    text = text.replace('name = "moon_mimu"', f'name = "moon_hil{int(rate_hz)}"').replace(
        'imu_grade = "mimu"', f'imu_grade = "mimu"\nstep_size_s = {1.0 / rate_hz!r}\nrecord_interval_s = 0.1')
    text += f"\n[imu]\nsample_rate_hz = {rate_hz!r}\n"
    p = tmp / f"moon_hil{int(rate_hz)}.toml"
    p.write_text(text)
    return p


def one(rate_hz: float, duration_s: float, port: int, tmp: Path) -> dict:
    path = scenario_at(rate_hz, tmp)
    scn = load_scenario(str(path)).with_overrides(duration_s=duration_s)
    rec = run_scenario(scn, tmp / f"rec{int(rate_hz)}", backend="inprocess", plot=False, record_sensors=True)
    log = tmp / f"rec{int(rate_hz)}" / "sensor_log.csv"
    out = {}
    th = threading.Thread(target=lambda: out.update(res=run_hil(scn, tmp / f"hil{int(rate_hz)}", f"127.0.0.1:{port}")))
    th.start()
    rig = subprocess.run([sys.executable, "-m", "orchestrator.cli", "rig", str(path), "--log", str(log), "--target",
                          f"127.0.0.1:{port}"], capture_output=True, text=True, cwd=str(REPO))
    th.join()
    if rig.returncode:
        raise SystemExit(rig.stderr)
    res = out["res"]
    replay = run_scenario(scn, tmp / f"replay{int(rate_hz)}", backend="inprocess", plot=False,
                          adapters_factory=stream_adapters({c: str(log) for c in PORT_OFFSETS}))
    same = (tmp / f"hil{int(rate_hz)}" / "timeseries.csv").read_bytes() == \
        (tmp / f"replay{int(rate_hz)}" / "timeseries.csv").read_bytes()
    h = res.summary["hil"]
    return {"rate_hz": rate_hz, "steps": int(round(duration_s * rate_hz)), "recorded_wall_s": rec.summary["wall_s"],
            "latency_ms": h["latency_ms"], "transport_latency_ms": h["transport_latency_ms"],
            "deadline_misses": h["deadline_misses"], "lost_packets": h["lost_packets"],
            "imu_missed": h["streams"]["imu"]["missed"], "equal_to_replay": same,
            "rig": json.loads(rig.stdout.strip().splitlines()[-1])}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--rates", type=float, nargs="+", default=[100.0, 1000.0])
    ap.add_argument("--port", type=int, default=47300)
    args = ap.parse_args()
    import os
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        for k, rate in enumerate(args.rates):
            r = one(rate, args.duration_s, args.port + 10 * k, Path(tmp))
            lat, tr = r["latency_ms"], r["transport_latency_ms"]
            print(f"{rate:6.0f} Hz, {r['steps']} steps ({args.duration_s:g} s; in-process without the bridge "
                  f"{r['recorded_wall_s']:.1f} s): latency p50 {lat['p50']:.3f} ms, p99 {lat['p99']:.3f} ms, "
                  f"max {lat['max']:.1f} ms; transport p50 {tr['p50']:.3f} ms, p99 {tr['p99']:.3f} ms; "
                  f"deadline ({1e3 / rate:g} ms) misses {r['deadline_misses']} "
                  f"({100 * r['deadline_misses'] / r['steps']:.1f}%), IMU packets not in time {r['imu_missed']}, "
                  f"lost {r['lost_packets']}; estimates equal to the replay: {r['equal_to_replay']}; "
                  f"load average {os.getloadavg()[0]:.1f}")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
