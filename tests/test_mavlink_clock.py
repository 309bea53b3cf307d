"""One clock (docs/field.md, "One clock"): the autopilot's boot clock and GPS
UTC mapped onto the receiver clock, so poses and pulses share one time base
even on a companion computer whose clock is 22 minutes off.

The arithmetic is tested with exact numbers; the end-to-end tests run the
simulated vehicle and the telemetry source over loopback UDP on a virtual
clock, with a symmetric link latency that the test itself imposes (each
datagram is handed over only once the virtual time is ``LATENCY_S`` past its
sending), so every time and count asserted is exact whatever the load.
"""
import collections
import math
import re
import select
import socket
import time

import numpy as np
import pytest

from gnuradio.gyrocopter.mavlink.clock import LinkClock, SteadyUnixClock
from gnuradio.gyrocopter.mavlink.codec import PoseAssembler
from gnuradio.gyrocopter.mavlink.link import dialect
from gnuradio.gyrocopter.mavlink.simulated_vehicle import MavlinkVehicle
from gnuradio.gyrocopter.mavlink.telemetry_source import TelemetrySource

MAV = dialect()
UNIX0 = 1_772_402_400.0          # 2026-03-01T22:00:00Z
HOST_BEHIND_S = 22 * 60.0        # the companion's clock, 22 min behind GPS time (UAV-RT)
LATENCY_S = 0.03                 # one way, both ways


def logs():
    out = []
    return out, (lambda level, text: out.append((level, text)))


# --- the arithmetic -------------------------------------------------------------------

def test_timesync_symmetric_latency_gives_the_exact_offset():
    clock = LinkClock()
    boot0 = UNIX0 - 500.0                       # the autopilot booted 500 s before UNIX0
    for k in range(5):
        t = UNIX0 + k
        ts1 = clock.timesync_request(t)
        tc1 = int(round((t + LATENCY_S - boot0) * 1e9))       # read on arrival
        assert clock.on_timesync(tc1, ts1, t + 2 * LATENCY_S)
        clock.observe(int((t + 0.5 - boot0) * 1000), t + 0.5 + LATENCY_S)
    assert clock.sync == "timesync"
    assert clock.boot_offset == pytest.approx(boot0, abs=1e-6)
    assert clock.latency_s == pytest.approx(LATENCY_S, abs=1e-6)
    assert clock.receiver_time(12_345) == pytest.approx(boot0 + 12.345, abs=1e-6)


def test_timesync_keeps_the_least_delayed_round_trip_and_bounds_asymmetry():
    rng = np.random.default_rng(7)
    clock = LinkClock()
    boot0 = UNIX0 - 100.0
    errors = []
    for k in range(16):
        t = UNIX0 + k
        up, down = rng.uniform(0.002, 0.2, size=2)        # asymmetric, jittery
        ts1 = clock.timesync_request(t)
        assert clock.on_timesync(int(round((t + up - boot0) * 1e9)), ts1, t + up + down)
        errors.append((up + down, abs((up - down) / 2)))
    best_rtt, best_err = min(errors)
    assert clock.latency_s == pytest.approx(best_rtt / 2, abs=1e-6)
    assert abs(clock.boot_offset - boot0) == pytest.approx(best_err, abs=1e-6)
    assert abs(clock.boot_offset - boot0) <= clock.latency_s


def test_receipt_fallback_is_late_by_the_smallest_delay_and_follows_drift():
    clock = LinkClock()
    boot0 = UNIX0 - 50.0
    for k in range(100):
        t = UNIX0 + 0.1 * k
        delay = 0.012 + 0.03 * ((k * 7) % 5) / 4
        clock.observe(int(round((t - boot0) * 1000)), t + delay)
    assert clock.sync == "receipt" and clock.latency_s is None
    # the minimum delay (12 ms), plus at most 200 ppm of creep over 10 s
    assert 0.012 - 1e-6 <= clock.boot_offset - boot0 <= 0.012 + 2e-4 * 10 + 1e-6


