"""The commander against the simulated MAVLink vehicle process on loopback UDP."""
import json
import math
import os
import socket
import subprocess
import sys
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")
from pymavlink import mavutil  # noqa: E402

from gnuradio.gyrocopter.mavlink.commander import SetpointCommander  # noqa: E402


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def vehicle_process(request):
    """`gyrocopter vehicle` as a separate process; yields (port, autopilot)."""
    autopilot, *extra = getattr(request, "param", "ardupilot").split()
    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "vehicle",
         "--listen", f"udpin:127.0.0.1:{port}", "--autopilot", autopilot,
         "--x", "100", "--y", "200", "--z", "30", "--duration", "40", "--json", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(0.8)      # let it bind
    assert proc.poll() is None, proc.stderr.read()
    yield port, autopilot, proc
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def local_ned(cmd, timeout=3.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = cmd.vehicle.get("LOCAL_POSITION_NED")
        if msg is not None:
            return msg
        time.sleep(0.05)
    raise AssertionError("no LOCAL_POSITION_NED from the vehicle")


def wait_for(predicate, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return time.monotonic()
        time.sleep(0.05)
    return None


def pose_of(cmd):
    """The commander's pose port fed from the vehicle's own LOCAL_POSITION_NED (ENU)."""
    lp = cmd.vehicle["LOCAL_POSITION_NED"]
    return {"time": 0.0, "x": lp.y, "y": lp.x, "z": -lp.z, "yaw": 0.0, "vx": lp.vy, "vy": lp.vx,
            "vz": -lp.vz}


def test_setpoints_followed_then_hold_on_silence(vehicle_process):
    port, _, proc = vehicle_process
    cmd = SetpointCommander(f"udpout:127.0.0.1:{port}", enable=True, autopilot="ardupilot",
                            setpoint_timeout_s=0.5, set_mode=True, mode_delay_s=0.0).start()
    try:
        start = local_ned(cmd)
        assert start.x == pytest.approx(200.0, abs=0.5) and start.y == pytest.approx(100.0, abs=0.5)
        assert start.z == pytest.approx(-30.0, abs=0.5)
        sp = {"time": 0.0, "vx": 4.0, "vy": 0.0, "vz": 0.0, "yaw_rate": math.radians(40.0),
              "mode": "continuous", "target_tag": 0}
        t0 = time.monotonic()
        engaged = None
        # the commander requests GUIDED at the vehicle's first heartbeat and moves it
        # from the heartbeat that shows GUIDED on: 3.5 s of motion from then
        while engaged is None or time.monotonic() - engaged < 3.5:
            cmd.submit_pose(pose_of(cmd))
            cmd.submit(dict(sp, time=time.monotonic() - t0))
            if engaged is None and cmd.state == "engaged":
                engaged = time.monotonic()
            # generous: a loaded machine delays the process, not the logic
            assert time.monotonic() - t0 < 30.0, cmd.status_log
            time.sleep(0.1)
        hb = cmd.vehicle["HEARTBEAT"]
        assert hb.custom_mode == 4                             # GUIDED accepted
        moving = local_ned(cmd)
        assert moving.vy == pytest.approx(4.0, abs=0.4)        # east in NED = ENU vx
        assert abs(moving.vx) < 0.4
        assert moving.y > start.y + 5.0
        att = cmd.vehicle["ATTITUDE"]
        assert att.yawspeed == pytest.approx(math.radians(40.0), abs=0.05)
        gpi = cmd.vehicle["GLOBAL_POSITION_INT"]
        assert gpi.relative_alt == pytest.approx(30000, abs=500)
        # planner silence: the commander holds, the vehicle stops (how soon, on a
        # virtual clock, is tests/test_flight_safety.py's: wall time here only bounds
        # the wait, so a loaded machine cannot fail it)
        t_hold = wait_for(lambda: cmd.submit_pose(pose_of(cmd)) or cmd.stats["hold_sent"] > 0, 10.0)
        assert t_hold is not None
        t_stop = wait_for(lambda: math.hypot(cmd.vehicle["LOCAL_POSITION_NED"].vx,
                                             cmd.vehicle["LOCAL_POSITION_NED"].vy) < 0.3, 10.0)
        assert t_stop is not None
        assert abs(cmd.vehicle["ATTITUDE"].yawspeed) < 0.1
    finally:
        cmd.stop()
    proc.terminate()
    out, _ = proc.communicate(timeout=5)
    assert '"setpoints"' in out.strip().splitlines()[-1]


@pytest.mark.parametrize("vehicle_process", ["px4"], indirect=True)
def test_px4_offboard_entered_after_setpoint_stream(vehicle_process):
    port, _, _ = vehicle_process
    cmd = SetpointCommander(f"udpout:127.0.0.1:{port}", enable=True, autopilot="px4",
                            set_mode=True, mode_delay_s=1.2).start()
    try:
        ok = wait_for(lambda: "HEARTBEAT" in cmd.vehicle
                      and cmd.vehicle["HEARTBEAT"].custom_mode == 0x00060000, 6.0)
        assert ok is not None, cmd.acks
    finally:
        cmd.stop()


@pytest.mark.parametrize("vehicle_process", ["ardupilot --disarmed"], indirect=True)
def test_never_arms_nor_asks_a_disarmed_vehicle(vehicle_process):
    port, _, proc = vehicle_process
    mav = mavutil.mavlink
    cmd = SetpointCommander(f"udpout:127.0.0.1:{port}", enable=True, set_mode=True,
                            mode_delay_s=0.0).start()
    try:
        seen = wait_for(lambda: "HEARTBEAT" in cmd.vehicle and cmd.state == "disarmed", 6.0)
        assert seen is not None, cmd.status_log
        time.sleep(1.5)
        assert not cmd.vehicle["HEARTBEAT"].base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        assert cmd.vehicle["HEARTBEAT"].custom_mode == 5                # still LOITER
        assert cmd.stats["mode_requests"] == 0 and cmd.acks == {}
    finally:
        cmd.stop()
    proc.terminate()
    out, _ = proc.communicate(timeout=5)
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["armed"] is False and summary["stats"]["commands"] == 0


def test_no_commands_without_enable(vehicle_process):
    port, _, _ = vehicle_process
    cmd = SetpointCommander(f"udpout:127.0.0.1:{port}", enable=False).start()
    cmd.submit({"time": 0.0, "vx": 4.0, "vy": 0.0, "vz": 0.0, "yaw_rate": 0.5,
                "mode": "continuous", "target_tag": 0})
    # a passive listener sees the vehicle still in its start mode, hovering
    link = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=200)

    def receive(kind):
        # a udpin vehicle answers whichever peer sent to it last, and the commander's
        # heartbeats also reach it: keep announcing ourselves until one arrives
        end = time.monotonic() + 15.0
        while time.monotonic() < end:
            link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                    mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            msg = link.recv_match(type=kind, blocking=True, timeout=0.3)
            if msg is not None:
                return msg
        return None
    try:
        hb = receive("HEARTBEAT")
        time.sleep(1.0)
        lp = receive("LOCAL_POSITION_NED")
    finally:
        link.close()
        cmd.stop()
    assert hb is not None and hb.custom_mode != 4
    assert lp is not None and math.hypot(lp.vx, lp.vy) < 0.05


def test_telemetry_on_udpout_reaches_a_udpin_vehicle(vehicle_process):
    """TelemetrySource on `udpout` sends a heartbeat, so a `udpin` autopilot
    learns its address and streams telemetry back on the same link."""
    from gnuradio.gyrocopter.mavlink.telemetry_source import TelemetrySource

    port, _, _ = vehicle_process
    poses = []
    src = TelemetrySource(f"udpout:127.0.0.1:{port}", poses.append, origin=None)
    src.start()
    try:
        wait_for(lambda: len(poses) >= 3, 6.0)
    finally:
        src.stop()
    assert len(poses) >= 3, "no poses: the vehicle never learned the telemetry address"
    # the vehicle starts at ENU (100, 200, 30)
    assert poses[-1]["x"] == pytest.approx(100.0, abs=2.0)
    assert poses[-1]["y"] == pytest.approx(200.0, abs=2.0)
