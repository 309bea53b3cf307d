"""MAVLink -> pose: conversions, replay on the receiver clock, pacing, clock
gating, and a garbled or lost link survived (live UDP on loopback)."""
import math
import os
import shutil
import socket
import threading
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from gnuradio.gyrocopter.core import frames  # noqa: E402
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim import scripted_track  # noqa: E402
from gnuradio.gyrocopter.mavlink.telemetry_source import TelemetrySource, is_replay  # noqa: E402
from gnuradio.gyrocopter.mavlink.codec import PoseAssembler  # noqa: E402
from gnuradio.gyrocopter.recordings.tlog_io import tlog_poses, write_tlog  # noqa: E402

ORIGIN = (-34.44, 148.72, 480.0)
START = 1_772_402_400.0          # 2026-03-01T22:00:00Z


@pytest.fixture(scope="module")
def tlog(tmp_path_factory):
    sc = default_scenario()
    track = scripted_track(sc, 4.0)
    path = str(tmp_path_factory.mktemp("tlog") / "flight.tlog")
    write_tlog(path, track, ORIGIN, START)
    return path, track


def _mav():
    return mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def test_assembler_ned_to_enu_and_yaw():
    asm = PoseAssembler(origin=None)          # LOCAL_POSITION_NED
    mav = _mav()
    assert asm.feed(mav.attitude_encode(1000, 0, 0, 0.3, 0, 0, 0.1), 10.0) is None  # no position yet
    asm.feed(mav.local_position_ned_encode(1000, 10.0, 20.0, -30.0, 1.0, 2.0, -0.5), 10.0)
    pose = asm.feed(mav.attitude_encode(1200, 0.0, 0.0, 3.5, 0.0, 0.0, 0.7), 10.2)
    # NED (10 N, 20 E, 30 up) -> ENU (20, 10, 30); extrapolated 0.2 s with v_ENU = (2, 1, 0.5)
    assert pose["x"] == pytest.approx(20.0 + 2.0 * 0.2)
    assert pose["y"] == pytest.approx(10.0 + 1.0 * 0.2)
    assert pose["z"] == pytest.approx(30.0 + 0.5 * 0.2)
    assert pose["yaw"] == pytest.approx(3.5 - 2 * math.pi, abs=1e-6)   # wrapped to [-pi, pi)
    assert pose["yaw_rate"] == pytest.approx(0.7, abs=1e-6)
    assert pose["time"] == pytest.approx(10.2)


def test_assembler_global_about_origin_and_autopilot_clock():
    asm = PoseAssembler(origin=ORIGIN)
    mav = _mav()
    lat, lon, alt = frames.enu_to_geodetic(150.0, -70.0, 55.0, *ORIGIN)
    asm.feed(mav.global_position_int_encode(5000, int(round(float(lat) * 1e7)),
                                            int(round(float(lon) * 1e7)),
                                            int(round(float(alt) * 1000)), 55000, 0, 0, 0, 0), 100.08)
    # the attitude arrives 50 ms late: its time comes from time_boot_ms, mapped
    # with the least-delayed offset (100.08 - 5.0), not from its arrival
    pose = asm.feed(mav.attitude_encode(5040, 0, 0, 0.0, 0, 0, 0), 100.17)
    assert pose["x"] == pytest.approx(150.0, abs=0.02)
    assert pose["y"] == pytest.approx(-70.0, abs=0.02)
    assert pose["z"] == pytest.approx(55.0, abs=0.01)
    assert pose["time"] == pytest.approx(100.12)