def test_timesync_answers_that_are_not_ours_or_implausible_are_rejected_and_counted():
    warnings, log = logs()
    clock = LinkClock(log=log, max_rtt_s=1.0)
    boot0 = UNIX0 - 100.0
    clock.observe(int((UNIX0 - boot0) * 1000), UNIX0 + 0.01)
    t = UNIX0 + 1.0
    assert not clock.on_timesync(0, 123, t)                       # someone's request: not used
    assert not clock.on_timesync(10**9, 123, t)                   # an answer to nobody we know
    ts1 = clock.timesync_request(t)
    assert not clock.on_timesync(int((t - boot0) * 1e9), ts1, t + 2.0)        # 2 s round trip
    ts1 = clock.timesync_request(t)
    assert not clock.on_timesync(int(t * 1e9), ts1, t + 0.02)     # UNIX ns, not boot ns
    ts1 = clock.timesync_request(t)
    assert not clock.on_timesync(-5, ts1, t + 0.02)               # negative boot time
    ts1 = clock.timesync_request(t)
    good = int((t + 0.01 - boot0) * 1e9)
    assert not clock.on_timesync(good + 10**9, ts1, t + 0.02)     # 1 s after its own stamps
    ts1 = clock.timesync_request(t)
    assert clock.on_timesync(good, ts1, t + 0.02)
    assert not clock.on_timesync(good, ts1, t + 0.03)             # the same answer replayed
    assert clock.counts["timesync"] == 1
    assert clock.counts["timesync_rejected"] == 6
    assert clock.rejections == {"unknown": 2, "rtt": 1, "range": 2, "inconsistent": 1}
    assert clock.boot_offset == pytest.approx(boot0, abs=1e-6)
    assert all(level == "warn" for level, _ in warnings[:1])


def test_system_time_utc_validated_median_and_steps():
    clock = LinkClock()
    boot0 = UNIX0 - 100.0
    assert not clock.on_system_time(0, 1000, UNIX0)                            # no GPS time
    assert not clock.on_system_time(int(3_000_000 * 1e6), 1000, UNIX0)          # 1970
    assert not clock.on_system_time(int(5e9 * 1e6), 1000, UNIX0)                # after 2100
    assert not clock.on_system_time(int(UNIX0 * 1e6), 2 ** 40, UNIX0)           # boot range
    assert clock.counts["no_gps_time"] == 1 and clock.counts["system_time_rejected"] == 3
    assert clock.utc_source == "host" and clock.utc_offset is None
    assert clock.clock_offset_s is None and clock.utc(UNIX0) == UNIX0           # host fallback
    utc0 = boot0 + HOST_BEHIND_S
    for k, jitter_ms in enumerate((0, 1, 0, 0, 1)):                             # ms truncation
        boot_ms = 100_000 + 1000 * k
        clock.on_system_time(int(round((utc0 + boot_ms / 1e3 + jitter_ms / 1e3) * 1e6)), boot_ms,
                             UNIX0)
    assert clock.utc_offset == pytest.approx(utc0, abs=1e-6)                    # the median
    clock.observe(100_000, boot0 + 100.0)                                       # boot offset boot0
    assert clock.clock_offset_s == pytest.approx(HOST_BEHIND_S, abs=1e-6)
    assert clock.utc(UNIX0) == pytest.approx(UNIX0 + HOST_BEHIND_S, abs=1e-6)
    # the GPS time steps by 2 s: the window restarts on it
    clock.on_system_time(int(round((utc0 + 2.0 + 106.0) * 1e6)), 106_000, UNIX0)
    assert clock.utc_offset == pytest.approx(utc0 + 2.0, abs=1e-6)
    report = clock.report(UNIX0)
    assert report["utc_source"] == "autopilot" and report["sync"] == "receipt"
    assert report["clock_offset_s"] == pytest.approx(HOST_BEHIND_S + 2.0, abs=1e-6)
    assert "latency_s" not in report


