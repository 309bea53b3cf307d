"""Flight safety at the MAVLink boundary (docs/field.md, "Flight safety"): the
commander never fights the pilot, never dies, never obeys a stranger.

Every test runs the real commander, telemetry source and simulated vehicle
over loopback UDP with real MAVLink bytes, but on a virtual clock that the
test advances: each actor's ``step(now)`` is called at its own period, and
before each step every datagram already sent to the actor is waited for and
handed to it (``Wire`` counts the bytes each socket was sent and has read).
So every assertion on times and counts is exact, whatever the machine's
load: nothing depends on thread scheduling.
"""
import collections
import math
import os
import select
import socket
import threading
import time

import pytest

from gnuradio.gyrocopter.mavlink.commander import HOLD, SetpointCommander
from gnuradio.gyrocopter.mavlink.limits import Airframe, planner_warnings
from gnuradio.gyrocopter.mavlink.link import dialect, import_mavutil
from gnuradio.gyrocopter.mavlink.modes import custom_mode
from gnuradio.gyrocopter.mavlink.simulated_vehicle import MavlinkVehicle, PilotEvent
from gnuradio.gyrocopter.mavlink.telemetry_source import TelemetrySource
from gnuradio.gyrocopter.planning.planner import Planner

mavutil = import_mavutil()
MAV = dialect()
UNIX0 = 1_772_402_400.0


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class VirtualClock:
    def __init__(self, t=1000.0):
        self.t = float(t)

    def __call__(self):
        return self.t


class Wire:
    """Loopback delivery made deterministic: count bytes sent to each address,
    and before an actor steps, wait for (and stash) every datagram sent to it."""

    def __init__(self):
        self.sent = collections.Counter()
        self.received = collections.Counter()
        self.stash = {}
        self.conns = []

    @staticmethod
    def addr(conn):
        return conn.port.getsockname()

    def attach(self, conn):
        port = conn.port
        me = self.addr(conn)
        stash = self.stash.setdefault(me, collections.deque())
        write = conn.write

        def counted_write(buf):
            if conn.udp_server:
                dests = list(conn.clients)
            else:
                dests = [conn.destination_addr]
            for d in dests:
                self.sent[(socket.gethostbyname(d[0]), d[1])] += len(buf)
            write(buf)

        def stashed_recv(n=None):
            if stash:
                data, src = stash.popleft()
            else:
                try:
                    data, src = port.recvfrom(65535)
                except (BlockingIOError, ConnectionRefusedError):
                    return ""
                self.received[me] += len(data)
            if conn.udp_server:
                conn.clients.add(src)
                conn.clients_last_alive[src] = time.time()
            return data

        conn.write = counted_write
        conn.recv = stashed_recv
        self.conns.append(conn)
        return conn

    def settle(self, conn, timeout=5.0):
        """Wait until ``conn`` has (in its stash) every byte sent to it so far."""
        me = self.addr(conn)
        stash = self.stash[me]
        port = conn.port
        end = time.monotonic() + timeout
        while self.received[me] < self.sent[me]:
            left = end - time.monotonic()
            if left <= 0 or not select.select([port], [], [], left)[0]:
                raise AssertionError(f"{me}: {self.sent[me] - self.received[me]} bytes never arrived")
            try:
                data, src = port.recvfrom(65535)
            except (BlockingIOError, ConnectionRefusedError):
                continue
            self.received[me] += len(data)
            stash.append((data, src))


class Loop:
    """Actors (anything with ``step(now)``, ``period_s`` and its connections)
    stepped on one virtual clock, with deterministic delivery between them."""

    def __init__(self, clock):
        self.clock = clock
        self.wire = Wire()
        self.actors = []         # [actor, conns_callable, next_due]
        self.hooks = []          # callables(now) run every tick, after the actors

    def add(self, actor, conns):
        for c in conns():
            self.wire.attach(c)
        self.actors.append([actor, conns, self.clock.t])
        return actor

    def run_until(self, t_end, dt=0.01):
        """Ticks at t, t + dt, ... < t_end (t = the clock's time on entry)."""
        while self.clock.t < t_end - 1e-9:
            now = self.clock.t
            for entry in self.actors:
                actor, conns, due = entry
                if now + 1e-9 < due:
                    continue
                for c in conns():
                    self.wire.settle(c)
                actor.step(now)
                entry[2] = round(due + actor.period_s, 9)
                if entry[2] < now:
                    entry[2] = round(now + actor.period_s, 9)
            for hook in self.hooks:
                hook(now)
            self.clock.t = round(now + dt, 9)


