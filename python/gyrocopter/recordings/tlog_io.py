"""MAVLink telemetry logs (.tlog): write a simulated flight, read a real one.

A .tlog (what MAVProxy and QGroundControl write) is a sequence of records,
each an 8-byte big-endian timestamp (microseconds since the UNIX epoch, the
time the message was received) followed by the raw MAVLink packet
(``msg.get_msgbuf()``). pymavlink's ``mavutil.mavlink_connection(path)``
reads them (``msg._timestamp``), as do mavlogdump.py and MAVProxy
(docs/field.md, "MAVLink facts").

``write_tlog`` writes a simulated flight (HEARTBEAT and SYSTEM_TIME at 1 Hz;
ATTITUDE, LOCAL_POSITION_NED and GLOBAL_POSITION_INT at the track's rate,
MAVLink 2), encoded by ``mavlink.codec.TelemetryEncoder`` like the
simulated vehicle's telemetry; ``tlog_poses`` turns a log into ENU poses
with ``mavlink.codec.PoseAssembler``, the logic of the ``mavlink_telemetry``
block. This module imports no pymavlink itself: the MAVLink boundary is
``mavlink/`` (docs/architecture.md).
"""
from __future__ import annotations

import math
import os
import struct

import numpy as np

from ..core.files import refuse_overwrite
from ..mavlink.codec import PoseAssembler, TelemetryEncoder, tilt_from_acceleration
from ..mavlink.link import dialect, import_mavutil
from ..mavlink.modes import ARDUCOPTER_GUIDED

def _track_tilt(track):
    """Roll and pitch (rad) for the track's horizontal acceleration (codec.tilt_from_acceleration)."""
    if len(track) < 3:
        z = np.zeros(len(track))
        return z, z
    vx, vy, _, _ = track.velocity(track.time)
    return tilt_from_acceleration(np.gradient(vx, track.time), np.gradient(vy, track.time),
                                  track.yaw)


def write_tlog(path, track, origin, start_epoch, force=False, system_id=1, component_id=1,
               boot_offset_s=30.0):
    """Write the PoseTrack ``track`` (times on the receiver clock, 0 = recording
    start) as a MAVLink 2 .tlog.

    ``origin``: (lat_deg, lon_deg, alt_m) of the ENU origin (alt AMSL).
    ``start_epoch``: UNIX time of receiver time 0; record timestamps are
    start_epoch + t. ``boot_offset_s``: the autopilot booted this long before
    the recording started (time_boot_ms = (t + boot_offset_s) * 1000).
    Returns the number of messages written.
    """
    refuse_overwrite(path, force, what="a telemetry log")
    mavlink = dialect()
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    t = track.time
    vx, vy, vz, yaw_rate = track.velocity(t)
    roll, pitch = _track_tilt(track)
    boot_ms = np.round((t + boot_offset_s) * 1000.0).astype(np.int64)
    stamps = np.round((start_epoch + t) * 1e6).astype(np.int64)
    encoder = TelemetryEncoder(origin)
    fields = encoder.fields(boot_ms, track.x, track.y, track.z, track.yaw, vx, vy, vz, yaw_rate,
                            roll, pitch)
    count = 0
    tmp = path + ".partial"
    with open(tmp, "wb") as f:
        def put(stamp_us, msg):
            nonlocal count
            msg.pack(mav)
            f.write(struct.pack(">Q", int(stamp_us)) + msg.get_msgbuf())
            count += 1

        next_second = math.floor(t[0])
        for k in range(t.size):
            if t[k] >= next_second:
                put(stamps[k], mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                    | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED,
                    ARDUCOPTER_GUIDED, mavlink.MAV_STATE_ACTIVE, 3))
                put(stamps[k], mavlink.MAVLink_system_time_message(int(stamps[k]), int(boot_ms[k])))
                next_second += 1
            for msg in encoder.messages(fields, k):
                put(stamps[k], msg)
    os.replace(tmp, path)
    return count


def read_tlog(path, types=None):
    """Yield (timestamp_s, msg) from a .tlog (pymavlink), optionally only some types."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"tlog not found: {path}")
    conn = import_mavutil().mavlink_connection(path, robust_parsing=True)
    try:
        while True:
            msg = conn.recv_match(type=types)
            if msg is None:
                break
            yield float(msg._timestamp), msg
    finally:
        conn.close()


def tlog_poses(path, origin=None, start_time=None, position_source="auto", system_id=None):
    """All poses of a .tlog as a list of dicts, times minus ``start_time``
    (UNIX s; None: the first record's timestamp)."""
    asm = PoseAssembler(origin, position_source, system_id=system_id)
    out = []
    t0 = start_time
    for stamp, msg in read_tlog(path):
        if t0 is None:
            t0 = stamp
        pose = asm.feed(msg, stamp)
        if pose is not None:
            pose["time"] -= t0
            out.append(pose)
    return out