def test_autopilot_reboot_voids_what_was_measured_on_its_old_boot_clock():
    clock = LinkClock()
    boot0 = UNIX0 - 1000.0
    t = UNIX0
    ts1 = clock.timesync_request(t)
    clock.observe(int((t - boot0) * 1000), t + 0.01)
    assert clock.on_timesync(int((t + 0.01 - boot0) * 1e9), ts1, t + 0.02)
    clock.on_system_time(int((t + HOST_BEHIND_S) * 1e6), int((t - boot0) * 1000), t)
    # rebooted at UNIX0 + 10: its boot clock starts again from 0
    clock.observe(500, UNIX0 + 10.5 + 0.01)
    assert clock.counts["restarts"] == 1
    assert clock.sync == "receipt" and clock.utc_source == "host"
    assert clock.boot_offset == pytest.approx(UNIX0 + 10.0 + 0.01, abs=1e-6)


def test_supervise_logs_each_fallback_once_and_a_large_offset():
    warnings, log = logs()
    clock = LinkClock(log=log, utc_timeout_s=10.0)
    boot0 = UNIX0 - 100.0
    for k in range(12):
        t = UNIX0 + k
        clock.timesync_request(t)                  # never answered
        clock.observe(int((t - boot0) * 1000), t + 0.005)
        clock.supervise(t)
    texts = [text for level, text in warnings if level == "warn"]
    assert sum("no TIMESYNC answer" in t for t in texts) == 1
    assert sum("no GPS time" in t for t in texts) == 1
    clock.on_system_time(int((UNIX0 + 12 + HOST_BEHIND_S) * 1e6), int((UNIX0 + 12 - boot0) * 1000),
                         UNIX0 + 12)
    clock.supervise(UNIX0 + 12)
    clock.supervise(UNIX0 + 13)
    behind = [t for level, t in warnings if "behind" in t]
    # (mapped with the receipts alone: 5 ms of link delay inside the offset)
    assert clock.clock_offset_s == pytest.approx(HOST_BEHIND_S - 0.005, abs=1e-6)
    assert len(behind) == 1 and "1319.995 s behind" in behind[0] and "clock_offset_s" in behind[0]


def test_steady_unix_clock_never_steps_when_the_host_clock_does():
    wall = [UNIX0]
    mono = [10.0]
    clock = SteadyUnixClock(wall=lambda: wall[0], monotonic=lambda: mono[0])
    mono[0] += 5.0
    wall[0] += 5.0 - 3600.0                        # chrony steps the host clock back an hour
    assert clock() == pytest.approx(UNIX0 + 5.0)


def test_pose_assembler_refuses_absurd_telemetry():
    asm = PoseAssembler(origin=(-34.44, 148.72, 450.0))
    mav = MAV.MAVLink(None, srcSystem=1, srcComponent=1)

    def decoded(msg):
        return mav.decode(bytearray(msg.pack(mav)))

    good = decoded(MAV.MAVLink_global_position_int_message(1000, -344400000, 1487200000, 480000,
                                                             30000, 0, 0, 0, 0))
    assert asm.feed(good, UNIX0) is None
    assert asm.feed(decoded(MAV.MAVLink_attitude_message(1000, 0, 0, 0.5, 0, 0, 0.7)),
                    UNIX0) is not None
    bad = [MAV.MAVLink_global_position_int_message(1100, 1000000000, 1487200000, 480000, 30000,
                                                   0, 0, 0, 0),                  # lat 100 deg
           MAV.MAVLink_local_position_ned_message(1100, 1e30, 0, 0, 0, 0, 0),
           MAV.MAVLink_attitude_message(1200, 0, 0, 1e6, 0, 0, 0.7),              # yaw 1e6 rad
           MAV.MAVLink_attitude_message(1200, 0, 0, float("nan"), 0, 0, 0.7),
           MAV.MAVLink_attitude_message(1200, 0, 0, 0.5, 0, 0, 1e9)]              # yaw rate
    for msg in bad:
        assert asm.feed(decoded(msg), UNIX0 + 0.2) is None
    assert asm.n_bad == 4          # the LOCAL_POSITION_NED is not this assembler's source
    local = PoseAssembler(origin=None)
    assert local.feed(decoded(bad[1]), UNIX0) is None and local.n_bad == 1