class Flight:
    """Vehicle with a command link (commander) and a telemetry link (telemetry
    source feeding the commander's pose port); a setpoint source feeding the
    commander at 10 Hz."""

    def __init__(self, autopilot="ardupilot", vehicle_kw=None, commander_kw=None,
                 telemetry_kw=None, setpoint=(4.0, 0.0, 0.0, math.radians(40.0)), planner=None,
                 telemetry_listens=False):
        self.clock = VirtualClock()
        self.loop = Loop(self.clock)
        cmd_port, tel_port = free_udp_port(), free_udp_port()
        self.tel_port, self.cmd_port = tel_port, cmd_port
        vkw = dict(autopilot=autopilot, x=100.0, y=100.0, z=30.0, telemetry_hz=10.0, step_hz=50.0)
        vkw.update(vehicle_kw or {})
        # telemetry_listens: the vehicle pushes telemetry to the source's udpin port
        # (where anyone on this computer can send too), else the source asks on udpout
        tel_vehicle = ("udpout" if telemetry_listens else "udpin") + f":127.0.0.1:{tel_port}"
        tel_source = ("udpin" if telemetry_listens else "udpout") + f":127.0.0.1:{tel_port}"
        self.vehicle = MavlinkVehicle([f"udpin:127.0.0.1:{cmd_port}", tel_vehicle],
                                      clock=self.clock, **vkw)
        self.vehicle.open()
        ckw = dict(enable=True, autopilot=autopilot, area=(0.0, 1000.0, 0.0, 1000.0))
        ckw.update(commander_kw or {})
        self.logs = []
        self.commander = SetpointCommander(f"udpout:127.0.0.1:{cmd_port}", clock=self.clock,
                                           log=lambda level, text: self.logs.append((level, text)),
                                           **ckw)
        self.commander.open()
        self.poses = []
        self.deliver_poses = True
        tkw = dict(origin=None, link_timeout_s=2.0)
        tkw.update(telemetry_kw or {})
        self.telemetry = TelemetrySource(tel_source, self._on_pose,
                                         clock=self.clock,
                                         receipt_clock=lambda: UNIX0 + self.clock.t, **tkw)
        self.telemetry.open()
        self.telemetry.tick(self.clock.t - 0.01)     # opens its link (and heartbeats)
        self.loop.add(self.telemetry, lambda: [self.telemetry._conn] if self.telemetry._conn else [])
        self.loop.add(self.commander, lambda: [self.commander._link])
        self.loop.add(self.vehicle, lambda: self.vehicle.links)
        self.setpoint = setpoint
        self.planner = planner
        self.feed_setpoints = True
        self.extra = []
        self._next_sp = self.clock.t
        self.last_submit = None
        self.loop.hooks.append(self._feed)

    def _on_pose(self, pose):
        self.poses.append((self.clock.t, pose))
        if self.deliver_poses:
            self.commander.submit_pose(pose, self.clock.t)

    def _feed(self, now):
        if not self.feed_setpoints or now + 1e-9 < self._next_sp:
            return
        self._next_sp = round(self._next_sp + 0.1, 9)
        if self.planner is not None:
            if not self.poses:
                return
            sp = self.planner.setpoint(self.poses[-1][1], self.poses[-1][1]["time"])
        else:
            vx, vy, vz, yr = self.setpoint
            sp = {"time": now, "vx": vx, "vy": vy, "vz": vz, "yaw_rate": yr, "mode": "continuous",
                  "target_tag": 0}
        self.commander.submit(sp, now)
        self.last_submit = now - self.t0

    @property
    def t0(self):
        return 1000.0

    def run(self, seconds):
        self.loop.run_until(self.t0 + seconds)

    def close(self):
        for actor in (self.telemetry, self.commander, self.vehicle):
            actor.close()
        for conn in self.extra:
            conn.close()

    def stranger(self, connection, system, component=1, key=None):
        """Another MAVLink sender on this computer, its bytes counted by the Wire."""
        conn = mavutil.mavlink_connection(connection, source_system=system,
                                          source_component=component)
        if key is not None:
            conn.setup_signing(key, sign_outgoing=True)
        self.loop.wire.attach(conn)
        self.extra.append(conn)
        return conn

    # -- what the vehicle received -----------------------------------------------
    def setpoints(self, t_from=-math.inf, t_to=math.inf, component=191):
        return [(t - self.t0, enu, followed) for t, sender, enu, followed in self.vehicle.setpoint_log
                if t_from <= t - self.t0 < t_to and sender[1] == component]

    def motion(self, **kw):
        return [(t, enu, f) for t, enu, f in self.setpoints(**kw) if any(v != 0.0 for v in enu)]

    def states(self):
        return [s["state"] for s in self.commander.status_log]


