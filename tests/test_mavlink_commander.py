"""mavlink_commander core: the bytes it sends, decoded by pymavlink on loopback."""
import math
import os
import socket
import threading
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")
from pymavlink import mavutil  # noqa: E402

from gnuradio.gyrocopter.core.messages import MessageError  # noqa: E402
from gnuradio.gyrocopter.mavlink.codec import setpoint_to_ned  # noqa: E402
from gnuradio.gyrocopter.mavlink.commander import SetpointCommander  # noqa: E402

MAV = mavutil.mavlink


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def setpoint(vx=3.0, vy=-4.0, vz=0.5, yaw_rate=math.radians(40.0), mode="continuous", tag=0):
    return {"time": 1.0, "vx": vx, "vy": vy, "vz": vz, "yaw_rate": yaw_rate, "mode": mode,
            "target_tag": tag}


class FakeAutopilot:
    """A pymavlink udpin endpoint that records what arrives and heartbeats as an
    armed autopilot (1 Hz, and at once on a mode change); DO_SET_MODE switches it."""

    def __init__(self, autopilot="ardupilot", mode=None):
        self.port = free_udp_port()
        self.link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=1,
                                               source_component=1)
        self.px4 = autopilot == "px4"
        self.mode = mode if mode is not None else (0x00030000 if self.px4 else 5)   # LOITER/POSCTL
        self.received = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def set_mode(self, word):
        with self._lock:
            self.mode = word
        self._heartbeat()

    def _heartbeat(self):
        if not self.link.clients:
            return
        ap = MAV.MAV_AUTOPILOT_PX4 if self.px4 else MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
        with self._lock:
            self.link.mav.heartbeat_send(MAV.MAV_TYPE_QUADROTOR, ap, 128 | 1, self.mode,
                                         MAV.MAV_STATE_ACTIVE)

    def _run(self):
        next_hb = time.monotonic()
        while not self._stop.is_set():
            msg = self.link.recv_match(blocking=True, timeout=0.02)
            now = time.monotonic()
            if msg is not None and msg.get_type() != "BAD_DATA":
                with self._lock:
                    self.received.append((now, msg))
                if msg.get_type() == "COMMAND_LONG" and msg.command == MAV.MAV_CMD_DO_SET_MODE:
                    word = int(msg.param2) << 16 if self.px4 else int(msg.param2)
                    self.set_mode(word)
            if now >= next_hb:
                self._heartbeat()
                next_hb = now + 1.0

    def messages(self, types=None):
        with self._lock:
            return [(t, m) for t, m in self.received if types is None or m.get_type() in types]

    def close(self):
        self._stop.set()
        self._thread.join(2.0)
        self.link.close()


@pytest.fixture
def fake():
    made = []

    def make(**kw):
        made.append(FakeAutopilot(**kw))
        return made[-1]

    yield make
    for f in made:
        f.close()


POSE = {"time": 0.0, "x": 500.0, "y": 500.0, "z": 30.0, "yaw": 0.0}


