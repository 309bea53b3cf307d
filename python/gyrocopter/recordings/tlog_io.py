"""MAVLink telemetry logs (.tlog) and MAVLink -> pose conversion.

A .tlog (what MAVProxy and QGroundControl write) is a sequence of records,
each an 8-byte big-endian timestamp (microseconds since the UNIX epoch, the
time the message was received) followed by the raw MAVLink packet
(``msg.get_msgbuf()``). pymavlink's ``mavutil.mavlink_connection(path)``
reads them (``msg._timestamp``), as do mavlogdump.py and MAVProxy.

``write_tlog`` writes a simulated flight (HEARTBEAT and SYSTEM_TIME at 1 Hz;
ATTITUDE, LOCAL_POSITION_NED and GLOBAL_POSITION_INT at the track's rate,
MAVLink 2). ``PoseAssembler`` turns received MAVLink messages into pose
dicts in the local ENU frame; it is the logic of the ``mavlink_telemetry``
block and of ``tlog_poses``. ENU <-> NED and local <-> geodetic are converted
only here and in the MAVLink blocks, through core.frames.
"""
from __future__ import annotations

import math
import os
import struct

import numpy as np

from ..core.frames import enu_to_geodetic, enu_to_ned, geodetic_to_enu, ned_to_enu, wrap_pi

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")

GRAVITY = 9.80665


def _mavlink_module():
    from pymavlink.dialects.v20 import common  # MAVLink 2, common dialect
    return common


def _refuse_overwrite(path, force):
    if os.path.exists(path) and not force:
        raise FileExistsError(f"{path} exists; refusing to overwrite a recording (use --force)")


def _tilt_from_acceleration(track):
    """Roll and pitch (rad) a multirotor needs for the track's horizontal
    acceleration (it tilts the thrust vector): small-angle model."""
    if len(track) < 3:
        z = np.zeros(len(track))
        return z, z
    vx, vy, _, _ = track.velocity(track.time)
    ae = np.gradient(vx, track.time)
    an = np.gradient(vy, track.time)
    cy, sy = np.cos(track.yaw), np.sin(track.yaw)
    forward = an * cy + ae * sy
    right = -an * sy + ae * cy
    return np.arctan2(right, GRAVITY), -np.arctan2(forward, GRAVITY)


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
    _refuse_overwrite(path, force)
    mavlink = _mavlink_module()
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    lat0, lon0, alt0 = origin
    t = track.time
    x, y, z, yaw = track.x, track.y, track.z, track.yaw
    vx, vy, vz, yaw_rate = track.velocity(t)
    north, east, down = enu_to_ned(x, y, z)
    vn, ve, vd = enu_to_ned(vx, vy, vz)
    lat, lon, alt = enu_to_geodetic(x, y, z, lat0, lon0, alt0)
    roll, pitch = _tilt_from_acceleration(track)
    hdg_cdeg = np.round(np.degrees(np.mod(yaw, 2 * np.pi)) * 100).astype(int) % 36000
    boot_ms = np.round((t + boot_offset_s) * 1000.0).astype(np.int64)
    stamps = np.round((start_epoch + t) * 1e6).astype(np.int64)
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
                    4, mavlink.MAV_STATE_ACTIVE, 3))   # custom mode 4 = ArduCopter GUIDED
                put(stamps[k], mavlink.MAVLink_system_time_message(int(stamps[k]), int(boot_ms[k])))
                next_second += 1
            bm = int(boot_ms[k] & 0xFFFFFFFF)
            put(stamps[k], mavlink.MAVLink_local_position_ned_message(
                bm, float(north[k]), float(east[k]), float(down[k]),
                float(vn[k]), float(ve[k]), float(vd[k])))
            put(stamps[k], mavlink.MAVLink_global_position_int_message(
                bm, int(round(lat[k] * 1e7)), int(round(lon[k] * 1e7)),
                int(round(alt[k] * 1000)), int(round(z[k] * 1000)),
                _int16(vn[k] * 100), _int16(ve[k] * 100), _int16(vd[k] * 100), int(hdg_cdeg[k])))
            put(stamps[k], mavlink.MAVLink_attitude_message(
                bm, float(roll[k]), float(pitch[k]), float(yaw[k]), 0.0, 0.0, float(yaw_rate[k])))
    os.replace(tmp, path)
    return count


def _int16(v):
    return int(max(-32768, min(32767, round(float(v)))))


def read_tlog(path, types=None):
    """Yield (timestamp_s, msg) from a .tlog (pymavlink), optionally only some types."""
    from pymavlink import mavutil
    if not os.path.isfile(path):
        raise FileNotFoundError(f"tlog not found: {path}")
    conn = mavutil.mavlink_connection(path, dialect="common", robust_parsing=True)
    try:
        while True:
            msg = conn.recv_match(type=types)
            if msg is None:
                break
            yield float(msg._timestamp), msg
    finally:
        conn.close()