@pytest.fixture
def flight(request):
    made = []

    def make(**kw):
        f = Flight(**kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()


def pilot(*events):
    return {"pilot": [PilotEvent.parse(e) for e in events]}


# --- pilot takeover, mode flapping, restart -------------------------------------------

def test_pilot_takeover_ardupilot_stops_motion_and_resumes_only_when_reengaged(flight):
    # switch times just after a heartbeat (at whole seconds): the worst case
    f = flight(vehicle_kw=pilot("2.05:GUIDED", "6.05:LOITER", "12.05:GUIDED"))
    f.run(16.0)
    motion = f.motion()
    # engaged at the first heartbeat after the hand-over
    assert 2.05 < motion[0][0] <= 2.05 + 1.0 + 0.1
    # the pilot switches to LOITER at 6.05 s: motion stops within 1.5 s
    before = [t for t, _, _ in motion if t < 12.0]
    assert 6.05 < max(before) <= 6.05 + 1.0 + 0.1 <= 6.05 + 1.5
    # until re-engaged nothing at all reaches the ArduCopter from the commander
    assert f.setpoints(t_from=max(before) + 1e-6, t_to=13.0 - 1e-6) == [] or \
        min(t for t, _, _ in f.setpoints(t_from=max(before) + 1e-6)) > 12.05
    after = [t for t, _, _ in motion if t >= 12.0]
    assert 12.05 < min(after) <= 12.05 + 1.1
    # motion setpoints reach the vehicle outside GUIDED (it ignores them) only
    # until the heartbeat that shows the switch
    assert all(followed or 6.05 < t <= 6.05 + 1.1 for t, _, followed in motion)
    assert f.states() == ["waiting", "pilot", "engaged", "pilot", "engaged"]
    texts = [t for _, sender, _, t in f.vehicle.statustexts if sender == (1, 191)]
    assert any("pilot in control (LOITER)" in t for t in texts)
    assert sum("companion in control (GUIDED)" in t for t in texts) == 2
    assert f.commander.stats["mode_requests"] == 0
    assert not any(c[2] == MAV.MAV_CMD_DO_SET_MODE for c in f.vehicle.commands_log)
    assert f.commander.faults == 0
    assert any("pilot in control" in text for level, text in f.logs if level == "warn")


def test_pilot_takeover_px4_only_holds_until_reengaged(flight):
    f = flight(autopilot="px4", vehicle_kw=pilot("2.05:OFFBOARD", "6.05:POSCTL", "12.05:OFFBOARD"))
    f.run(16.0)
    sps = f.setpoints()
    motion = f.motion()
    # holds stream from the first tick, so the pilot can engage OFFBOARD at all
    assert sps[0][0] <= 0.2 and f.vehicle.mode_log[0][2] == "pilot"
    assert 2.05 < motion[0][0] <= 2.05 + 1.1
    before = [t for t, _, _ in motion if t < 12.0]
    assert 6.05 < max(before) <= 6.05 + 1.1
    between = f.setpoints(t_from=max(before) + 1e-6, t_to=12.05)
    assert between and all(enu == (0.0, 0.0, 0.0, 0.0) for _, enu, _ in between)
    # the hold stream stays above 2 Hz (10 Hz: one per period)
    times = [t for t, _, _ in between]
    assert len(times) >= 10 * (times[-1] - times[0]) - 1
    assert max(b - a for a, b in zip(times, times[1:])) <= 0.1 + 1e-6
    assert 12.05 < min(t for t, _, _ in motion if t >= 12.0) <= 12.05 + 1.1
    assert f.states() == ["waiting", "pilot", "engaged", "pilot", "engaged"]
    assert f.commander.stats["mode_requests"] == 0


def test_mode_flapping_never_moves_outside_guided(flight):
    events = []
    t = 1.3
    for k in range(16):           # GUIDED / LOITER every 0.7 s, off the heartbeat grid
        events.append(f"{t:.2f}:{'GUIDED' if k % 2 == 0 else 'LOITER'}")
        t += 0.7
    f = flight(vehicle_kw=pilot(*events))
    f.run(14.0)
    switches = [(t - f.t0, word) for t, word, why in f.vehicle.mode_log]
    assert len(switches) == 16
    for t_sp, enu, followed in f.motion():
        # a motion setpoint is only ever received in GUIDED, or within one
        # heartbeat period (+ one stream period) of leaving it
        left = [ts for ts, word in switches if ts <= t_sp]
        mode_now = [word for ts, word in switches if ts <= t_sp][-1]
        assert mode_now == 4 or t_sp - left[-1] <= 1.1
    # it never requested a mode, it only ever followed the pilot
    assert f.commander.stats["mode_requests"] == 0
    assert f.states()[0] == "waiting"
    assert all(a != b for a, b in zip(f.states(), f.states()[1:]))
    assert f.commander.faults == 0


def test_flowgraph_restarted_mid_flight_takes_no_control(flight):
    # the vehicle is already in GUIDED (a previous commander flew it); the new
    # one, even with set_mode, sends nothing until the pilot hands over again
    f = flight(vehicle_kw=dict(mode="GUIDED"), commander_kw=dict(set_mode=True))
    f.run(6.0)
    assert f.setpoints() == []
    assert f.commander.stats["mode_requests"] == 0 and f.commander.stats["sent"] == 0
    assert f.states() == ["waiting", "standby"]
    assert "without a hand-over" in f.commander.status_log[-1]["text"]
    # the heartbeats keep going (the autopilot sees its companion alive)
    assert f.commander.stats["heartbeats"] == 6


@pytest.mark.parametrize("start_mode,requests", [("LOITER", 1), ("RTL", 0), ("GUIDED", 0)])
def test_set_mode_requests_once_at_start_only_from_the_handover_mode(flight, start_mode, requests):
    f = flight(vehicle_kw=dict(mode=start_mode, **pilot("8.05:LOITER", "10.05:GUIDED",
                                                         "11.05:LOITER")),
               commander_kw=dict(set_mode=True))
    f.run(14.0)
    assert f.commander.stats["mode_requests"] == requests
    asked = [c for c in f.vehicle.commands_log if c[2] == MAV.MAV_CMD_DO_SET_MODE]
    assert len(asked) == requests
    if requests:
        assert asked[0][0] - f.t0 <= 0.2                # at start
        assert f.motion() and f.motion()[0][0] <= 1.2
    # after the pilot's takeover at 8.05 it never asks again; it follows the
    # pilot's own hand-over at 10.05 and takeover at 11.05
    assert max(t for t, _, _ in f.motion()) <= 11.05 + 1.1
    assert not f.motion(t_from=12.2)


def test_never_arms(flight):
    f = flight(vehicle_kw=dict(armed=False, **pilot("1.05:GUIDED")),
               commander_kw=dict(set_mode=True))
    f.run(5.0)
    assert not f.vehicle.armed
    assert not any(c[2] == MAV.MAV_CMD_COMPONENT_ARM_DISARM for c in f.vehicle.commands_log)
    assert f.setpoints() == [] and f.states()[-1] == "disarmed"
    assert not hasattr(f.commander, "arm")


# --- heartbeat, telemetry and setpoint loss ----------------------------------------------

def test_autopilot_heartbeat_loss_stops_motion_and_needs_a_new_handover(flight):
    f = flight(vehicle_kw=pilot("1.05:GUIDED", "4.5:heartbeat-loss:4", "11.05:LOITER",
                                "12.05:GUIDED"))
    f.run(15.0)
    motion = [t for t, _, _ in f.motion()]
    # last heartbeat at 4.0 s, none at 5..8: motion stops 1.5 s after the last one
    assert 4.0 + 1.5 - 0.1 <= max(t for t in motion if t < 11.0) <= 4.0 + 1.5 + 0.1 + 0.01
    # heartbeats return at 9 s, still GUIDED: not a hand-over, nothing sent
    assert not [t for t in motion if 5.61 < t < 12.05]
    assert f.states()[:5] == ["waiting", "pilot", "engaged", "lost", "standby"]
    assert f.states()[-1] == "engaged"
    assert 12.05 < min(t for t in motion if t > 12.0) <= 12.05 + 1.1
    assert any("autopilot lost" in t for _, _, _, t in f.vehicle.statustexts)


def test_telemetry_loss_holds_within_one_second(flight):
    # the planner keeps sending motion (it does not know); the telemetry link
    # dies at 5.0 s: the commander's pose goes stale and it holds
    f = flight(vehicle_kw=pilot("1.05:GUIDED", "5.0:link-loss:3:1"))
    f.run(10.0)
    last_pose = max(t for t, _ in f.poses if t - f.t0 < 8.0) - f.t0
    assert 4.9 <= last_pose < 5.0
    sps = f.setpoints(t_from=last_pose)
    first_hold = min(t for t, enu, _ in sps if enu == (0.0, 0.0, 0.0, 0.0))
    assert first_hold - last_pose <= 1.0
    assert all(enu == (0.0, 0.0, 0.0, 0.0) for t, enu, _ in sps if first_hold <= t < 8.0)
    # telemetry back at 8 s: motion resumes (the vehicle never left GUIDED)
    assert f.motion(t_from=8.0)
    assert f.commander.stats["pose_stale"] > 0


def test_planner_silence_holds_and_commander_silence_stops_the_vehicle(flight):
    f = flight(vehicle_kw=pilot("1.05:GUIDED"))
    f.run(4.0)
    f.feed_setpoints = False               # the planner dies after 3.9 s
    assert f.last_submit == pytest.approx(3.9)
    f.run(6.0)
    sps = f.setpoints(t_from=3.9)
    first_hold = min(t for t, enu, _ in sps if enu == (0.0, 0.0, 0.0, 0.0))
    # setpoint_timeout_s = 0.5, then the next 10 Hz tick, delivered within 10 ms
    assert 0.5 < first_hold - 3.9 <= 0.5 + 0.1 + 0.01 + 1e-6
    assert all(enu == (0.0, 0.0, 0.0, 0.0) for t, enu, _ in sps if t >= first_hold)
    # now the whole companion computer dies: the vehicle's GUID_TIMEOUT (3 s) applies
    f.feed_setpoints = True
    f.run(8.0)
    f.loop.actors = [a for a in f.loop.actors if a[0] is not f.commander]
    t_dead = f.clock.t - f.t0
    assert math.hypot(*f.vehicle.last_setpoint[:2]) > 3.0
    f.run(t_dead + 2.9)
    assert math.hypot(*f.vehicle.last_setpoint[:2]) > 3.0       # not yet
    f.run(t_dead + 3.2)
    assert f.vehicle.last_setpoint == (0.0, 0.0, 0.0, 0.0)       # stopped at 3 s


# --- limits ----------------------------------------------------------------------------

def test_absurd_and_non_finite_setpoints_are_clamped_or_held(flight):
    f = flight(vehicle_kw=pilot("1.05:GUIDED"))
    f.feed_setpoints = False
    f.run(2.5)
    cases = [((1e39, 0.0, 0.0, 0.0), "clamp"), ((0.0, -1e30, 0.0, 0.0), "clamp"),
             ((0.0, 0.0, -50.0, 1e6), "clamp"), ((float("nan"), 0.0, 0.0, 0.0), "hold"),
             ((0.0, float("inf"), 0.0, 0.0), "hold"), ((3.0, 4.0, 0.5, 0.5), "exact")]
    for k, (v, kind) in enumerate(cases):
        t = 2.5 + k
        sp = {"time": t, "vx": v[0], "vy": v[1], "vz": v[2], "yaw_rate": v[3],
              "mode": "continuous", "target_tag": 0}
        for j in range(10):
            f.commander.submit(dict(sp), f.clock.t)
            f.run(t + 0.1 * (j + 1))
        got = f.setpoints(t_from=t + 0.5, t_to=t + 1.0)
        assert got, kind
        for _, enu, _ in got:
            vx, vy, vz, yr = enu
            assert math.hypot(vx, vy) <= 12.0 + 1e-4 and abs(vz) <= 2.5 + 1e-4
            assert abs(yr) <= math.radians(90.0) + 1e-5
            if kind == "hold":
                assert enu == (0.0, 0.0, 0.0, 0.0)
            elif kind == "exact":
                assert enu == pytest.approx((3.0, 4.0, 0.5, 0.5), abs=1e-5)
        if kind == "clamp":
            assert max(max(abs(x) for x in e) for _, e, _ in got) > 2.0
    assert f.commander.stats["non_finite"] == 20 and f.commander.stats["clamped"] >= 15
    assert f.commander.faults == 0 and f.vehicle.faults == 0


def test_send_failures_never_stop_streaming_or_heartbeats(flight):
    f = flight(vehicle_kw=pilot("1.05:GUIDED"))
    f.run(3.0)
    mav = f.commander._link.mav
    real = mav.set_position_target_local_ned_send
    errors = iter([OverflowError("float too large to pack"), OSError("No buffer space"),
                   RuntimeError("driver")] * 1000)

    def failing(*args, **kw):
        if any(abs(v) > 0 for v in args[9:12]):          # motion fails, holds go out
            raise next(errors)
        return real(*args, **kw)

    mav.set_position_target_local_ned_send = failing
    hb_before = f.commander.stats["heartbeats"]
    f.run(6.0)
    assert f.commander.faults >= 28                        # 3 s of 10 Hz ticks
    assert f.commander.stats["heartbeats"] - hb_before == 3
    during = f.setpoints(t_from=3.05, t_to=6.0)
    assert during and all(enu == (0.0, 0.0, 0.0, 0.0) for _, enu, _ in during)  # holds
    mav.set_position_target_local_ned_send = real
    f.run(7.0)
    after = f.motion(t_from=6.0)
    assert after and min(t for t, _, _ in after) <= 6.0 + 0.1 + 1e-6
    assert any(level == "error" and "still running" in text for level, text in f.logs)


def test_send_failures_in_the_real_thread(tmp_path):
    """The same with the commander's own thread and wall clock: it survives."""
    port = free_udp_port()
    peer = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1,
                                      source_component=1)
    cmd = SetpointCommander(f"udpout:127.0.0.1:{port}", enable=True, autopilot="px4")
    cmd.start()
    try:
        real = cmd._link.mav.set_position_target_local_ned_send
        calls = {"n": 0}

        def failing(*args, **kw):
            calls["n"] += 1
            raise OverflowError("injected")

        cmd._link.mav.set_position_target_local_ned_send = failing
        end = time.monotonic() + 5.0
        while calls["n"] < 5 and time.monotonic() < end:
            time.sleep(0.05)
        cmd._link.mav.set_position_target_local_ned_send = real
        got = None
        end = time.monotonic() + 5.0
        while got is None and time.monotonic() < end:
            got = peer.recv_match(type="SET_POSITION_TARGET_LOCAL_NED", blocking=True, timeout=0.2)
        assert calls["n"] >= 5 and cmd.running and cmd.faults >= 5
        assert got is not None
    finally:
        cmd.stop()
        peer.close()


