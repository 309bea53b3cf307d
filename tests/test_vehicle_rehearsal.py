"""`gyrocopter vehicle` fit for a rehearsal with a ground station: parameters
(list / read / set), AUTOPILOT_VERSION, an empty mission list, FTP refused
with a NAK, GPS_RAW_INT and SYS_STATUS, a new peer greeted at once, and the
options that make each pre-flight check fail. pymavlink over loopback UDP
(and MAVProxy, when requirements-mavproxy.txt is installed)."""
import json
import os
import shutil
import subprocess
import sys
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")
from pymavlink import mavutil  # noqa: E402

from gnuradio.gyrocopter.mavlink.params import DEFAULTS, parse_assignment  # noqa: E402
from gnuradio.gyrocopter.mavlink.simulated_vehicle import MavlinkVehicle  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_mavlink_vehicle import free_udp_port  # noqa: E402

GCS = 255


@pytest.fixture
def rig(request):
    """A vehicle thread on udpin and a ground station (system 255) on udpout."""
    kwargs = getattr(request, "param", {})
    port = free_udp_port()
    vehicle = MavlinkVehicle(connections=(f"udpin:127.0.0.1:{port}",), **kwargs)
    vehicle.start()
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=GCS,
                                     source_component=190)
    yield vehicle, gcs
    gcs.close()
    vehicle.stop()


def receive(gcs, kind, timeout=3.0, where=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = gcs.recv_match(type=kind, blocking=True, timeout=0.1)
        if msg is not None and (where is None or where(msg)):
            return msg
    return None


def hello(gcs):
    gcs.mav.heartbeat_send(6, 8, 0, 0, 0)   # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID


def param_name(msg):
    name = msg.param_id
    return name.decode() if isinstance(name, bytes) else name


def test_first_heartbeat_of_a_new_peer_is_answered_at_once(rig):
    _, gcs = rig
    time.sleep(0.2)                           # the vehicle's thread is serving
    t0 = time.monotonic()
    hello(gcs)
    hb = receive(gcs, "HEARTBEAT", timeout=3.0)
    assert hb is not None
    # the 1 Hz heartbeat would take up to 1 s; the greeting comes with the next step
    assert time.monotonic() - t0 < 0.5


def test_mode_request_before_detection_is_obeyed(rig):
    # a ground station that has not seen a heartbeat yet addresses system 0
    # (broadcast), as pymavlink does before it knows its target
    vehicle, gcs = rig
    hello(gcs)
    gcs.mav.command_long_send(0, 0, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                              mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 0, 0, 0, 0, 0)
    ack = receive(gcs, "COMMAND_ACK", where=lambda m: m.command == 176)
    assert ack is not None and ack.result == 0
    assert receive(gcs, "HEARTBEAT", where=lambda m: m.custom_mode == 4) is not None
    assert vehicle.mode == "GUIDED"


def test_parameters_list_read_and_set(rig):
    vehicle, gcs = rig
    hello(gcs)
    gcs.mav.param_request_list_send(1, 1)
    names = set()
    count = None
    end = time.monotonic() + 5
    while time.monotonic() < end and (count is None or len(names) < count):
        msg = receive(gcs, "PARAM_VALUE", timeout=1.0)
        if msg is None:
            break
        names.add(param_name(msg))
        count = msg.param_count
    assert names == set(DEFAULTS["ardupilot"]) and count == len(names)

    gcs.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
    msg = receive(gcs, "PARAM_VALUE", where=lambda m: param_name(m) == "GUID_TIMEOUT")
    assert msg is not None and msg.param_value == pytest.approx(3.0)

    gcs.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 2.0, 9)
    msg = receive(gcs, "PARAM_VALUE", where=lambda m: param_name(m) == "GUID_TIMEOUT"
                  and m.param_value == pytest.approx(2.0))
    assert msg is not None
    assert vehicle.guided_timeout_s == pytest.approx(2.0)    # the model obeys it too

    # an unknown name is not answered, as an autopilot does; a NaN is not stored
    gcs.mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    gcs.mav.param_set_send(1, 1, b"FENCE_RADIUS", float("nan"), 9)
    msg = receive(gcs, "PARAM_VALUE", where=lambda m: param_name(m) == "FENCE_RADIUS")
    assert msg is not None and msg.param_value == pytest.approx(1600.0)
    assert receive(gcs, "PARAM_VALUE", timeout=0.5,
                   where=lambda m: param_name(m) == "NO_SUCH_PARAM") is None
    assert vehicle.stats["params_unknown"] >= 1