def test_autopilot_clock_mapping_survives_jitter_and_drift():
    # autopilot clock 50 ppm slow, link latency 5-60 ms: the least-delayed
    # offset with its 200 ppm creep keeps the pose times within a few ms of
    # the truth over an hour (stamping on receipt would be off by ~30 ms)
    rng = np.random.default_rng(4)
    asm = PoseAssembler(origin=None)
    mav = _mav()
    errors = []
    for k in range(0, 3600 * 10, 7):          # ~5000 messages over an hour
        true_t = 1000.0 + 0.1 * k
        boot_ms = int(round(true_t * (1 - 50e-6) * 1000.0)) - 900_000
        receipt = true_t + rng.uniform(0.005, 0.060)
        asm.feed(mav.local_position_ned_encode(boot_ms, 0, 0, 0, 0, 0, 0), receipt)
        pose = asm.feed(mav.attitude_encode(boot_ms, 0, 0, 0, 0, 0, 0), receipt)
        errors.append(pose["time"] - true_t)
    errors = np.array(errors[100:])
    assert np.all(errors > 0.0)
    assert np.max(errors) < 0.015


def test_assembler_follows_one_system():
    asm = PoseAssembler(origin=None)
    ours = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    other = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)

    def packed(mav, msg):       # as received: the header carries the sender
        return mav.decode(bytearray(msg.pack(mav)))

    asm.feed(packed(ours, ours.local_position_ned_encode(100, 1.0, 2.0, -3.0, 0, 0, 0)), 1.0)
    asm.feed(packed(other, other.local_position_ned_encode(100, 50.0, 50.0, -9.0, 0, 0, 0)), 1.0)
    pose = asm.feed(packed(ours, ours.attitude_encode(100, 0, 0, 0.2, 0, 0, 0)), 1.0)
    assert (pose["x"], pose["y"], pose["z"]) == (2.0, 1.0, 3.0)
    assert asm.feed(packed(other, other.attitude_encode(100, 0, 0, 0.2, 0, 0, 0)), 1.0) is None
    assert asm.n_other_system == 2


def test_assembler_rejects_bad_position_source():
    with pytest.raises(ValueError, match="position_source"):
        PoseAssembler(position_source="gps")
    with pytest.raises(ValueError, match="origin"):
        PoseAssembler(origin=None, position_source="global")


def test_is_replay():
    assert is_replay("x.tlog") and not is_replay("udpin:0.0.0.0:14550")
    assert not is_replay("/dev/ttyACM0")


def test_replay_on_recording_clock(tlog):
    path, track = tlog
    poses = tlog_poses(path, origin=ORIGIN, start_time=START)
    np.testing.assert_allclose([p["time"] for p in poses], track.time, atol=2e-6)
    # default start time: the first record
    shifted = tlog_poses(path, origin=ORIGIN, start_time=START - 2.5)
    assert shifted[0]["time"] == pytest.approx(2.5, abs=2e-6)


def _collect(source_kwargs, path):
    got = []
    src = TelemetrySource(path, lambda p: got.append((time.monotonic(), p)), **source_kwargs)
    return src, got


def test_paced_replay_is_never_early(tlog):
    path, track = tlog
    src, got = _collect({"origin": ORIGIN, "start_time": START, "pace": 4.0}, path)
    wall0 = time.monotonic()
    src.start()
    src.join(10.0)
    assert src.stats["finished"]
    assert len(got) == len(track)
    # the schedule starts at the first record (after the thread has opened
    # the log); relative to it, a paced pose is never delivered before its
    # scaled time. On this shared 2-core machine allow generous lateness.
    w0, p0 = got[0][0], got[0][1]["time"]
    lag = np.array([(w - w0) - (p["time"] - p0) / 4.0 for w, p in got])
    assert lag.min() > -0.02
    assert np.median(lag) < 0.25
    total = got[-1][0] - w0
    assert total == pytest.approx((track.time[-1] - track.time[0]) / 4.0, abs=0.5)
    assert w0 - wall0 < 5.0


def test_clock_gating_bounds_the_replay(tlog):
    path, track = tlog
    src, got = _collect({"origin": ORIGIN, "start_time": START, "pace": 0.0, "max_lead_s": 1.0},
                        path)
    src.advance_clock(0.0)
    src.start()
    time.sleep(0.4)
    assert max(p["time"] for _, p in got) <= 1.0 + 1e-6
    assert not src.stats["finished"]
    src.advance_clock(2.0)
    time.sleep(0.4)
    assert 2.9 <= max(p["time"] for _, p in got) <= 3.0 + 1e-6
    src.advance_clock(100.0)
    src.join(5.0)
    assert src.stats["finished"] and len(got) == len(track)
    src.stop()