def test_geofence_holds_with_aggressive_planner_settings(flight):
    area = (0.0, 200.0, 0.0, 200.0)
    aggressive = dict(speed=15.0, max_accel=40.0, area=area, geofence_margin=10.0, altitude=30.0,
                      replan_s=1.0)
    airframe = Airframe(max_speed_h=15.0)
    warnings = planner_warnings(airframe, speed=15.0, max_accel=40.0, vehicle_accel=4.0)
    assert any("max_accel" in w for w in warnings)
    fence_x = 210.0

    def fly(commander_area):
        planner = Planner(**aggressive)
        # a tag believed far east, beyond the fence: the planner pushes east
        planner.update_estimate({"tag": 0, "time": 0.0, "x": 5000.0, "y": 100.0,
                                 "cov": [100.0, 0.0, 0.0, 100.0], "det_cov": 1e4,
                                 "localized": False, "n_eff": 100.0, "n_updates": 5})
        f = flight(vehicle_kw=dict(x=150.0, y=100.0, max_speed=15.0, max_accel=4.0,
                                   **pilot("1.05:GUIDED")),
                   commander_kw=dict(max_speed_h=15.0, area=commander_area, geofence_margin=10.0),
                   planner=planner)
        east = []
        f.loop.hooks.append(lambda now: east.append(f.vehicle.model.x))
        f.run(20.0)
        return max(east), f

    x_max, f = fly(area)
    assert f.motion() and f.commander.stats["fenced"] > 10
    assert x_max <= fence_x                                  # 0 m excursion
    assert x_max > fence_x - 10.0                            # and it did fly up to it
    # the same planner with the commander's fence out of the way overshoots
    x_free, _ = fly((-5000.0, 5000.0, -5000.0, 5000.0))
    assert x_free > fence_x + 3.0