def wait_for(predicate, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_enu_to_ned_conversion():
    vn, ve, vd, yr = setpoint_to_ned(setpoint(vx=3.0, vy=-4.0, vz=0.5, yaw_rate=0.7))
    assert (vn, ve, vd, yr) == (-4.0, 3.0, -0.5, 0.7)


def test_setpoint_bytes_frame_mask_signs_units_and_rate(fake):
    ap = fake()
    cmd = SetpointCommander(f"udpout:127.0.0.1:{ap.port}", enable=True, autopilot="ardupilot",
                            rate_hz=10.0, setpoint_timeout_s=5.0, pose_timeout_s=5.0,
                            set_mode=True, mode_delay_s=0.0).start()
    try:
        cmd.submit_pose(POSE)
        cmd.submit(setpoint())
        assert wait_for(lambda: cmd.state == "engaged", 5.0), cmd.status_log
        time.sleep(2.0)
    finally:
        cmd.stop()
    msgs = ap.messages()
    sps = [(t, m) for t, m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert len(sps) >= 10
    # stream rate >= 5 Hz over the steady part
    times = [t for t, _ in sps[2:]]
    assert (len(times) - 1) / (times[-1] - times[0]) >= 5.0
    m = sps[-1][1]
    assert m.get_srcComponent() == MAV.MAV_COMP_ID_ONBOARD_COMPUTER
    assert m.coordinate_frame == MAV.MAV_FRAME_LOCAL_NED
    assert m.type_mask == 0x5C7 == 1479
    assert m.vx == pytest.approx(-4.0)     # north = ENU y
    assert m.vy == pytest.approx(3.0)      # east = ENU x
    assert m.vz == pytest.approx(-0.5)     # down = -up
    assert m.yaw_rate == pytest.approx(math.radians(40.0), rel=1e-6)   # rad/s
    assert m.target_system == 1 and m.target_component == 1
    hbs = [m for _, m in msgs if m.get_type() == "HEARTBEAT"]
    assert hbs and hbs[0].type == MAV.MAV_TYPE_ONBOARD_CONTROLLER
    assert hbs[0].get_srcSystem() == 1 and hbs[0].get_srcComponent() == 191
    modes = [m for _, m in msgs if m.get_type() == "COMMAND_LONG"
             and m.command == MAV.MAV_CMD_DO_SET_MODE]
    assert len(modes) == 1 and modes[0].param2 == 4           # ArduCopter GUIDED, once
    assert m.get_msgbuf()[0] == 0xFD                          # MAVLink 2 framing
    assert not [1 for _, m in msgs if m.get_type() == "COMMAND_LONG"
                and m.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM]


def test_px4_offboard_requested_after_streaming(fake):
    ap = fake(autopilot="px4")
    cmd = SetpointCommander(f"udpout:127.0.0.1:{ap.port}", enable=True, autopilot="px4",
                            set_mode=True, mode_delay_s=1.0).start()
    try:
        assert wait_for(lambda: ap.messages(["COMMAND_LONG"]), 5.0)
    finally:
        cmd.stop()
    msgs = ap.messages()
    first_sp = min(t for t, m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED")
    modes = [(t, m) for t, m in msgs if m.get_type() == "COMMAND_LONG"]
    assert modes, "no DO_SET_MODE sent"
    t_mode, m = modes[0]
    assert m.command == MAV.MAV_CMD_DO_SET_MODE and m.param2 == 6      # PX4 OFFBOARD
    assert t_mode - first_sp >= 0.9                                    # streamed >= 1 s first
    # before OFFBOARD only zero-velocity holds were streamed
    early = [m for t, m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and t < t_mode]
    assert early and all(m.vx == m.vy == m.vz == m.yaw_rate == 0.0 for m in early)


def test_silence_streams_hold_within_timeout(fake):
    ap = fake()
    cmd = SetpointCommander(f"udpout:127.0.0.1:{ap.port}", enable=True,
                            setpoint_timeout_s=0.5, pose_timeout_s=5.0).start()
    try:
        cmd.submit_pose(POSE)
        assert wait_for(lambda: cmd.state == "pilot", 5.0)
        ap.set_mode(4)                      # the pilot hands over (GUIDED)
        assert wait_for(lambda: cmd.state == "engaged", 5.0)
        cmd.submit(setpoint(vx=5.0, vy=0.0, vz=0.0))
        # how soon the hold comes is tested on a virtual clock (tests/test_flight_safety.py,
        # planner silence); here wall time only bounds the wait on a loaded machine
        assert wait_for(lambda: cmd.stats["motion_sent"] > 0, 10.0)
        holds_before = cmd.stats["hold_sent"]
        assert wait_for(lambda: cmd.stats["hold_sent"] > holds_before, 10.0)
        time.sleep(0.5)                     # a few more 10 Hz ticks of holding
    finally:
        cmd.stop()
    msgs = ap.messages(["SET_POSITION_TARGET_LOCAL_NED"])
    moving = [t for t, m in msgs if m.vy == pytest.approx(5.0)]
    holding = [t for t, m in msgs if m.vx == m.vy == m.vz == 0.0 and m.yaw_rate == 0.0
               and moving and t > min(moving)]
    assert moving and holding
    assert max(moving) < min(holding)      # once holding, the stale command is never resent


def test_nothing_is_sent_to_ardupilot_outside_guided(fake):
    ap = fake()                             # armed in LOITER, never handed over
    cmd = SetpointCommander(f"udpout:127.0.0.1:{ap.port}", enable=True,
                            pose_timeout_s=5.0).start()
    try:
        cmd.submit_pose(POSE)
        for _ in range(15):
            cmd.submit(setpoint())
            time.sleep(0.1)
    finally:
        cmd.stop()
    assert ap.messages(["SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG"]) == []
    assert ap.messages(["HEARTBEAT"]) and cmd.state == "pilot"


def test_enable_false_sends_nothing(fake):
    ap = fake()
    cmd = SetpointCommander(f"udpout:127.0.0.1:{ap.port}", enable=False, set_mode=True).start()
    try:
        cmd.submit(setpoint())
        time.sleep(1.0)
    finally:
        cmd.stop()
    assert ap.messages() == []
    assert cmd.stats["sent"] == 0 and cmd.stats["heartbeats"] == 0
    assert cmd.status_log[-1]["state"] == "disabled"


def test_bad_parameters_and_setpoints():
    with pytest.raises(ValueError, match="rate_hz"):
        SetpointCommander("udpout:127.0.0.1:1", rate_hz=2.0)
    with pytest.raises(ValueError, match="autopilot"):
        SetpointCommander("udpout:127.0.0.1:1", autopilot="inav")
    with pytest.raises(ValueError, match="handover_mode"):
        SetpointCommander("udpout:127.0.0.1:1", handover_mode="GUIDED")
    with pytest.raises(ValueError, match="max_decel"):
        SetpointCommander("udpout:127.0.0.1:1", max_decel=0.0)
    with pytest.raises(ValueError, match="geofence|area"):
        SetpointCommander("udpout:127.0.0.1:1", area=(0.0, -1.0, 0.0, 1.0))
    with pytest.raises(TypeError):
        SetpointCommander("udpout:127.0.0.1:1", arm=True)          # there is no arming
    cmd = SetpointCommander("udpout:127.0.0.1:1")
    with pytest.raises(MessageError, match="mode"):
        cmd.submit(setpoint(mode="fly"))
    assert cmd.current_setpoint()["mode"] == "hold"
    cmd.submit(setpoint(vx=float("nan")))                         # non-finite: a hold
    assert cmd.current_setpoint()["mode"] == "hold" and cmd.stats["non_finite"] == 1