def test_garbled_tlog_is_survived(tlog, tmp_path):
    path, track = tlog
    bad = str(tmp_path / "garbled.tlog")
    shutil.copyfile(path, bad)
    data = bytearray(open(bad, "rb").read())
    rng = np.random.default_rng(0)
    for pos in rng.integers(1000, len(data) - 1000, 8):
        data[pos:pos + 40] = rng.integers(0, 256, 40, dtype=np.uint8).tobytes()
    open(bad, "wb").write(bytes(data))
    logs = []
    src, got = _collect({"origin": ORIGIN, "start_time": START, "pace": 0.0,
                         "log": lambda level, text: logs.append((level, text))}, bad)
    src.start()
    src.join(10.0)
    assert src.stats["finished"]
    assert len(got) >= 0.8 * len(track)
    for _, p in got:
        assert all(math.isfinite(v) for v in p.values())


def _free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_live_udp_link_lost_garbled_and_restored():
    port = _free_udp_port()
    logs = []
    got = []
    src = TelemetrySource(f"udpin:127.0.0.1:{port}", got.append, origin=None,
                          link_timeout_s=0.4,
                          log=lambda level, text: logs.append((level, text)))
    src.start()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = _mav()

    def send_burst(n, boot_ms0):
        for k in range(n):
            ms = boot_ms0 + 40 * k
            for msg in (mav.local_position_ned_encode(ms, 1.0 * k, 2.0, -30.0, 0, 0, 0),
                        mav.attitude_encode(ms, 0, 0, 0.1 * k, 0, 0, 0.7)):
                tx.sendto(msg.pack(mav), ("127.0.0.1", port))
            time.sleep(0.01)

    try:
        time.sleep(0.3)
        send_burst(20, 1000)
        tx.sendto(b"\xfd\x09garbage-that-is-not-mavlink" * 4, ("127.0.0.1", port))
        time.sleep(1.0)                       # silence: the link is reported lost
        send_burst(20, 3000)
        time.sleep(0.3)
    finally:
        src.stop()
        tx.close()
    assert len(got) >= 30
    assert got[0]["z"] == pytest.approx(30.0)       # NED down -30 -> ENU up 30
    assert src.stats["link_lost"] >= 1
    texts = " ".join(t for _, t in logs)
    assert "link lost" in texts and "restored" in texts
    assert src.stats["bad_data"] >= 1 and "garbled" in texts


# --- bad time stamps and bytes never stall the source (issue: bad data) -----------------

def _records(path):
    from gnuradio.gyrocopter.recordings.tlog_io import TlogReader
    return [(stamp, bytes(msg.get_msgbuf())) for stamp, msg in TlogReader(path)]


def _write_records(path, records):
    import struct
    with open(path, "wb") as f:
        for stamp, frame in records:
            f.write(struct.pack(">Q", int(round(stamp * 1e6))) + frame)


def _attitude_index(records, which):
    dec = mavlink.MAVLink(None)
    idx = [k for k, (_, fr) in enumerate(records) if dec.decode(bytearray(fr)).get_type() == "ATTITUDE"]
    return idx[which]


def _replay_gated(path, step=0.5, lead=1.0):
    """Replay as the replay flowgraph does, bounded by a consumer clock that
    advances only once the source has delivered everything up to it: a stall
    is a failure (timeout), passing never depends on timing."""
    got = []
    src = TelemetrySource(path, got.append, origin=ORIGIN, start_time=START, pace=0.0,
                          max_lead_s=lead)
    src.advance_clock(0.0)
    src.start()
    t = 0.0
    try:
        while not src.stats["finished"]:
            deadline = time.monotonic() + 10.0
            while not (src.stats["finished"] or (got and got[-1]["time"] >= t + lead - 0.2)):
                assert time.monotonic() < deadline, f"replay stalled with the clock at {t} s"
                time.sleep(0.005)
            t += step
            src.advance_clock(t)
    finally:
        src.stop()
    return src, got