# --- know your peer ----------------------------------------------------------------

def _spoofed_pose(conn, k):
    ms = 500 + 100 * k
    conn.mav.local_position_ned_send(ms, 900.0, 900.0, -80.0, 0.0, 0.0, 0.0)
    conn.mav.attitude_send(ms, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


def test_strangers_poses_commands_and_acks_are_ignored_and_counted(flight):
    f = flight(telemetry_listens=True, vehicle_kw=pilot("1.05:GUIDED"))
    other_vehicle = f.stranger(f"udpout:127.0.0.1:{f.tel_port}", system=66)
    other_part = f.stranger(f"udpout:127.0.0.1:{f.tel_port}", system=1, component=2)
    attacker = f.stranger(f"udpout:127.0.0.1:{f.cmd_port}", system=200)
    sent = {"poses": 0}

    def attack(now):
        k = int(round((now - f.t0) * 100))
        if k % 10 == 0:                    # 10 Hz, from the very first tick (it speaks first)
            for conn in (other_vehicle, other_part):
                _spoofed_pose(conn, k)
                sent["poses"] += 2
        if k % 50 == 25:                   # 2 Hz: take over the real vehicle
            attacker.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
            attacker.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0x5C7, 0, 0, 0, 10.0, 0,
                                                            0, 0, 0, 0, 0, 0)
            attacker.mav.command_long_send(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0,
                                           0, 0, 0, 0, 0, 0)

    f.loop.hooks.insert(0, attack)
    f.run(6.0)
    # the telemetry source follows the real vehicle (1/1) only
    assert len(f.poses) >= 55
    assert all(abs(p["x"] - 100.0) < 30.0 and abs(p["z"] - 30.0) < 1.0 for _, p in f.poses)
    assert f.telemetry.stats["strangers"] == sent["poses"]
    assert f.telemetry.assembler.n_other_system == 0       # never reached the assembler
    # the vehicle obeys neither the attacker's mode, setpoints nor disarm
    assert f.vehicle.armed and f.vehicle.mode == "GUIDED"     # GUIDED: the pilot's, at 1.05
    assert f.vehicle.stats["strangers"] == 36
    assert not [1 for t, sender, enu, _ in f.vehicle.setpoint_log if sender[0] == 200]
    assert max(abs(v) for v in f.vehicle.last_setpoint[:3]) <= 4.0 + 1e-6
    assert f.vehicle.mode_log[0][2] == "pilot" and len(f.vehicle.mode_log) == 1
    # the commander takes heartbeats and ACKs from 1/1 only
    spoof = dialect().MAVLink(None, srcSystem=66, srcComponent=1)
    hb = spoof.decode(bytearray(spoof.heartbeat_encode(2, 3, 128 | 1, 5, 4).pack(spoof)))
    ack = spoof.decode(bytearray(spoof.command_ack_encode(176, 0).pack(spoof)))
    state = f.commander.state
    f.commander.deliver(hb, f.clock.t)
    f.commander.deliver(ack, f.clock.t)
    assert f.commander.state == state == "engaged" and 176 not in f.commander.acks
    assert f.commander.stats["strangers"] == 2
    # its udpout socket is bound to loopback and connected to the vehicle alone
    port = f.commander._link.port
    assert port.getsockname()[0] == "127.0.0.1"
    assert port.getpeername() == ("127.0.0.1", f.cmd_port)


def test_both_blocks_heartbeat_as_companion_components(flight):
    f = flight(vehicle_kw=pilot("1.05:GUIDED"))
    f.run(3.0)
    assert f.vehicle.peers[(1, 191)] == (MAV.MAV_TYPE_ONBOARD_CONTROLLER, MAV.MAV_AUTOPILOT_INVALID)
    assert f.vehicle.peers[(1, 192)] == (MAV.MAV_TYPE_ONBOARD_CONTROLLER, MAV.MAV_AUTOPILOT_INVALID)
    assert not any(sys_id == 255 or comp == 0 for sys_id, comp in f.vehicle.peers)


def test_loopback_only_unless_allowed():
    from gnuradio.gyrocopter.mavlink.link import check_loopback
    for conn in ("udpin:0.0.0.0:14550", "udpout:192.168.1.5:14550", "tcp:10.0.0.2:5760",
                 "udpbcast:255.255.255.255:14550"):
        with pytest.raises(ValueError, match="allow_remote"):
            check_loopback(conn, False)
        check_loopback(conn, True)
    for conn in ("udpin:127.0.0.1:14550", "udpout:localhost:14550", "/dev/ttyACM0",
                 "tcp:127.0.0.1:5760"):
        check_loopback(conn, False)
    with pytest.raises(ValueError, match="allow_remote"):
        SetpointCommander("udpout:10.1.2.3:14550", enable=True).open()
    with pytest.raises(ValueError, match="allow_remote"):
        TelemetrySource("udpin:0.0.0.0:14550", lambda p: None)._open_live()
    with pytest.raises(ValueError, match="port"):
        check_loopback("udpin:127.0.0.1:99999", False)


