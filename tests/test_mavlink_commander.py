"""mavlink_commander core: the bytes it sends, decoded by pymavlink on loopback."""
import math
import os
import socket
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


@pytest.fixture
def autopilot():
    """A fake autopilot: a pymavlink udpin endpoint that records what arrives."""
    port = free_udp_port()
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1,
                                      source_component=1)
    yield port, link
    link.close()


def collect(link, seconds, types=None):
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        msg = link.recv_match(type=types, blocking=True, timeout=0.05)
        if msg is not None and msg.get_type() != "BAD_DATA":
            out.append((time.monotonic(), msg))
    return out


def test_enu_to_ned_conversion():
    vn, ve, vd, yr = setpoint_to_ned(setpoint(vx=3.0, vy=-4.0, vz=0.5, yaw_rate=0.7))
    assert (vn, ve, vd, yr) == (-4.0, 3.0, -0.5, 0.7)


def test_setpoint_bytes_frame_mask_signs_units_and_rate(autopilot):
    port, link = autopilot
    cmd = SetpointCommander(f"udpout:127.0.0.1:{port}", enable=True, autopilot="ardupilot",
                            rate_hz=10.0, setpoint_timeout_s=5.0, mode_delay_s=0.0).start()
    try:
        cmd.submit(setpoint())
        msgs = collect(link, 2.0)
    finally:
        cmd.stop()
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
    modes = [m for _, m in msgs if m.get_type() == "COMMAND_LONG"
             and m.command == MAV.MAV_CMD_DO_SET_MODE]
    assert modes and modes[0].param2 == 4                     # ArduCopter GUIDED
    assert m.get_msgbuf()[0] == 0xFD                          # MAVLink 2 framing


def test_px4_offboard_requested_after_streaming(autopilot):
    port, link = autopilot
    cmd = SetpointCommander(f"udpout:127.0.0.1:{port}", enable=True, autopilot="px4",
                            mode_delay_s=1.0).start()
    try:
        msgs = collect(link, 2.0)
    finally:
        cmd.stop()
    first_sp = min(t for t, m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED")
    modes = [(t, m) for t, m in msgs if m.get_type() == "COMMAND_LONG"]
    assert modes, "no DO_SET_MODE sent"
    t_mode, m = modes[0]
    assert m.command == MAV.MAV_CMD_DO_SET_MODE and m.param2 == 6      # PX4 OFFBOARD
    assert t_mode - first_sp >= 0.9                                    # streamed >= 1 s first


def test_silence_streams_hold_within_timeout(autopilot):
    port, link = autopilot
    cmd = SetpointCommander(f"udpout:127.0.0.1:{port}", enable=True, set_mode=False,
                            setpoint_timeout_s=0.5).start()
    try:
        cmd.submit(setpoint(vx=5.0, vy=0.0, vz=0.0))
        t_last = time.monotonic()
        msgs = collect(link, 1.5, types="SET_POSITION_TARGET_LOCAL_NED")
    finally:
        cmd.stop()
    moving = [t for t, m in msgs if m.vy == pytest.approx(5.0)]
    # (hold is also what streams before the first setpoint arrives)
    holding = [t for t, m in msgs if m.vx == m.vy == m.vz == 0.0 and m.yaw_rate == 0.0
               and moving and t > min(moving)]
    assert moving and holding
    assert min(holding) - t_last <= 1.0
    assert max(moving) < min(holding)      # once holding, the stale command is never resent


def test_enable_false_sends_nothing(autopilot):
    port, link = autopilot
    cmd = SetpointCommander(f"udpout:127.0.0.1:{port}", enable=False, arm=True).start()
    try:
        cmd.submit(setpoint())
        msgs = collect(link, 1.0)
    finally:
        cmd.stop()
    assert msgs == []
    assert cmd.stats["sent"] == 0 and cmd.stats["heartbeats"] == 0


def test_bad_parameters_and_setpoints():
    with pytest.raises(ValueError, match="rate_hz"):
        SetpointCommander("udpout:127.0.0.1:1", rate_hz=2.0)
    with pytest.raises(ValueError, match="autopilot"):
        SetpointCommander("udpout:127.0.0.1:1", autopilot="inav")
    cmd = SetpointCommander("udpout:127.0.0.1:1")
    with pytest.raises(MessageError, match="mode"):
        cmd.submit(setpoint(mode="fly"))
    assert cmd.current_setpoint()["mode"] == "hold"
