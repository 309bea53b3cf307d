"""Pose <-> MAVLink telemetry, and setpoints -> MAVLink: the one encoding.

Frames and angles go through core.frames (docs/architecture.md,
"Conventions"): the project is ENU (x east, y north, z up) with headings in
radians clockwise from north; MAVLink is LOCAL_NED (x north, y east, z
down), geodetic 1e-7 deg / mm, velocities in cm/s (int16) in
GLOBAL_POSITION_INT, heading in centidegrees; MAVLink yaw is already
clockwise from north, so only its range is normalised.

* ``TelemetryEncoder``: the ATTITUDE, LOCAL_POSITION_NED and
  GLOBAL_POSITION_INT messages of a pose (``recordings.tlog_io.write_tlog``
  and the simulated vehicle both use it). Integer fields are clamped to
  their MAVLink type (int16 cm/s, int32 mm): a value out of range cannot be
  packed, and a sender must never die of one. Roll and pitch are the
  airframe's as the simulated radio saw it (level unless the scenario leans
  the airframe into its speed, sim.conditions.lean_attitude): the decoder
  hands them to the pulses (docs/architecture.md "Attitude"), so a simulated
  tlog must not report a tilt the radio did not have.
* ``PoseAssembler``: received messages -> ENU poses on the receiver clock
  (mavlink.clock).
* ``setpoint_to_ned`` / ``setpoint_from_ned``: the commander's velocity +
  yaw-rate setpoints.
"""
from __future__ import annotations

import collections
import math

import numpy as np

from ..core.frames import (enu_to_geodetic, enu_to_ned, geodetic_to_enu,
                           heading_to_centidegrees, ned_to_enu, wrap_pi)
from .clock import LinkClock
from .link import MAV_AUTOPILOT_INVALID, dialect
from .motion_gate import MotionGate

INT16 = (-32768, 32767)
INT32 = (-2 ** 31, 2 ** 31 - 1)
NOT_A_VEHICLE = (6, 18, 26, 27, 30)   # MAV_TYPE GCS, ONBOARD_CONTROLLER, GIMBAL, ADSB, CAMERA


def clamp_int(values, bounds):
    """Round to integers clamped to ``bounds`` (non-finite -> 0): a field that always packs."""
    v = np.nan_to_num(np.asarray(values, dtype=float), nan=0.0, posinf=bounds[1], neginf=bounds[0])
    return np.clip(np.round(v), bounds[0], bounds[1]).astype(np.int64)


# the largest roll or pitch a surveying multirotor reports (estimation.gates, the
# pulse_detector's MAX_TILT_RAD): beyond it an ATTITUDE is dropped as corrupt
MAX_TILT_RAD = math.radians(60.0)