def test_shipped_defaults_are_loopback_and_safe():
    import yaml
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    for name in ("gyrocopter_mavlink_telemetry.block.yml", "gyrocopter_mavlink_commander.block.yml"):
        with open(os.path.join(root, "grc", name)) as fh:
            params = {p["id"]: p for p in yaml.safe_load(fh)["parameters"]}
        assert params["connection"]["default"].split(":")[1] == "127.0.0.1"
        assert str(params["allow_remote"]["default"]) == "False"
        assert str(params["target_system"]["default"]) == "1"
        assert str(params["target_component"]["default"]) == "1"
        if "commander" in name:
            assert "arm" not in params and str(params["set_mode"]["default"]) == "False"
            assert str(params["enable"]["default"]) == "False"
    for example in ("gyrocopter_b200mini.grc", "gyrocopter_b200mini_gui.grc"):
        with open(os.path.join(root, "examples", example)) as fh:
            graph = yaml.safe_load(fh)
        values = {b["name"]: b["parameters"].get("value") for b in graph["blocks"]}
        assert "0.0.0.0" not in values["telemetry_link"] and "127.0.0.1" in values["telemetry_link"]
        cmd = [b for b in graph["blocks"] if b["id"] == "gyrocopter_mavlink_commander"][0]
        assert "arm" not in cmd["parameters"] and cmd["parameters"]["set_mode"] == "False"
        links = [tuple(c[:4]) for c in graph["connections"]]
        assert ("telemetry", "pose", "commander", "pose") in links
        assert ("commander", "status", "planner", "status") in links


# --- MAVLink 2 signing ---------------------------------------------------------------

@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "mavlink.key"
    path.write_text("correct horse battery staple\n")
    os.chmod(path, 0o600)
    return str(path)


def test_signing_good_bad_and_missing_signatures(flight, key_file, tmp_path):
    from gnuradio.gyrocopter.mavlink.link import load_signing_key
    key = load_signing_key(key_file)
    assert len(key) == 32
    signed = dict(signing_key_file=key_file)
    f = flight(telemetry_listens=True, vehicle_kw=dict(signed, **pilot("1.05:GUIDED")),
               commander_kw=signed, telemetry_kw=signed)
    unsigned_spoofer = f.stranger(f"udpout:127.0.0.1:{f.tel_port}", system=1)    # same ids!
    wrong_key = f.stranger(f"udpout:127.0.0.1:{f.cmd_port}", system=1, component=191,
                           key=bytes(32))
    unsigned_cmd = f.stranger(f"udpout:127.0.0.1:{f.cmd_port}", system=255)

    def attack(now):
        k = int(round((now - f.t0) * 100))
        if k % 10 == 5:
            _spoofed_pose(unsigned_spoofer, k)
            wrong_key.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0x5C7, 0, 0, 0, 10.0, 0,
                                                             0, 0, 0, 0, 0, 0)
            unsigned_cmd.mav.command_long_send(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0,
                                               0, 0, 0, 0, 0, 0)

    f.loop.hooks.insert(0, attack)
    f.run(5.04)                 # (the attack of 4.95 s delivered too)
    # good signatures: the loop works as without signing
    assert f.motion() and f.states()[-1] == "engaged"
    assert len(f.poses) >= 45 and all(abs(p["x"] - 100.0) < 30.0 for _, p in f.poses)
    # a spoofer with the vehicle's own ids but no signature gets nothing in
    assert f.telemetry.stats["unsigned"] == 2 * 50
    assert f.vehicle.stats["bad_signature"] == 50 and f.vehicle.stats["unsigned"] == 50
    assert f.vehicle.armed and not [1 for _, s_, enu, _ in f.vehicle.setpoint_log if enu[0] == 10.0]
    assert f.commander.stats["unsigned"] == 0 and f.commander.stats["bad_signature"] == 0

    # missing signatures: a commander without the key cannot command a signing vehicle
    g = flight(vehicle_kw=dict(signed, **pilot("1.05:GUIDED")))
    g.run(4.0)
    assert g.setpoints() == [] and g.commander.stats["motion_sent"] >= 18
    assert g.vehicle.stats["unsigned"] >= g.commander.stats["sent"]


def test_signature_check_refuses_replays_and_is_not_poisoned_by_forgeries(key_file):
    from gnuradio.gyrocopter.mavlink.link import SigningPolicy, load_signing_key
    key = load_signing_key(key_file)
    policy = SigningPolicy(key)

    class Receiver:
        def __init__(self):
            self.mav = dialect().MAVLink(None, 1, 1)

        def setup_signing(self, key, sign_outgoing, allow_unsigned_callback):
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = sign_outgoing
            self.mav.signing.allow_unsigned_callback = allow_unsigned_callback
            self.mav.signing.timestamp = 1000

    rx = Receiver()
    policy.install(rx)

    def frame(stamp, secret):
        tx = dialect().MAVLink(None, 7, 191)
        tx.signing.secret_key, tx.signing.sign_outgoing = secret, True
        tx.signing.link_id, tx.signing.timestamp = 3, stamp
        return bytearray(tx.heartbeat_encode(18, 8, 0, 0, 4).pack(tx))

    def accepted(buf):
        try:
            rx.mav.decode(buf)
            return True
        except Exception:  # noqa: BLE001  (pymavlink raises MAVError)
            return False

    good = frame(5000, key)
    assert accepted(good)
    assert not accepted(good)                            # the same frame again: a replay
    assert not accepted(frame(10 ** 12, bytes(32)))      # forged, far in the future
    assert accepted(frame(5002, key))                    # not poisoned by the forgery
    assert policy.counts == {"signed": 2, "unsigned": 0, "bad_signature": 2}


def test_signing_key_file_errors(tmp_path):
    from gnuradio.gyrocopter.mavlink.link import load_signing_key
    with pytest.raises(FileNotFoundError, match="signing_key_file"):
        load_signing_key(str(tmp_path / "missing"))
    empty = tmp_path / "empty"
    empty.write_text("\n")
    with pytest.raises(ValueError, match="empty"):
        load_signing_key(str(empty))
    loose = tmp_path / "loose"
    loose.write_text("pass")
    os.chmod(loose, 0o644)
    warnings = []
    load_signing_key(str(loose), lambda level, text: warnings.append(text))
    assert warnings and "chmod 600" in warnings[0]
    import hashlib
    assert load_signing_key(str(loose)) == hashlib.sha256(b"pass").digest()   # MAVProxy's key


# --- ground-station messages ---------------------------------------------------------

