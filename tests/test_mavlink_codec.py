"""mavlink.codec: the one pose <-> telemetry encoding (tlog writer and simulated
vehicle), and the MAVLink boundary: only mavlink/ imports pymavlink."""
import ast
import math
import os

import pytest

from gnuradio.gyrocopter.core import frames
from gnuradio.gyrocopter.mavlink.codec import (MAX_TILT_RAD, PoseAssembler, TelemetryEncoder,
                                               clamp_int, setpoint_from_ned, setpoint_to_ned)
from gnuradio.gyrocopter.mavlink.link import dialect
from gnuradio.gyrocopter.mavlink import modes

ORIGIN = (-34.44, 148.72, 480.0)


def _roundtrip(encoder, **pose):
    mav = dialect().MAVLink(None, srcSystem=1, srcComponent=1)
    fields = encoder.fields(12_345, **pose)
    decoded = [mav.decode(bytearray(m.pack(mav))) for m in encoder.messages(fields)]
    return fields, decoded


def test_encode_decode_round_trip_enu_ned_geodetic():
    enc = TelemetryEncoder(ORIGIN)
    fields, (lpn, gpi, att) = _roundtrip(enc, x=150.0, y=-70.0, z=55.0, yaw=math.radians(-30.0),
                                        vx=3.0, vy=-4.0, vz=0.5, yaw_rate=0.7)
    assert (lpn.x, lpn.y, lpn.z) == pytest.approx((-70.0, 150.0, -55.0))    # NED
    assert (lpn.vx, lpn.vy, lpn.vz) == pytest.approx((-4.0, 3.0, -0.5))
    assert (gpi.vx, gpi.vy, gpi.vz) == (-400, 300, -50)                       # cm/s NED
    assert gpi.hdg == 33000                                                  # -30 deg -> 330.00
    assert gpi.relative_alt == 55000
    assert att.yaw == pytest.approx(math.radians(-30.0), abs=1e-6)
    asm = PoseAssembler(origin=ORIGIN)
    asm.feed(gpi, 100.0)
    pose = asm.feed(att, 100.0)
    assert (pose["x"], pose["y"], pose["z"]) == pytest.approx((150.0, -70.0, 55.0), abs=0.02)
    assert pose["yaw_rate"] == pytest.approx(0.7, abs=1e-6)


def test_integer_fields_are_clamped_never_unpackable():
    # the tlog writer clamped int16 velocities, the simulated vehicle did not (a
    # 400 m/s velocity made struct.pack raise in its loop): the codec clamps
    enc = TelemetryEncoder(ORIGIN)
    fields, (_, gpi, _) = _roundtrip(enc, x=0.0, y=0.0, z=1e9, yaw=0.0, vx=400.0, vy=-1e6,
                                     vz=float("nan"), yaw_rate=0.0)
    assert (gpi.vx, gpi.vy, gpi.vz) == (-32768, 32767, 0)
    assert gpi.relative_alt == 2 ** 31 - 1
    assert list(clamp_int([1e40, -1e40, float("inf"), 2.5], (-5, 5))) == [5, -5, 5, 2]


def test_attitude_roll_and_pitch_reach_the_pose_and_a_wild_one_is_dropped():
    # the airframe's tilt goes to the pulses (docs/architecture.md "Attitude"), as
    # ATTITUDE has it; an ATTITUDE tilted beyond MAX_TILT_RAD is corrupt: dropped, counted
    enc = TelemetryEncoder(ORIGIN)
    _, (_, gpi, att) = _roundtrip(enc, x=10.0, y=20.0, z=60.0, yaw=0.3, vx=8.0, vy=0.0, vz=0.0,
                                  yaw_rate=0.7, roll=0.12, pitch=-0.21)
    asm = PoseAssembler(origin=ORIGIN)
    asm.feed(gpi, 100.0)
    pose = asm.feed(att, 100.0)
    assert (pose["roll"], pose["pitch"]) == pytest.approx((0.12, -0.21), abs=1e-6)
    _, (_, _, wild) = _roundtrip(enc, x=10.0, y=20.0, z=60.0, yaw=0.3, vx=8.0, vy=0.0, vz=0.0,
                                 yaw_rate=0.7, roll=MAX_TILT_RAD + 0.05, pitch=0.0)
    bad = asm.n_bad
    assert asm.feed(wild, 100.1) is None
    assert asm.n_bad == bad + 1


def test_heading_centidegrees_in_frames():
    assert list(frames.heading_to_centidegrees([0.0, -math.pi, math.radians(359.996)])) == [0, 18000, 0]


def test_setpoint_ned_round_trip():
    sp = {"vx": 3.0, "vy": -4.0, "vz": 0.5, "yaw_rate": 0.7}
    assert setpoint_to_ned(sp) == (-4.0, 3.0, -0.5, 0.7)
    assert setpoint_from_ned(*setpoint_to_ned(sp)) == (3.0, -4.0, 0.5, 0.7)


def test_modes():
    assert modes.custom_mode("ardupilot", "GUIDED") == 4
    assert modes.custom_mode("px4", "OFFBOARD") == 0x00060000
    assert modes.custom_mode("px4", "AUTO_LOITER") == modes.px4_custom_mode(4, 3)
    assert modes.is_control_mode("px4", 0x00060000) and not modes.is_control_mode("px4", 0x00030000)
    assert modes.set_mode_params("px4", "OFFBOARD") == (6.0, 0.0)
    assert modes.mode_name("ardupilot", 5) == "LOITER"
    with pytest.raises(ValueError, match="mode"):
        modes.custom_mode("ardupilot", "WARP")


def _package_root():
    import gnuradio.gyrocopter as pkg
    return os.path.dirname(pkg.__file__)


def test_only_the_mavlink_boundary_imports_pymavlink():
    root = _package_root()
    offenders = []
    for dirpath, _, files in os.walk(root):
        for name in files:
            if not name.endswith(".py") or name.startswith("qa_"):
                continue
            path = os.path.join(dirpath, name)
            rel = os.path.relpath(path, root)
            if rel.startswith("mavlink" + os.sep) or name.endswith("_block.py"):
                continue
            with open(path) as f:
                tree = ast.parse(f.read(), rel)
            for node in ast.walk(tree):
                mods = []
                if isinstance(node, ast.Import):
                    mods = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module:
                    mods = [node.module]
                if any(m.split(".")[0] == "pymavlink" for m in mods):
                    offenders.append(rel)
    assert offenders == [], f"pymavlink imported outside mavlink/ and *_block.py: {offenders}"