class TelemetryEncoder:
    """Poses (ENU, receiver clock) -> MAVLink ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT.

    ``origin``: (lat_deg, lon_deg, alt_m AMSL) of the ENU origin. ``fields``
    converts arrays at once (a whole track); ``messages(fields, k)`` builds
    the three messages of sample ``k``, position first so that a receiver's
    pose for the ATTITUDE uses the position of the same instant.
    """

    def __init__(self, origin):
        self.origin = tuple(float(v) for v in origin)
        self.mavlink = dialect()

    def fields(self, boot_ms, x, y, z, yaw, vx, vy, vz, yaw_rate, roll=0.0, pitch=0.0):
        x, y, z, yaw, vx, vy, vz, yaw_rate, roll, pitch = np.broadcast_arrays(
            *(np.atleast_1d(np.asarray(v, dtype=float))
              for v in (x, y, z, yaw, vx, vy, vz, yaw_rate, roll, pitch)))
        north, east, down = enu_to_ned(x, y, z)
        vn, ve, vd = enu_to_ned(vx, vy, vz)
        lat, lon, alt = enu_to_geodetic(x, y, z, *self.origin)
        return {
            "boot_ms": np.atleast_1d(np.asarray(boot_ms, dtype=np.int64)) & 0xFFFFFFFF,
            "north": north, "east": east, "down": down, "vn": vn, "ve": ve, "vd": vd,
            "lat": clamp_int(np.asarray(lat) * 1e7, INT32), "lon": clamp_int(np.asarray(lon) * 1e7, INT32),
            "alt": clamp_int(np.asarray(alt) * 1000.0, INT32), "relative_alt": clamp_int(z * 1000.0, INT32),
            "vn_cms": clamp_int(vn * 100.0, INT16), "ve_cms": clamp_int(ve * 100.0, INT16),
            "vd_cms": clamp_int(vd * 100.0, INT16), "hdg": heading_to_centidegrees(yaw),
            "roll": roll, "pitch": pitch, "yaw": wrap_pi(yaw), "yaw_rate": yaw_rate}

    def messages(self, f, k=0):
        m = self.mavlink
        bm = int(f["boot_ms"][k])
        return (
            m.MAVLink_local_position_ned_message(
                bm, float(f["north"][k]), float(f["east"][k]), float(f["down"][k]),
                float(f["vn"][k]), float(f["ve"][k]), float(f["vd"][k])),
            m.MAVLink_global_position_int_message(
                bm, int(f["lat"][k]), int(f["lon"][k]), int(f["alt"][k]), int(f["relative_alt"][k]),
                int(f["vn_cms"][k]), int(f["ve_cms"][k]), int(f["vd_cms"][k]), int(f["hdg"][k])),
            m.MAVLink_attitude_message(
                bm, float(f["roll"][k]), float(f["pitch"][k]), float(f["yaw"][k]), 0.0, 0.0,
                float(f["yaw_rate"][k])))


# --- raw frames ------------------------------------------------------------------

MAGIC_V2, MAGIC_V1 = 0xFD, 0xFE


def frame_length(buf, j):
    """Length of the MAVLink frame whose magic byte is ``buf[j]`` (v2 with its signature,
    v1), None if ``buf[j]`` is no magic byte or the header is not complete yet."""
    if j >= len(buf):
        return None
    magic = buf[j]
    if magic == MAGIC_V2:
        if j + 3 > len(buf):
            return None
        return 12 + buf[j + 1] + (13 if buf[j + 2] & 0x01 else 0)
    if magic == MAGIC_V1:
        if j + 2 > len(buf):
            return None
        return 8 + buf[j + 1]
    return None


class FrameDecoder:
    """Raw MAVLink frames (bytes) -> messages; None for a frame that does not
    check out (CRC, length, flags), never an exception."""

    def __init__(self):
        self._mav = dialect().MAVLink(None)

    def decode(self, frame):
        if len(frame) < 3 or (frame[0] == MAGIC_V2 and frame[2] & ~0x01):
            return None
        try:
            return self._mav.decode(bytearray(frame))
        except Exception:  # noqa: BLE001  (pymavlink raises MAVError, struct.error, ...)
            return None


# --- setpoints -----------------------------------------------------------------

def setpoint_to_ned(setpoint):
    """(vn, ve, vd, yaw_rate) of an ENU setpoint dict: MAVLink LOCAL_NED velocity (m/s), rad/s.

    The heading convention (clockwise from north) is MAVLink's, so the yaw
    rate passes unchanged.
    """
    vn, ve, vd = enu_to_ned(float(setpoint["vx"]), float(setpoint["vy"]), float(setpoint["vz"]))
    return float(vn), float(ve), float(vd), float(setpoint["yaw_rate"])


def setpoint_from_ned(vn, ve, vd, yaw_rate):
    """ENU (vx, vy, vz, yaw_rate) of a LOCAL_NED velocity setpoint."""
    vx, vy, vz = ned_to_enu(float(vn), float(ve), float(vd))
    return float(vx), float(vy), float(vz), float(yaw_rate)


def position_from_ned(n, e, d):
    """ENU (x, y, z) of a LOCAL_NED position."""
    x, y, z = ned_to_enu(float(n), float(e), float(d))
    return float(x), float(y), float(z)


# --- telemetry -> poses --------------------------------------------------------------