def test_version_empty_mission_and_ftp_refused(rig):
    vehicle, gcs = rig
    hello(gcs)
    m = mavutil.mavlink
    gcs.mav.command_long_send(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0,
                              m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    version = receive(gcs, "AUTOPILOT_VERSION")
    assert version is not None and version.capabilities & m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert not version.capabilities & m.MAV_PROTOCOL_CAPABILITY_FTP
    for mission_type in (0, 1):               # mission and fence
        gcs.mav.mission_request_list_send(1, 1, mission_type)
        count = receive(gcs, "MISSION_COUNT", where=lambda c: c.mission_type == mission_type)
        assert count is not None and count.count == 0
    # OpenFileRO (4) of the parameter file, seq 7, session 0
    request = bytearray(251)
    request[0:2] = (7).to_bytes(2, "little")
    request[3], request[4] = 4, 17
    request[12:29] = b"@PARAM/param.pck\x00"
    gcs.mav.file_transfer_protocol_send(0, 1, 1, list(request))
    reply = receive(gcs, "FILE_TRANSFER_PROTOCOL")
    assert reply is not None
    payload = bytes(reply.payload)
    assert int.from_bytes(payload[0:2], "little") == 8        # answers seq + 1
    assert payload[3] == 129 and payload[5] == 4 and payload[4] == 1   # NAK of OpenFileRO
    assert payload[12] == 7                                            # UnknownCommand
    assert reply.target_system == GCS and vehicle.stats["ftp_refused"] == 1


@pytest.mark.parametrize("rig", [{"gps_fix": 1, "battery_pct": 12.0}], indirect=True)
def test_gps_fix_and_battery_are_reported_as_set(rig):
    _, gcs = rig
    hello(gcs)
    gps = receive(gcs, "GPS_RAW_INT")
    sys_status = receive(gcs, "SYS_STATUS")
    assert gps is not None and gps.fix_type == 1 and gps.satellites_visible == 0
    assert sys_status is not None and sys_status.battery_remaining == 12


@pytest.mark.parametrize("rig", [{}], indirect=True)
def test_default_gps_is_a_3d_fix_at_the_vehicle(rig):
    vehicle, gcs = rig
    hello(gcs)
    gps = receive(gcs, "GPS_RAW_INT")
    assert gps is not None and gps.fix_type == 3
    assert gps.lat * 1e-7 == pytest.approx(vehicle.origin[0], abs=1e-4)
    assert gps.lon * 1e-7 == pytest.approx(vehicle.origin[1], abs=1e-4)


@pytest.mark.parametrize("rig", [{"heartbeat": False}], indirect=True)
def test_no_heartbeat_option_sends_none(rig):
    _, gcs = rig
    hello(gcs)
    assert receive(gcs, "GPS_RAW_INT") is not None      # it is there, but silent
    assert receive(gcs, "HEARTBEAT", timeout=2.5) is None


def test_param_option_parsing_and_bad_values():
    assert parse_assignment("guid_timeout=10") == ("GUID_TIMEOUT", 10.0)
    for bad in ("GUID_TIMEOUT", "=3", "GUID_TIMEOUT=abc", "GUID_TIMEOUT=nan",
                "A_NAME_LONGER_THAN_16=1"):
        with pytest.raises(ValueError, match="--param"):
            parse_assignment(bad)
    with pytest.raises(ValueError, match="gps_fix"):
        MavlinkVehicle(gps_fix=9)
    with pytest.raises(ValueError, match="battery_pct"):
        MavlinkVehicle(battery_pct=150.0)


def test_cli_param_reaches_the_wire():
    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "vehicle", "--quiet",
         "--listen", f"udpin:127.0.0.1:{port}", "--param", "GUID_TIMEOUT=10",
         "--duration", "20"], stderr=subprocess.PIPE, text=True)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=GCS)
    try:
        msg = None
        end = time.monotonic() + 15
        while msg is None and time.monotonic() < end:
            hello(gcs)
            gcs.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
            msg = receive(gcs, "PARAM_VALUE", timeout=0.5)
        assert msg is not None, "no PARAM_VALUE from gyrocopter vehicle"
        assert msg.param_value == pytest.approx(10.0)
    finally:
        gcs.close()
        proc.terminate()
        proc.wait(10)
    bad = subprocess.run([sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "vehicle",
                          "--param", "GUID_TIMEOUT=x", "--duration", "1"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--param" in bad.stderr and len(bad.stderr.splitlines()) == 1


@pytest.mark.parametrize("refuse, result", [(False, 0), (True, 3)])
def test_cli_answers_guided_limits_or_refuses_them(refuse, result):
    # ArduPilot's MAV_CMD_DO_GUIDED_LIMITS (222): accepted, or UNSUPPORTED as ArduCopter
    # answers it in GUIDED outside a mission (docs/field.md "Autopilot backstops")
    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "vehicle", "--json",
         "--listen", f"udpin:127.0.0.1:{port}", "--duration", "20"]
        + (["--refuse-guided-limits"] if refuse else []),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=GCS)
    try:
        ack = None
        end = time.monotonic() + 15
        while ack is None and time.monotonic() < end:
            hello(gcs)
            gcs.mav.command_long_send(1, 1, 222, 0, 1200, 10, 60, 1363.5, 0, 0, 0)
            ack = receive(gcs, "COMMAND_ACK", timeout=0.5, where=lambda m: m.command == 222)
        assert ack is not None, "no COMMAND_ACK for DO_GUIDED_LIMITS from gyrocopter vehicle"
        assert ack.result == result
    finally:
        gcs.close()
        proc.send_signal(2)                  # SIGINT: the summary is printed
        out, _ = proc.communicate(timeout=20)
    summary = json.loads(out.strip().splitlines()[-1])
    if refuse:
        assert summary["guided_limits"] is None
    else:
        assert summary["guided_limits"] == {"timeout_s": 1200.0, "alt_min_m": 10.0,
                                            "alt_max_m": 60.0, "horiz_max_m": 1363.5}