class PoseAssembler:
    """MAVLink messages -> pose dicts (docs/architecture.md schema) in the local ENU frame.

    A pose is emitted for every ATTITUDE message once a position is known:
    heading (and yaw rate) from ATTITUDE, position and velocity from the most
    recent LOCAL_POSITION_NED or GLOBAL_POSITION_INT, extrapolated to the
    ATTITUDE time with its velocity (autopilot time_boot_ms, so link jitter
    does not enter). At 40 deg/s a 25 ms stamp error is 1 deg, so times come
    from the autopilot clock: host time = time_boot_ms + offset, the offset
    being the running minimum of (receipt time - time_boot) (the least
    delayed message), allowed to creep up by 200 ppm so it follows clock
    drift, and reset when the autopilot reboots.

    Parameters
    ----------
    origin : (lat_deg, lon_deg, alt_m) of the ENU origin or None.
    position_source : 'auto' (global if an origin is given, else local),
        'global' (GLOBAL_POSITION_INT about the origin) or 'local'
        (LOCAL_POSITION_NED, whose origin is the autopilot's EKF origin).
    max_position_age_s : do not extrapolate a position older than this.
    system_id : MAVLink system whose telemetry is used; None locks onto the
        first system that sends ATTITUDE or a position (a link or log may
        also carry a ground station's or another vehicle's messages).
    """

    POSITION_SOURCES = ("auto", "global", "local")

    def __init__(self, origin=None, position_source="auto", max_position_age_s=1.0,
                 system_id=None):
        if position_source not in self.POSITION_SOURCES:
            raise ValueError(f"position_source must be one of {self.POSITION_SOURCES}, "
                             f"got {position_source!r}")
        if position_source == "global" and origin is None:
            raise ValueError("position_source 'global' needs an origin (origin_lat, origin_lon)")
        if position_source == "auto":
            position_source = "global" if origin is not None else "local"
        self.origin = origin
        self.position_source = position_source
        self.max_position_age_s = float(max_position_age_s)
        self._position = None       # (boot_s, x, y, z, vx, vy, vz)
        self._offset = None         # host time - boot time (s)
        self._last_boot = None
        self.system_id = system_id
        self.n_bad = 0
        self.n_stale = 0
        self.n_poses = 0
        self.n_other_system = 0

    # the two clocks may drift apart (autopilot crystals: tens of ppm); the
    # offset estimate may creep up this fast (s per s) so the minimum tracks
    # an autopilot clock running slow, while staying far below link jitter
    OFFSET_CREEP = 2e-4

    def _host_time(self, receipt_s, boot_ms):
        boot_s = boot_ms / 1e3
        sample = receipt_s - boot_s
        if self._offset is not None and self._last_boot is not None:
            self._offset += self.OFFSET_CREEP * max(0.0, boot_s - self._last_boot)
        if self._offset is None or sample < self._offset or sample > self._offset + 5.0:
            # first message, a less delayed one, or a reboot / clock jump
            self._offset = sample
        self._last_boot = boot_s
        return boot_s + self._offset

    def feed(self, msg, receipt_s):
        """Process one message received at ``receipt_s`` (s); returns a pose dict or None."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.n_bad += 1
            return None
        if kind not in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"):
            return None
        if self.system_id is None:
            self.system_id = msg.get_srcSystem()
        elif msg.get_srcSystem() != self.system_id:
            self.n_other_system += 1
            return None
        if kind == "LOCAL_POSITION_NED" and self.position_source == "local":
            x, y, z = ned_to_enu(msg.x, msg.y, msg.z)
            vx, vy, vz = ned_to_enu(msg.vx, msg.vy, msg.vz)
            self._host_time(receipt_s, msg.time_boot_ms)
            self._position = (msg.time_boot_ms / 1e3, float(x), float(y), float(z),
                              float(vx), float(vy), float(vz))
        elif kind == "GLOBAL_POSITION_INT" and self.position_source == "global":
            lat0, lon0, alt0 = self.origin
            e, n, u = geodetic_to_enu(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3, lat0, lon0, alt0)
            vx, vy, vz = ned_to_enu(msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)
            self._host_time(receipt_s, msg.time_boot_ms)
            self._position = (msg.time_boot_ms / 1e3, float(e), float(n), float(u),
                              float(vx), float(vy), float(vz))
        elif kind == "ATTITUDE":
            t = self._host_time(receipt_s, msg.time_boot_ms)
            if self._position is None:
                return None
            boot_s = msg.time_boot_ms / 1e3
            p_boot, x, y, z, vx, vy, vz = self._position
            age = boot_s - p_boot
            if abs(age) > self.max_position_age_s:
                self.n_stale += 1
                return None
            values = (t, x + vx * age, y + vy * age, z + vz * age, float(wrap_pi(msg.yaw)),
                      vx, vy, vz, float(msg.yawspeed))
            if not all(math.isfinite(v) for v in values):
                self.n_bad += 1
                return None
            self.n_poses += 1
            return dict(zip(("time", "x", "y", "z", "yaw", "vx", "vy", "vz", "yaw_rate"), values))
        return None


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
