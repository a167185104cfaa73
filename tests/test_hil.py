"""The live sensor bridge: packets, the receiving feed, and rig + filter as two processes on loopback.

* The packet format round-trips exactly; damage (length, magic, CRC) is malformed, another version is
  told apart.
* A feed counts duplicates, reordering, lost sequence numbers, late and malformed datagrams and goes
  on; another packet version and a port in use are one-line errors.
* ``orchestrate rig`` (a separate process) streaming a recorded sensor log at 100 Hz into a filter run
  with ``--hil``: with no packet lost the estimates (timeseries.csv) equal the replay run of the same
  log byte for byte; with injected loss, reordering and duplicates the counts match what the rig did
  and the filter runs to the end.  3 s here; 30 s in the slow version.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from orchestrator.hil import PORT_OFFSETS, run_hil, stream_adapters
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario
from sains.errors import SainsInputError
from sains.packets import HEADER, PacketError, PacketVersionError, decode, encode
from sains.udp_feed import UdpFeed

REPO = Path(__file__).resolve().parents[1]


def _free_port(span: int = 5) -> int:
    """A base port with ``span`` free UDP ports above it."""
    for _ in range(50):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        base = s.getsockname()[1]
        s.close()
        if base + span > 65535:
            continue
        socks = []
        try:
            for k in range(span):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free UDP ports")


def test_packet_round_trip_and_damage():
    vals = np.array([1.0, -0.0, np.pi, 2.0**-1074, 1e308, 7.0])
    data = encode(3, 2**32 + 5, 12.345, vals, 1_700_000_000_123_456_789)
    assert len(data) == HEADER.size + 8 * vals.size + 4
    p = decode(data)
    assert (p.type_id, p.seq, p.time_tag_s, p.send_time_ns) == (3, 5, 12.345, 1_700_000_000_123_456_789)
    assert p.values.tobytes() == vals.astype(float).tobytes()  # bit for bit, -0.0 and subnormals too
    for bad in (data[:-1], data + b"x", b"XX" + data[2:], data[:30] + bytes([data[30] ^ 1]) + data[31:], b""):
        with pytest.raises(PacketError) as info:
            decode(bad)
        assert not isinstance(info.value, PacketVersionError)
    import zlib
    body = data[:2] + bytes([2]) + data[3:-4]
    with pytest.raises(PacketVersionError, match="packet version 2"):
        decode(body + zlib.crc32(body).to_bytes(4, "big"))


def test_feed_counts_faults_and_goes_on():
    port = _free_port(1)
    feed = UdpFeed("127.0.0.1", port, 1, 2, "imu.log_file", slack_s=0.05, first_timeout_s=5.0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.connect(("127.0.0.1", port))
    pkt = lambda k: encode(1, k, 0.1 * k, [k, -k], time.time_ns())  # noqa: E731
    try:
        tx.send(pkt(0))
        assert feed.take(0.0)[0].tolist() == [0.0, -0.0]
        for k in (1, 3, 2, 2, 5, 6):  # 2 reordered and duplicated, 4 lost
            tx.send(pkt(k))
        tx.send(b"\x00garbage")  # malformed: counted
        tx.send(encode(2, 7, 0.7, [1.0, 2.0], 0))  # another stream's packet: malformed
        tx.send(encode(1, 7, 0.7, [1.0], 0))  # wrong number of values: malformed
        tx.send(b"")  # a probe: ignored
        got = [feed.take(0.1 * k) for k in range(1, 7)]
        assert [None if g is None else int(g[0][0]) for g in got] == [1, 2, 3, None, 5, 6]
        tx.send(pkt(3))  # a packet for a time already passed
        time.sleep(0.1)
        st = feed.stats()
        assert (st["duplicates"], st["reordered"], st["lost"], st["missed"], st["malformed"]) == (2, 1, 1, 1, 3)
        assert st["late"] == 0 and st["used"] == 6  # the second copy of 3 is a duplicate, caught first
        tx.send(_version(pkt(8), 2))
        with pytest.raises(SainsInputError, match="packet version 2"):
            feed.take(0.8)
        with pytest.raises(SainsInputError, match="in use by another process"):
            UdpFeed("127.0.0.1", port, 1, 2, "imu.log_file")
    finally:
        tx.close()
        feed.close()


def _version(data: bytes, v: int) -> bytes:
    import zlib
    body = data[:2] + bytes([v]) + data[3:-4]
    return body + zlib.crc32(body).to_bytes(4, "big")


# -- rig and filter on loopback ----------------------------------------------------------------------------
def _scenario_file(tmp: Path) -> Path:
    """moon_mimu at a 100 Hz communication step (the IMU increments at 100 Hz)."""
    text = (REPO / "orchestrator" / "scenarios" / "moon_mimu.toml").read_text()
    text = text.replace('name = "moon_mimu"', 'name = "moon_hil"').replace(
        'imu_grade = "mimu"', 'imu_grade = "mimu"\nstep_size_s = 0.01\nrecord_interval_s = 0.01')
    p = tmp / "moon_hil.toml"
    p.write_text(text)
    return p


def _recorded(tmp: Path, duration_s: float):
    scn = load_scenario(str(_scenario_file(tmp))).with_overrides(duration_s=duration_s, seed=3)
    res = run_scenario(scn, tmp / "recorded", backend="inprocess", plot=False, record_sensors=True)
    assert res.summary["error"] is None
    return scn, tmp / "recorded" / "sensor_log.csv"


def _rig(scn_path: Path, log: Path, port: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "rig", str(scn_path), "--log", str(log),
                             "--target", f"127.0.0.1:{port}", *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=str(REPO))


def _hil_with_rig(scn, scn_path: Path, log: Path, out: Path, *rig_args: str):
    port = _free_port()
    result = {}

    def filter_side():
        try:
            # a second of slack: a stall of this shared machine is not taken for a lost packet
            result["res"] = run_hil(scn, out, f"127.0.0.1:{port}", slack_s=1.0)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            result["exc"] = exc

    th = threading.Thread(target=filter_side)
    th.start()  # binds the four ports at once; the rig waits until they listen
    rig = _rig(scn_path, log, port, *rig_args)
    out_rig, err_rig = rig.communicate(timeout=300)
    th.join(timeout=120)
    assert rig.returncode == 0, err_rig
    assert "exc" not in result, result.get("exc")
    return result["res"], json.loads(out_rig.strip().splitlines()[-1])


def _hil_equals_replay(tmp: Path, duration_s: float):
    scn, log = _recorded(tmp, duration_s)
    res, rig = _hil_with_rig(scn, _scenario_file(tmp), log, tmp / "hil")
    assert res.summary["error"] is None and res.summary["final"]["time_s"] == duration_s
    h = res.summary["hil"]
    n = int(round(duration_s / 0.01))
    assert rig["sent"] == 4 * (n + 1) and rig["injected_lost"] == 0 and rig["nav_received"] == n + 1
    assert h["lost_packets"] == 0 and h["nav_packets_sent"] == n + 1
    assert all(s["duplicates"] == s["reordered"] == s["malformed"] == s["missed"] == 0 for s in h["streams"].values())
    assert h["streams"]["imu"]["used"] == n + 1 and h["latency_ms"]["n"] == n
    assert 0.0 < h["latency_ms"]["p50"] <= h["latency_ms"]["p99"] <= h["latency_ms"]["max"]
    replay = run_scenario(scn, tmp / "replay", backend="inprocess", plot=False,
                          adapters_factory=stream_adapters({c: str(log) for c in PORT_OFFSETS}))
    assert replay.summary["error"] is None
    assert (tmp / "hil" / "timeseries.csv").read_bytes() == (tmp / "replay" / "timeseries.csv").read_bytes()
    saved = json.loads((tmp / "hil" / "summary.json").read_text())["hil"]
    assert saved["deadline_misses"] == h["deadline_misses"] and set(saved["latency_ms"]) == {"n", "p50", "p99", "max"}


def test_rig_and_hil_on_loopback_equal_the_replay_bit_for_bit(tmp_path):
    _hil_equals_replay(tmp_path, 3.0)


@pytest.mark.slow
def test_rig_and_hil_30_s_at_100_hz_equal_the_replay_bit_for_bit(tmp_path):
    _hil_equals_replay(tmp_path, 30.0)


def test_injected_loss_reordering_and_duplicates_are_counted_and_the_filter_goes_on(tmp_path):
    scn, log = _recorded(tmp_path, 3.0)
    res, rig = _hil_with_rig(scn, _scenario_file(tmp_path), log, tmp_path / "hil",
                             "--loss", "0.05", "--reorder", "0.05", "--duplicate", "0.05")
    assert res.summary["error"] is None and res.summary["final"]["time_s"] == 3.0
    assert np.isfinite(res.summary["final"]["sigma_horizontal_m"])
    h = res.summary["hil"]
    assert rig["injected_lost"] > 0 and rig["injected_reordered"] > 0 and rig["injected_duplicates"] > 0
    for comp, st in h["streams"].items():
        r = rig["streams"][comp]
        assert st["duplicates"] == r["duplicates"], comp
        # a lost packet shows as a gap below the newest received one
        assert st["lost"] == sum(1 for k in r["lost_seqs"] if k < st["last_seq"]), comp
        assert r["reordered"] - 1 <= st["reordered"] <= r["reordered"], comp
    imu = h["streams"]["imu"]
    assert imu["missed"] == len(rig["streams"]["imu"]["lost_seqs"])  # each lost IMU step: no increments
    assert h["lost_packets"] == sum(s["lost"] for s in h["streams"].values()) > 0


def test_bad_targets_and_ports_are_one_line_errors(tmp_path, capsys):
    from orchestrator.cli import main

    scn_path = _scenario_file(tmp_path)
    port = _free_port()
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", port + 2))  # the altimeter's stream port
    try:
        rc = main([str(scn_path), "--duration-s", "1", "--hil", f"127.0.0.1:{port}", "--out", str(tmp_path / "h")])
    finally:
        blocker.close()
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and f"port {port + 2} (altimeter stream)" in err, err
    assert not (tmp_path / "h").exists()  # refused before anything was written
    rc = main([str(scn_path), "--hil", f"127.0.0.1:{port}", "--checkpoint-every-s", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "cannot be combined with --checkpoint-every-s" in err
    _, log = _recorded(tmp_path, 0.5)
    for target, expect in ((f"127.0.0.1:{port}", "no one listened within 0.5 s"),
                           ("no-such-host.invalid:47000", "cannot be resolved"), ("127.0.0.1:99999", "PORT from 1")):
        rc = main(["rig", str(scn_path), "--log", str(log), "--target", target, "--wait-s", "0.5"])
        err = capsys.readouterr().err
        assert rc == 2 and len(err.strip().splitlines()) == 1 and expect in err, err


def test_a_rig_of_another_packet_version_is_refused_in_one_line(tmp_path, capsys):
    from orchestrator.cli import main

    scn, log = _recorded(tmp_path, 1.0)
    port = _free_port()
    result = {}
    th = threading.Thread(target=lambda: result.update(rc=main([
        str(_scenario_file(tmp_path)), "--duration-s", "1", "--hil", f"127.0.0.1:{port}", "--out",
        str(tmp_path / "h"), "--no-plot"])))
    th.start()
    rig = _rig(_scenario_file(tmp_path), log, port, "--packet-version", "2", "--start-timeout-s", "20",
               "--wait-s", "60")
    _, rig_err = rig.communicate(timeout=120)
    th.join(timeout=120)
    err = capsys.readouterr().err
    assert result["rc"] == 2 and len(err.strip().splitlines()) == 1, err
    assert "packet version 2; this bridge speaks version 1" in err and "Traceback" not in err
    assert rig.returncode == 2 and "stopped listening before its start-point solution" in rig_err, rig_err


def test_the_replay_imu_fmu_takes_a_live_stream(tmp_path):
    """The network mode inside the replay FMU (the same block code), hosted by fmpy."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from fmus.build import build_fmu

    path = build_fmu("replay_imu", REPO / "build" / "fmus")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = [f"dv_c_mps[{k}]" for k in (1, 2, 3)] + [f"dtheta_c_rad[{k}]" for k in (1, 2, 3)] + ["dt_imu_s"]
    port = _free_port(1)
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "fmu")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="imu")
    f.instantiate()
    f.setString([vr["log_file"]], [f"udp://127.0.0.1:{port}"])
    rows = np.random.default_rng(1).normal(size=(6, 7))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    started = threading.Event()

    def start_point():  # until the FMU (binding its port in initialisation) has taken it
        while not started.is_set():
            tx.sendto(encode(1, 0, 0.0, rows[0], time.time_ns()), ("127.0.0.1", port))
            time.sleep(0.02)

    th = threading.Thread(target=start_point)
    th.start()
    try:
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
    finally:
        started.set()
        th.join()
    assert np.array_equal(f.getReal([vr[n] for n in outs]), rows[0])
    for k in range(1, 6):
        tx.sendto(encode(1, k, 0.1 * k, rows[k], time.time_ns()), ("127.0.0.1", port))
        f.doStep(0.1 * (k - 1), 0.1)
        assert np.array_equal(f.getReal([vr[n] for n in outs]), rows[k]), k
    f.terminate()
    f.freeInstance()
    tx.close()
    again = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    again.bind(("127.0.0.1", port))  # the FMU released its port at fmi2Terminate
    again.close()