class PoseAssembler:
    """MAVLink messages -> pose dicts (docs/architecture.md schema) in the local ENU frame.

    A pose is emitted for every ATTITUDE message once a position is known:
    heading (and yaw rate) from ATTITUDE, position and velocity from the most
    recent LOCAL_POSITION_NED or GLOBAL_POSITION_INT, extrapolated to the
    ATTITUDE time with its velocity (autopilot time_boot_ms, so link jitter
    does not enter). At 40 deg/s a 25 ms stamp error is 1 deg, so times come
    from the autopilot clock mapped onto the receiver clock by ``clock``
    (mavlink.clock.LinkClock: TIMESYNC round trips where the autopilot
    answers them, else the least-delayed message; SYSTEM_TIME gives the
    autopilot's UTC beside it; docs/field.md, "One clock").

    Every number is checked before use: non-finite values, positions beyond
    ``MAX_POSITION_M``, speeds beyond ``MAX_SPEED``, a yaw outside +-2 pi or a
    yaw rate beyond ``MAX_YAW_RATE``, a latitude/longitude outside the globe
    are counted in ``n_bad`` and give no pose. A position that the vehicle
    cannot have reached from the last one (mavlink.motion_gate.MotionGate:
    the jump against the reported velocity and the airframe's limits, with
    GPS error) is a glitch: counted in ``gate.n_glitches`` and not used.

    Parameters
    ----------
    origin : (lat_deg, lon_deg, alt_m) of the ENU origin or None.
    position_source : 'auto' (global if an origin is given, else local),
        'global' (GLOBAL_POSITION_INT about the origin) or 'local'
        (LOCAL_POSITION_NED, whose origin is the autopilot's EKF origin).
    max_position_age_s : do not extrapolate a position older than this.
    system_id, component_id : the MAVLink sender whose telemetry is used
        (both are compared, as the live link's PeerFilter does; a
        component_id of None accepts any component of the system). A
        system_id of None takes the vehicle's ids from the stream: the first
        HEARTBEAT of an autopilot (not a ground station or companion
        computer), or else the first sender of ATTITUDE or a position. A
        replay chooses them beforehand (recordings.telemetry_scan.select_vehicle).
        Messages of every other sender are counted per (system, component)
        in ``others``.
    clock : the LinkClock (None: a new one, which maps with the receipt
        times alone unless TIMESYNC requests are registered with it).
    """

    POSITION_SOURCES = ("auto", "global", "local")
    MAX_POSITION_M = 1e6          # 1000 km from the origin
    MAX_SPEED = 500.0             # m/s
    MAX_YAW_RATE = 50.0           # rad/s

    def __init__(self, origin=None, position_source="auto", max_position_age_s=1.0,
                 system_id=None, clock=None, component_id=None, gate=None):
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
        self.clock = clock if clock is not None else LinkClock()
        self._position = None       # (boot_s, x, y, z, vx, vy, vz)
        self.system_id = system_id
        self.component_id = component_id
        self.gate = gate if gate is not None else MotionGate()
        self.n_bad = 0
        self.n_stale = 0
        self.n_poses = 0
        self.n_far = 0               # positions beyond MAX_POSITION_M of the origin (in n_bad)
        self.n_no_fix = 0            # GLOBAL_POSITION_INT at lat = lon = 0: no GPS fix yet
        self.n_other_system = 0      # messages of other senders (any system or component)
        self.others = collections.Counter()   # (system, component) -> messages ignored

    def _from_vehicle(self, msg):
        """Is ``msg`` from the vehicle (counting it in ``others`` if not)?"""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src[0] == self.system_id and self.component_id in (None, src[1]):
            return True
        self.n_other_system += 1
        self.others[src] += 1
        return False

    def _receiver_time(self, receipt_s, boot_ms):
        self.clock.observe(boot_ms, receipt_s)
        return self.clock.receiver_time(boot_ms)

    def _plausible(self, x, y, z, vx, vy, vz):
        if not all(math.isfinite(v) for v in (x, y, z, vx, vy, vz)):
            return False
        if max(abs(x), abs(y), abs(z)) > self.MAX_POSITION_M:
            self.n_far += 1          # finite but far: a wrong origin more likely than bad data
            return False
        return max(abs(vx), abs(vy), abs(vz)) <= self.MAX_SPEED

    def _use_position(self, receipt_s, boot_ms, x, y, z, vx, vy, vz):
        """A range-checked position: through the clock, then the motion gate."""
        self._receiver_time(receipt_s, boot_ms)
        sample = (boot_ms / 1e3, float(x), float(y), float(z), float(vx), float(vy), float(vz))
        if self.gate.accept(sample):
            self._position = sample

    def feed(self, msg, receipt_s):
        """Process one message received at ``receipt_s`` (s); returns a pose dict or None."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.n_bad += 1
            return None
        if kind == "HEARTBEAT":
            if (self.system_id is None and int(msg.autopilot) != MAV_AUTOPILOT_INVALID
                    and int(msg.type) not in NOT_A_VEHICLE):
                self.system_id, self.component_id = msg.get_srcSystem(), msg.get_srcComponent()
            elif self.system_id is not None:
                self._from_vehicle(msg)          # another sender's heartbeat is counted
            return None
        if kind not in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "SYSTEM_TIME",
                        "TIMESYNC"):
            return None
        if kind in ("SYSTEM_TIME", "TIMESYNC"):
            # the vehicle's clocks (once it is known); they never move the
            # receipt minimum, so a replay maps times exactly as without them
            if self.system_id is not None and self._from_vehicle(msg):
                if kind == "SYSTEM_TIME":
                    self.clock.on_system_time(msg.time_unix_usec, msg.time_boot_ms, receipt_s)
                else:
                    self.clock.on_timesync(msg.tc1, msg.ts1, receipt_s)
            return None
        if self.system_id is None:
            self.system_id, self.component_id = msg.get_srcSystem(), msg.get_srcComponent()
        elif not self._from_vehicle(msg):
            return None
        if kind == "LOCAL_POSITION_NED" and self.position_source == "local":
            x, y, z = ned_to_enu(msg.x, msg.y, msg.z)
            vx, vy, vz = ned_to_enu(msg.vx, msg.vy, msg.vz)
            if not self._plausible(x, y, z, vx, vy, vz):
                self.n_bad += 1
                return None
            self._use_position(receipt_s, msg.time_boot_ms, x, y, z, vx, vy, vz)
        elif kind == "GLOBAL_POSITION_INT" and self.position_source == "global":
            lat, lon = msg.lat / 1e7, msg.lon / 1e7
            if msg.lat == 0 and msg.lon == 0:
                self.n_no_fix += 1       # what an autopilot sends before its first fix
                return None
            if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
                self.n_bad += 1
                return None
            lat0, lon0, alt0 = self.origin
            e, n, u = geodetic_to_enu(lat, lon, msg.alt / 1e3, lat0, lon0, alt0)
            vx, vy, vz = ned_to_enu(msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)
            if not self._plausible(e, n, u, vx, vy, vz):
                self.n_bad += 1
                return None
            self._use_position(receipt_s, msg.time_boot_ms, e, n, u, vx, vy, vz)
        elif kind == "ATTITUDE":
            t = self._receiver_time(receipt_s, msg.time_boot_ms)
            if self._position is None or t is None:
                return None
            if not (math.isfinite(msg.yaw) and abs(msg.yaw) <= 2.0 * math.pi + 1e-3
                    and math.isfinite(msg.yawspeed) and abs(msg.yawspeed) <= self.MAX_YAW_RATE):
                self.n_bad += 1
                return None
            boot_s = msg.time_boot_ms / 1e3
            p_boot, x, y, z, vx, vy, vz = self._position
            age = boot_s - p_boot
            if abs(age) > self.max_position_age_s:
                self.n_stale += 1
                return None
            values = (t, x + vx * age, y + vy * age, z + vz * age,
                      float(wrap_pi(msg.yaw)), vx, vy, vz, float(msg.yawspeed),
                      float(msg.roll), float(msg.pitch))
            if not all(math.isfinite(v) for v in values) \
                    or not max(abs(values[-2]), abs(values[-1])) <= MAX_TILT_RAD:
                self.n_bad += 1
                return None
            self.n_poses += 1
            # roll and pitch as ATTITUDE has them (docs/architecture.md "Attitude")
            return dict(zip(("time", "x", "y", "z", "yaw", "vx", "vy", "vz", "yaw_rate",
                             "roll", "pitch"), values))
        return None