def test_ground_station_messages_are_rate_limited(flight):
    f = flight(vehicle_kw=pilot("1.05:GUIDED"), commander_kw=dict(gcs_rate_hz=1.0))
    f.run(1.0)
    for k in range(25):
        f.commander.submit_gcs({"text": f"tag{k} loc -34.43780 148.72250 +-34m", "severity": 6})
    f.commander.submit_gcs({"name": "tag3_rssi_long_name", "value": -71.5})
    assert f.commander.stats["gcs_dropped"] == 6              # 20 queued at most
    f.run(6.0)
    texts = [(t - f.t0, txt) for t, sender, sev, txt in f.vehicle.statustexts
             if sender == (1, 191) and txt.startswith("tag")]
    # burst of 2, then 1 per second
    assert len(texts) == 2 + 5 - 1 or len(texts) == 2 + 5
    assert texts[0][1] == "tag6 loc -34.43780 148.72250 +-34m"   # oldest dropped first
    gaps = [b - a for (a, _), (b, _) in zip(texts[1:], texts[2:])]
    assert all(g >= 1.0 - 1e-6 for g in gaps)
    with pytest.raises(Exception, match="gcs"):
        f.commander.submit_gcs({"value": 1.0})


# --- the planner hears the commander ---------------------------------------------

ESTIMATE = {"tag": 0, "time": 0.0, "x": 100.0, "y": 600.0, "cov": [400.0, 0.0, 0.0, 400.0],
            "det_cov": 1.6e5, "localized": False, "n_eff": 100.0, "n_updates": 5}


def test_planner_holds_its_plan_while_not_engaged():
    pl = Planner(area=(0.0, 1000.0, 0.0, 1000.0), altitude=30.0)
    pl.update_estimate(ESTIMATE)
    pose = {"time": 0.0, "x": 100.0, "y": 100.0, "z": 30.0, "yaw": 0.0, "vx": 0.0, "vy": 0.0}
    moving = pl.setpoint(pose, 0.0)
    assert moving["mode"] == "continuous" and moving["vy"] > 0
    pl.hold_plan(True)
    for k in range(1, 6):
        held = pl.setpoint(dict(pose, time=0.1 * k), 0.1 * k)
        assert held["mode"] == "hold" and held["vx"] == held["vy"] == held["yaw_rate"] == 0.0
    pl.hold_plan(False)
    resumed = pl.setpoint(dict(pose, time=1.0), 1.0)
    # planned again, the acceleration limit starting from the hold
    assert resumed["mode"] == "continuous" and 0 < resumed["vy"] <= pl.max_accel * 0.5 + 1e-9


def test_planner_block_status_port():
    import pmt
    from gnuradio import blocks, gr
    from gnuradio.gyrocopter import planner as planner_block
    from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt

    tb = gr.top_block()
    pl = planner_block(mode="continuous", area=(0.0, 1000.0, 0.0, 1000.0), altitude=30.0, watchdog=False)
    sink = blocks.message_debug()
    tb.msg_connect(pl, "setpoints", sink, "store")
    tb.start()
    post = pl.to_basic_block()._post

    def wait(predicate):
        end = time.monotonic() + 5.0
        while not predicate() and time.monotonic() < end:
            time.sleep(0.01)
        assert predicate()

    try:
        post(pmt.intern("estimates"), to_pmt(ESTIMATE))
        post(pmt.intern("status"), to_pmt({"state": "pilot", "text": "pilot in control (LOITER)"}))
        post(pmt.intern("status"), pmt.intern("not a dict"))
        wait(lambda: pl.n_status == 1 and pl.n_dropped == 1)
        pose = {"time": 1.0, "x": 100.0, "y": 100.0, "z": 30.0, "yaw": 0.0}
        post(pmt.intern("pose"), to_pmt(pose))
        wait(lambda: sink.num_messages() == 1)
        post(pmt.intern("status"), to_pmt({"state": "engaged"}))
        wait(lambda: pl.n_status == 2)
        post(pmt.intern("pose"), to_pmt(dict(pose, time=2.0)))
        wait(lambda: sink.num_messages() == 2)
    finally:
        tb.stop()
        tb.wait()
    held, resumed = (from_pmt(sink.get_message(i)) for i in range(2))
    assert held["mode"] == "hold"
    # (whether the estimate, on another port, was handled yet decides which)
    assert resumed["mode"] in ("continuous", "search") and resumed["yaw_rate"] > 0


# --- the simulated vehicle behaves like an autopilot ---------------------------------

def test_simulated_vehicle_validates_every_field_and_survives(flight):
    f = flight(vehicle_kw=pilot("1.05:GUIDED"))
    f.feed_setpoints = False
    tool = f.stranger(f"udpout:127.0.0.1:{f.cmd_port}", system=1, component=190)   # trusted ids
    nan, inf = float("nan"), float("inf")
    f.run(2.0)
    tool.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0x5C7, 0, 0, 0, nan, 1.0, 0, 0, 0, 0,
                                                0, 0)
    tool.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0x5F8, nan, 0, -30, 0, 0, 0, 0, 0, 0,
                                                0, 0.1)
    tool.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0x5F8, 1e30, 0, -30, 0, 0, 0, 0, 0, 0,
                                                0, 0.1)
    for params in ((1, nan, 0), (1, 99, 0), (1, inf, 0)):
        tool.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, *params, 0, 0, 0, 0)
    tool.mav.command_long_send(1, 1, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, inf)
    tool.mav.command_long_send(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, nan, 0, 0, 0, 0, 0, 0)
    tool.mav.command_long_send(1, 1, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 30, nan, 0, 0, 0, 0, 0)
    f.run(3.0)
    v = f.vehicle
    assert v.stats["setpoints_refused"] == 3
    assert not [entry for entry in v.setpoint_log if entry[1] == (1, 190)]
    assert v.stats["commands_refused"] == 6
    assert [c[3] for c in v.commands_log] == [MAV.MAV_RESULT_DENIED] * 6
    assert v.faults == 0 and v.armed and v.mode == "GUIDED" and v.telemetry_period_s == 0.1
    # and it still flies what a sound setpoint says
    f.feed_setpoints = True
    f.run(5.0)
    assert v.last_setpoint == pytest.approx((4.0, 0.0, 0.0, math.radians(40.0)), abs=1e-5)
    assert f.vehicle.model.vx == pytest.approx(4.0, abs=0.3)


def test_vehicle_cli_refuses_bad_options(capsys):
    from gnuradio.gyrocopter.cli.main import main as cli_main
    for argv in (["--x", "nan"], ["--origin", "nan,nan,0"], ["--listen", "udpin:127.0.0.1:99999"],
                 ["--listen", "udpin:0.0.0.0:14550"], ["--pilot", "soon:GUIDED"],
                 ["--max-accel", "-1"], ["--duration", "inf"]):
        try:                   # an option error exits 2 from argparse; a later one returns 2
            code = cli_main(["vehicle", "--duration", "0.1", *argv])
        except SystemExit as exc:
            code = exc.code
        assert code == 2, argv
        err = capsys.readouterr().err
        assert "Traceback" not in err and err.strip(), argv