def test_one_future_record_is_skipped_and_never_stalls_the_replay(tlog, tmp_path):
    from gnuradio.gyrocopter.recordings.telemetry_scan import scan_tlog
    path, track = tlog
    records = _records(path)
    k = _attitude_index(records, len(track) // 2)
    records[k] = (records[k][0] + 1e6, records[k][1])            # 11.6 days ahead
    bad = str(tmp_path / "future.tlog")
    _write_records(bad, records)
    scan = scan_tlog(bad, START, ORIGIN, duration_s=4.0)
    assert scan.n_poses == len(track) - 1
    assert scan.defects["jump"] == 1 and sum(scan.defects.values()) == 1
    assert scan.summary()["defects"]["jump"] == 1
    assert any("1 record(s) more than 60 s ahead" in issue for issue in scan.issues)
    src, got = _replay_gated(bad)
    assert src.stats["finished"] and len(got) == len(track) - 1
    assert src.stats["time_defects"]["jump"] == 1
    np.testing.assert_allclose([p["time"] for p in got], scan.poses["time"], atol=1e-9)


def test_backwards_and_garbage_time_stamps_are_skipped_and_counted(tlog, tmp_path):
    path, track = tlog
    records = _records(path)
    k1, k2, k3 = (_attitude_index(records, n) for n in (10, 40, 70))
    records[k1] = (records[k1][0] - 1e6, records[k1][1])          # backwards
    records[k2] = (0.0, records[k2][1])                           # no date at all
    records[k3] = (2.0 ** 63 / 1e6, records[k3][1])               # garbage
    bad = str(tmp_path / "stamps.tlog")
    _write_records(bad, records)
    poses = tlog_poses(bad, origin=ORIGIN, start_time=START)
    assert len(poses) == len(track) - 3
    from gnuradio.gyrocopter.recordings.tlog_io import TlogReader
    reader = TlogReader(bad)
    list(reader)
    assert reader.defects == {"garbled": 0, "garbage_time": 2, "backwards": 1, "jump": 0,
                              "resync": 0}


def test_a_real_clock_step_is_followed_after_a_few_records(tlog, tmp_path):
    path, track = tlog
    records = _records(path)
    k = len(records) // 2
    stepped = records[:k] + [(s + 3600.0, fr) for s, fr in records[k:]]
    bad = str(tmp_path / "step.tlog")
    _write_records(bad, stepped)
    from gnuradio.gyrocopter.recordings.tlog_io import RESYNC_RECORDS, TlogReader
    reader = TlogReader(bad)
    out = list(reader)
    assert reader.defects["resync"] == 1 and reader.defects["jump"] == RESYNC_RECORDS
    assert len(out) == len(records) - RESYNC_RECORDS
    assert out[-1][0] == pytest.approx(records[-1][0] + 3600.0)


def test_random_bytes_inserted_cost_only_their_records(tlog, tmp_path):
    from gnuradio.gyrocopter.recordings.telemetry_scan import scan_tlog
    path, track = tlog
    data = bytearray(open(path, "rb").read())
    rng = np.random.default_rng(1)
    for pos in sorted(rng.integers(100, len(data) - 100, 8), reverse=True):
        data[pos:pos] = rng.integers(0, 256, int(rng.integers(5, 60)), dtype=np.uint8).tobytes()
    bad = str(tmp_path / "inserted.tlog")
    open(bad, "wb").write(bytes(data))
    scan = scan_tlog(bad, START, ORIGIN, duration_s=4.0)
    # each insertion breaks at most the record it lands in (and its pose)
    assert scan.n_poses >= len(track) - 8
    assert 1 <= scan.defects["garbled"] <= 8
    src, got = _replay_gated(bad)
    assert src.stats["finished"] and len(got) == scan.n_poses
    times = np.array([p["time"] for p in got])
    assert np.all(np.diff(times) > 0)
    # every pose delivered is the truth at its time
    np.testing.assert_allclose(times, track.time[np.searchsorted(track.time, times - 1e-6)],
                               atol=2e-6)