# --- end to end over loopback UDP, on a virtual clock with a symmetric latency -------------

class VirtualClock:
    def __init__(self, t=1000.0):
        self.t = float(t)

    def __call__(self):
        return self.t


class LatencyWire:
    """Deliver each datagram LATENCY_S of virtual time after it was sent, and
    only then: a sender's bytes are counted, the receiver waits for every byte
    sent to it (so nothing depends on the kernel's timing), and holds each
    datagram until it is due."""

    def __init__(self, clock, latency_s):
        self.clock = clock
        self.latency_s = latency_s
        self.sent = collections.Counter()
        self.received = collections.Counter()
        self.due = collections.defaultdict(collections.deque)   # (dest, bytes) -> send times
        self.stash = {}

    def attach(self, conn):
        port = conn.port
        me = port.getsockname()
        stash = self.stash.setdefault(me, collections.deque())
        write = conn.write

        def delayed_write(buf):
            dests = list(conn.clients) if conn.udp_server else [conn.destination_addr]
            for d in dests:
                dest = (socket.gethostbyname(d[0]), d[1])
                self.sent[dest] += len(buf)
                self.due[(dest, bytes(buf))].append(self.clock.t + self.latency_s)
            write(buf)

        def delayed_recv(n=None):
            self.settle(conn)
            if not stash:
                return ""
            data, src = stash[0]
            due = self.due[(me, data)]
            if due and due[0] > self.clock.t + 1e-9:
                return ""                        # not due yet (and nothing behind it is)
            stash.popleft()
            if due:                              # (sent before the wire was attached: now)
                due.popleft()
            if conn.udp_server:
                conn.clients.add(src)
                conn.clients_last_alive[src] = time.time()
            return data

        conn.write = delayed_write
        conn.recv = delayed_recv
        return conn

    def settle(self, conn, timeout=5.0):
        """Stash every datagram sent to ``conn`` so far (and any already queued)."""
        me = conn.port.getsockname()
        end = time.monotonic() + timeout
        while True:
            if self.received[me] < self.sent[me]:
                left = end - time.monotonic()
                if left <= 0 or not select.select([conn.port], [], [], left)[0]:
                    raise AssertionError(f"{me}: {self.sent[me] - self.received[me]} bytes "
                                         f"never arrived")
            elif not select.select([conn.port], [], [], 0)[0]:
                return
            try:
                data, src = conn.port.recvfrom(65535)
            except (BlockingIOError, ConnectionRefusedError):
                continue
            self.received[me] += len(data)
            self.stash[me].append((bytes(data), src))


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ClockFlight:
    """A GUIDED vehicle spinning at 40 deg/s on this computer, whose GPS UTC is
    22 min ahead of the computer's clock, and the telemetry source reading it
    over a link with LATENCY_S each way; both stepped every 10 ms."""

    def __init__(self, **vehicle_kw):
        self.clock = VirtualClock()
        self.wire = LatencyWire(self.clock, LATENCY_S)
        port = free_udp_port()
        kw = dict(mode="GUIDED", x=100.0, y=100.0, z=30.0, telemetry_hz=10.0, step_hz=100.0,
                  utc_offset_s=HOST_BEHIND_S, host_clock=lambda now: UNIX0 + now)
        kw.update(vehicle_kw)
        self.vehicle = MavlinkVehicle([f"udpin:127.0.0.1:{port}"], clock=self.clock, **kw)
        self.vehicle.open()
        self.vehicle.last_setpoint = (0.0, 0.0, 0.0, math.radians(40.0))   # spin in place
        self.truth = []                     # (receiver time, yaw) of every vehicle step
        tick = self.vehicle.tick

        def recorded_tick(now):
            tick(now)
            self.truth.append((UNIX0 + now, self.vehicle.model.yaw))

        self.vehicle.tick = recorded_tick
        self.sampled = []                   # receiver times at which telemetry was sampled
        messages = self.vehicle._telemetry_messages

        def recorded_messages(now):
            self.sampled.append(UNIX0 + now)
            return messages(now)

        self.vehicle._telemetry_messages = recorded_messages
        self.poses, self.reports = [], []
        self.logs, log = logs()
        self.telemetry = TelemetrySource(f"udpout:127.0.0.1:{port}", self.poses.append,
                                         clock=self.clock, receipt_clock=lambda: UNIX0 + self.clock.t,
                                         on_clock=self.reports.append, log=log)
        self.telemetry.period_s = 0.01       # read every 10 ms: receipt times exact to 10 ms
        self.telemetry.open()
        # its link opened here, so that the wire delays even its first datagrams
        self.telemetry._conn = self.telemetry._open_live()
        self.telemetry._live["next_heartbeat"] = self.clock.t
        for link in self.vehicle.links + [self.telemetry._conn]:
            self.wire.attach(link)

    def run(self, seconds):
        end = self.clock.t + seconds
        while self.clock.t < end - 1e-9:
            now = self.clock.t
            self.telemetry.step(now)
            self.vehicle.step(now)
            self.clock.t = round(now + 0.01, 9)

    def heading_error_deg(self, times):
        """|pose heading - true heading| (deg) at receiver times, both interpolated."""
        pt = np.array([p["time"] for p in self.poses])
        py = np.unwrap([p["yaw"] for p in self.poses])
        tt, ty = (np.array(v) for v in zip(*self.truth))
        ty = np.unwrap(ty)
        return np.degrees(np.abs(np.interp(times, pt, py) - np.interp(times, tt, ty)))

    def close(self):
        self.telemetry.close()
        self.vehicle.close()