# --- ArduPilot's second fence: MAV_CMD_DO_GUIDED_LIMITS at each hand-over ---------------

LIMITS = (1200.0, 10.0, 60.0, None)     # the site's: budget, altitude band, area-derived


def test_guided_limits_sent_at_each_handover_and_acknowledged(flight):
    reports = []
    f = flight(vehicle_kw=pilot("2.05:GUIDED", "6.05:LOITER", "9.05:GUIDED"),
               commander_kw={"guided_limits": LIMITS,
                             "on_status": lambda s: reports.append(s)})
    f.run(12.0)
    sent = [c for c in f.vehicle.commands_log if c[2] == 222]
    # once per hand-over, from the commander (component 191), each accepted
    assert [(c[1], c[3]) for c in sent] == [((1, 191), 0), ((1, 191), 0)]
    # at the heartbeat that shows the hand-over (virtual clock: exact)
    assert 2.05 < sent[0][0] - f.t0 <= 2.05 + 1.2
    assert 9.05 < sent[1][0] - f.t0 <= 9.05 + 1.2
    timeout, alt_min, alt_max, horiz = f.vehicle.guided_limits
    assert (timeout, alt_min, alt_max) == (1200.0, 10.0, 60.0)
    # the farthest corner of area + 50 m margin from the hand-over point (100, 100),
    # plus 20 m; the vehicle had flown a few metres by the second hand-over
    assert math.hypot(950.0, 950.0) + 20.0 - 30.0 < horiz < math.hypot(950.0, 950.0) + 20.0 + 30.0
    assert [r["outcome"] for r in f.commander.limits_log] == ["sent", "accepted"] * 2
    assert f.commander.stats["guided_limits_accepted"] == 2
    # announced on the status port with the gate's state (the planner keeps planning)
    limits = [r for r in reports if "guided_limits" in r]
    assert [r["state"] for r in limits] == ["engaged"] * 4
    assert limits[1]["guided_limits"]["text"].startswith("guided limits accepted: 1200 s")
    assert f.commander.faults == 0


def test_guided_limits_refused_is_a_warning_never_a_stop(flight):
    f = flight(vehicle_kw=dict(pilot("2.05:GUIDED"), refuse_guided_limits=True),
               commander_kw={"guided_limits": LIMITS})
    f.run(8.0)
    assert [c[3] for c in f.vehicle.commands_log if c[2] == 222] == [3]     # UNSUPPORTED
    assert f.vehicle.guided_limits is None
    assert [r["outcome"] for r in f.commander.limits_log] == ["sent", "refused"]
    assert f.commander.limits_log[1]["result"] == "UNSUPPORTED"
    assert any(level == "warn" and "guided limits refused (UNSUPPORTED)" in text
               for level, text in f.logs)
    texts = [t for _, sender, _, t in f.vehicle.statustexts if sender == (1, 191)]
    assert any("guided limits refused" in t for t in texts)
    # motion goes on after the refusal, and nothing is resent
    assert f.commander.state == "engaged"
    assert max(t for t, _, _ in f.motion()) > 7.5
    assert f.commander.stats["guided_limits_sent"] == 1
    assert f.commander.faults == 0


def test_guided_limits_never_to_px4_nor_without_a_handover(flight):
    px4 = flight(autopilot="px4", vehicle_kw=pilot("2.05:OFFBOARD"),
                 commander_kw={"guided_limits": LIMITS})
    px4.run(5.0)
    assert px4.states()[-1] == "engaged"
    assert not any(c[2] == 222 for c in px4.vehicle.commands_log)
    assert any("not sent to PX4" in text for _, text in px4.logs)
    # already in GUIDED when the commander starts: no hand-over, no limits
    restarted = flight(vehicle_kw={"mode": "GUIDED"}, commander_kw={"guided_limits": LIMITS})
    restarted.run(4.0)
    assert restarted.states()[-1] == "standby"
    assert not any(c[2] == 222 for c in restarted.vehicle.commands_log)


def test_guided_limits_unanswered_after_three_tries():
    clock = VirtualClock()
    logs, sent = [], []

    class Mav:
        def command_long_send(self, *args):
            sent.append((clock.t, args[2], args[4:8]))

        def statustext_send(self, severity, text):
            sent.append((clock.t, "statustext", text))

    c = SetpointCommander(enable=True, clock=clock, guided_limits={"timeout_s": 600,
                          "alt_min_m": 0, "alt_max_m": 50, "horiz_max_m": 700},
                          log=lambda level, text: logs.append((level, text)))
    c._link = type("Link", (), {"mav": Mav()})()
    c._announce("engaged", clock.t)
    c._limits_step(clock.t)                   # no pose yet: the hand-over point is unknown
    assert [s for s in sent if s[1] == 222] == []
    c.submit_pose({"time": 0.0, "x": 10.0, "y": 20.0, "z": 30.0, "yaw": 0.0}, clock.t)
    for _ in range(40):
        c._limits_step(clock.t)
        clock.t = round(clock.t + 0.1, 9)
    commands = [s for s in sent if s[1] == 222]
    assert [round(t - 1000.0, 1) for t, *_ in commands] == [0.0, 1.0, 2.0]
    assert commands[0][2] == (600.0, 0.0, 50.0, 700.0)      # an explicit horizontal limit
    assert [r["outcome"] for r in c.limits_log] == ["sent", "no answer"]
    assert any("unanswered after 3 tries" in str(s[2]) for s in sent if s[1] == "statustext")
    assert c._limits["state"] == "no answer"


@pytest.mark.parametrize("bad, word", [((1, 2), "3 or 4"), ({"timeout": 1}, "unknown key"),
                                       ((10, 60, 50), "below"), ((-1, 0, 50), "timeout_s"),
                                       (("x", 0, 50), "not a number")])
def test_guided_limits_bad_values_name_the_key(bad, word):
    with pytest.raises(ValueError, match="guided_limits") as err:
        SetpointCommander(enable=True, guided_limits=bad)
    assert word in str(err.value)