MAVPROXY = shutil.which("mavproxy.py") or (
    os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
    if os.path.exists(os.path.join(os.path.dirname(sys.executable), "mavproxy.py")) else None)


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy (requirements-mavproxy.txt) not installed")
def test_mavproxy_connects_fetches_parameters_without_ftp_timeout(tmp_path):
    port = free_udp_port()
    vehicle = MavlinkVehicle(connections=(f"udpin:127.0.0.1:{port}",))
    vehicle.start()
    try:
        proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master=udpout:127.0.0.1:{port}",
             "--non-interactive", "--streamrate=-1", f"--state-basedir={tmp_path}"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=str(tmp_path))
        ok = False
        end = time.monotonic() + 40
        while time.monotonic() < end:
            if vehicle.stats["params_sent"] >= len(DEFAULTS["ardupilot"]):
                ok = True
                time.sleep(6.0)                # long enough for an FTP timeout to print
                break
            time.sleep(0.2)
        proc.terminate()
        out, _ = proc.communicate(timeout=20)
    finally:
        vehicle.stop()
    assert ok, f"MAVProxy did not fetch the parameters:\n{out}"
    assert "Detected vehicle 1:1" in out and "Received 15 parameters" in out, out
    assert "FTP: request timed out" not in out and vehicle.stats["ftp_refused"] >= 1, out
    assert "fence breach" not in out, out     # SYS_STATUS reports a healthy fence