@pytest.fixture
def clock_flight():
    made = []

    def make(**kw):
        f = ClockFlight(**kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()


def _pose_time_errors(f, after_s=1.0):
    """Pose time minus the receiver time the vehicle sampled it at (the nearest
    sample: they are 100 ms apart)."""
    truth = np.array(f.sampled)
    out = []
    for p in f.poses:
        if p["time"] < UNIX0 + 1000.0 + after_s:
            continue
        out.append(p["time"] - truth[np.argmin(np.abs(truth - p["time"]))])
    return np.array(out)


def test_poses_land_on_the_receiver_clock_with_timesync_despite_a_host_22_min_off(clock_flight):
    f = clock_flight()
    f.run(12.0)
    assert len(f.poses) >= 105
    err = _pose_time_errors(f)
    # TIMESYNC over a symmetric 30 ms link: exact but for time_boot_ms's
    # truncation to whole ms (a pose is stamped at most 1 ms early)
    assert err.min() >= -0.001 - 1e-6 and err.max() <= 1e-6
    # what a pulse detected at any instant sees: the heading within 0.05 deg at 40 deg/s
    pulses = UNIX0 + 1000.0 + np.linspace(2.0, 11.5, 40)
    assert f.heading_error_deg(pulses).max() < 0.05
    # the autopilot's GPS UTC is 22 min ahead of the host clock: measured, not applied
    t = f.telemetry
    assert t.stats["sync"] == "timesync" and t.stats["utc_source"] == "autopilot"
    assert t.stats["clock_offset_s"] == pytest.approx(HOST_BEHIND_S, abs=0.0015)
    # one request a second with the heartbeat, every one answered (the vehicle
    # heard it first at 1000.03 s: its first SYSTEM_TIME left at 1001.0 s)
    assert t.stats["timesync"] == t.link_clock.counts["timesync_requests"] == 12
    assert f.vehicle.stats["timesync"] == 12 and t.stats["timesync_rejected"] == 0
    # the clock reports: the first with the autopilot's UTC already (the vehicle
    # greets a new peer at once, its SYSTEM_TIME with it), then every 10 s
    times = [round(r["time"] - UNIX0 - 1000.0, 6) for r in f.reports]
    assert times == [0.06, 10.06]
    assert [r["utc_source"] for r in f.reports] == ["autopilot", "autopilot"]
    gps = f.reports[0]
    assert gps["clock_offset_s"] == pytest.approx(HOST_BEHIND_S, abs=0.0015)
    assert gps["latency_s"] == pytest.approx(LATENCY_S, abs=1e-6)
    assert gps["utc"] - gps["time"] == pytest.approx(HOST_BEHIND_S, abs=0.0015)
    assert all(r["sync"] == "timesync" for r in f.reports)
    # (the first estimate, from one SYSTEM_TIME, is within the 1 ms of time_boot_ms)
    assert any(re.search(r"1320\.00\d s behind", text) for level, text in f.logs if level == "warn")


def test_without_timesync_poses_are_late_by_the_link_delay_and_it_says_so(clock_flight):
    f = clock_flight(answer_timesync=False)
    f.run(8.0)
    err = _pose_time_errors(f)
    assert err.min() >= LATENCY_S - 0.001 - 1e-6 and err.max() <= LATENCY_S + 1e-6
    assert f.heading_error_deg(UNIX0 + 1000.0 + np.linspace(2.0, 7.5, 20)).max() == \
        pytest.approx(40.0 * LATENCY_S, abs=0.06)
    t = f.telemetry
    assert t.stats["sync"] == "receipt" and t.stats["timesync"] == 0
    assert sum("no TIMESYNC answer" in text for _, text in f.logs) == 1
    # UTC - receiver is then biased by the same delay
    assert t.stats["clock_offset_s"] == pytest.approx(HOST_BEHIND_S - LATENCY_S, abs=0.0015)


def test_without_gps_time_utc_falls_back_to_the_host_clock_with_a_warning(clock_flight):
    f = clock_flight(gps_time=False)
    f.run(12.0)
    t = f.telemetry
    assert t.stats["utc_source"] == "host" and t.stats["clock_offset_s"] is None
    assert t.stats["sync"] == "timesync"
    assert sum("no GPS time" in text for level, text in f.logs if level == "warn") == 1
    assert f.reports and all(r["utc_source"] == "host" and r["clock_offset_s"] == 0.0
                             for r in f.reports)
    assert np.abs(_pose_time_errors(f)).max() <= 0.001 + 1e-6     # poses are right anyway


def test_vehicle_answers_only_timesync_requests(clock_flight):
    f = clock_flight()
    f.run(0.5)
    n = f.vehicle.stats["timesync"]
    conn = f.telemetry._conn
    conn.mav.timesync_send(12345, 678)                 # an answer, not a request
    f.run(0.5)
    assert f.vehicle.stats["timesync"] == n
    assert f.telemetry.link_clock.rejections.get("unknown", 0) == 0


# --- the recording stores the offset ----------------------------------------------------

def test_sigmf_sink_records_the_first_gps_clock_offset(tmp_path):
    import json

    import pmt
    from gnuradio import blocks, gr

    from gnuradio.gyrocopter.pmtdict import to_pmt
    from gnuradio.gyrocopter.sigmf_sink_block import sigmf_sink

    base = str(tmp_path / "flight")
    tb = gr.top_block()
    src = blocks.vector_source_c([0j] * 1000, repeat=True)
    sink = sigmf_sink(base, 250e3, 150.1e6, tag_freqs=[150.1e6], start_epoch=UNIX0)
    tb.connect(src, sink)
    post = sink.to_basic_block()._post
    port = pmt.intern("clock_offset")
    for msg in (to_pmt({"time": UNIX0, "clock_offset_s": 0.0, "utc_source": "host",
                        "sync": "receipt"}),                                   # not recorded
                pmt.intern("garbage"),
                to_pmt({"time": UNIX0, "clock_offset_s": float("nan"), "utc_source": "autopilot"}),
                to_pmt({"time": UNIX0, "clock_offset_s": 1e12, "utc_source": "autopilot"}),
                to_pmt({"time": UNIX0 + 1, "clock_offset_s": 1320.0004, "utc_source": "autopilot",
                        "sync": "timesync"}),
                to_pmt({"time": UNIX0 + 11, "clock_offset_s": 1320.0009, "utc_source": "autopilot",
                        "sync": "timesync"})):
        post(port, msg)
    tb.start()
    end = time.monotonic() + 20.0
    while (sink.clock_offset_s is None or sink.n_bad_clock < 3) and time.monotonic() < end:
        time.sleep(0.01)
    tb.stop()
    tb.wait()
    assert sink.n_bad_clock == 3
    with open(base + ".sigmf-meta") as fh:
        meta = json.load(fh)
    assert meta["global"]["gyrocopter:clock_offset_s"] == pytest.approx(1320.0004)


def test_sigmf_sink_without_gps_time_records_no_offset(tmp_path):
    import json

    from gnuradio.gyrocopter.pmtdict import to_pmt
    from gnuradio.gyrocopter.sigmf_sink_block import sigmf_sink

    base = str(tmp_path / "flight")
    sink = sigmf_sink(base, 250e3, 150.1e6, start_epoch=UNIX0)
    sink._handle_clock_offset(to_pmt({"time": UNIX0, "clock_offset_s": 0.0, "utc_source": "host"}))
    sink.stop()
    with open(base + ".sigmf-meta") as fh:
        meta = json.load(fh)
    assert "gyrocopter:clock_offset_s" not in meta["global"] and sink.n_bad_clock == 0


def test_a_better_clock_never_publishes_poses_out_of_order():
    # the first TIMESYNC answer moves the mapping 0.25 s earlier (the link's
    # delay, no longer in it): a pose that would go back in time is held back
    poses = []
    src = TelemetrySource("udpin:127.0.0.1:14550", poses.append)
    mav = MAV.MAVLink(None, srcSystem=1, srcComponent=1)

    def msg(m):
        return mav.decode(bytearray(m.pack(mav)))

    boot0 = UNIX0 - 0.95                     # the true receiver - boot offset
    src._handle(msg(MAV.MAVLink_local_position_ned_message(1000, 0, 0, -30, 0, 0, 0)),
                UNIX0 + 0.3, 0.0, in_order=True)
    for boot_ms, receipt in ((1000, 0.3), (1100, 0.4)):     # 0.25 s late
        src._handle(msg(MAV.MAVLink_attitude_message(boot_ms, 0, 0, 0.1, 0, 0, 0)),
                    UNIX0 + receipt, 0.0, in_order=True)
    assert [round(p["time"] - UNIX0, 6) for p in poses] == [0.3, 0.4]
    ts1 = src.link_clock.timesync_request(UNIX0 + 0.5)
    tc1 = int(round((UNIX0 + 0.51 - boot0) * 1e9))
    src._handle(msg(MAV.MAVLink_timesync_message(tc1, ts1)), UNIX0 + 0.52, 0.0, in_order=True)
    assert src.link_clock.sync == "timesync"
    for boot_ms, receipt in ((1200, 0.85), (1400, 1.05)):
        src._handle(msg(MAV.MAVLink_attitude_message(boot_ms, 0, 0, 0.1, 0, 0, 0)),
                    UNIX0 + receipt, 0.0, in_order=True)
    assert [round(p["time"] - UNIX0, 6) for p in poses] == [0.3, 0.4, 0.45]
    assert src.stats["out_of_order"] == 1
