"""MAVLink telemetry logs (.tlog): write a simulated flight, read a real one.

A .tlog (what MAVProxy and QGroundControl write) is a sequence of records,
each an 8-byte big-endian timestamp (microseconds since the UNIX epoch, the
time the message was received) followed by the raw MAVLink packet
(``msg.get_msgbuf()``). pymavlink's ``mavutil.mavlink_connection(path)``
reads them (``msg._timestamp``), as do mavlogdump.py and MAVProxy
(docs/field.md, "MAVLink facts"); ``TlogReader`` reads them here, skipping
and counting garbled bytes and time stamps that go backwards, jump ahead
or are no date at all (a real log has them: a corrupted card, a clock
step), so one bad record never stalls a replay.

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

from ..core.files import atomic_write, not_a_file, refuse_overwrite
from ..mavlink.codec import FrameDecoder, PoseAssembler, TelemetryEncoder, frame_length
from ..mavlink.link import dialect
from ..mavlink.modes import ARDUCOPTER_GUIDED

def _track_tilt(track, lean=None):
    """Roll and pitch (rad) of the track's airframe: ``lean(heading, vx, vy)`` (the
    simulated airframe's, sim.conditions.lean_attitude) or level. A simulated tlog
    reports the attitude the simulated radio saw, so that a replay reads the
    bearings the radio made (docs/architecture.md "Attitude")."""
    if lean is None:
        z = np.zeros(len(track))
        return z, z
    vx, vy, _, _ = track.velocity(track.time)
    return lean(track.yaw, vx, vy)


class TlogWriter:
    """Append a flight's poses to an open binary file as MAVLink 2 .tlog records.

    The records of ``write_tlog`` (HEARTBEAT and SYSTEM_TIME once a second,
    then LOCAL_POSITION_NED, GLOBAL_POSITION_INT and ATTITUDE per pose), so
    a log written pose by pose while a simulated flight goes on (the flight
    record, recordings/flight_record.py) reads like a recorded one. ``count``
    is the number of messages written.
    """

    def __init__(self, f, origin, start_epoch, system_id=1, component_id=1, boot_offset_s=30.0):
        self.f = f
        self.mavlink = dialect()
        self.mav = self.mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.encoder = TelemetryEncoder(origin)
        self.start_epoch = float(start_epoch)
        self.boot_offset_s = float(boot_offset_s)
        self.next_second = None
        self.count = 0

    def _put(self, stamp_us, msg):
        msg.pack(self.mav)
        self.f.write(struct.pack(">Q", int(stamp_us)) + msg.get_msgbuf())
        self.count += 1

    def write(self, t, x, y, z, yaw, vx, vy, vz, yaw_rate, roll, pitch):
        """Append the poses at receiver times ``t`` (arrays or scalars, ENU, SI)."""
        mavlink = self.mavlink
        t = np.atleast_1d(np.asarray(t, dtype=float))
        boot_ms = np.round((t + self.boot_offset_s) * 1000.0).astype(np.int64)
        stamps = np.round((self.start_epoch + t) * 1e6).astype(np.int64)
        fields = self.encoder.fields(boot_ms, x, y, z, yaw, vx, vy, vz, yaw_rate, roll, pitch)
        if self.next_second is None and t.size:
            self.next_second = math.floor(t[0])
        for k in range(t.size):
            if t[k] >= self.next_second:
                self._put(stamps[k], mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                    | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED,
                    ARDUCOPTER_GUIDED, mavlink.MAV_STATE_ACTIVE, 3))
                self._put(stamps[k], mavlink.MAVLink_system_time_message(int(stamps[k]),
                                                                         int(boot_ms[k])))
                self.next_second = math.floor(t[k]) + 1
            for msg in self.encoder.messages(fields, k):
                self._put(stamps[k], msg)


def write_tlog(path, track, origin, start_epoch, force=False, system_id=1, component_id=1,
               boot_offset_s=30.0, lean=None):
    """Write the PoseTrack ``track`` (times on the receiver clock, 0 = recording
    start) as a MAVLink 2 .tlog (all or nothing, ``core.files.atomic_write``).

    ``origin``: (lat_deg, lon_deg, alt_m) of the ENU origin (alt AMSL).
    ``start_epoch``: UNIX time of receiver time 0; record timestamps are
    start_epoch + t. ``boot_offset_s``: the autopilot booted this long before
    the recording started (time_boot_ms = (t + boot_offset_s) * 1000).
    ``lean``: f(heading, vx, vy) -> (roll, pitch) of the airframe (None: level).
    Returns the number of messages written.
    """
    refuse_overwrite(path, force, what="a telemetry log")
    t = track.time
    vx, vy, vz, yaw_rate = track.velocity(t)
    roll, pitch = _track_tilt(track, lean)
    with atomic_write(path, "wb") as f:
        writer = TlogWriter(f, origin, start_epoch, system_id, component_id, boot_offset_s)
        writer.write(t, track.x, track.y, track.z, track.yaw, vx, vy, vz, yaw_rate, roll, pitch)
    return writer.count


EPOCH_MIN_S = 946_684_800.0        # 2000-01-01: a tlog time stamp before this is garbage
EPOCH_MAX_S = 4_102_444_800.0      # 2100-01-01
MAX_GAP_S = 60.0                   # a record further ahead than this is a jump
BACKWARDS_TOLERANCE_S = 1.0        # receipt stamps may wobble this much backwards
RESYNC_RECORDS = 10                # consistent records after which a jump is believed
DEFECTS = ("garbled", "garbage_time", "backwards", "jump", "resync")


class TlogReader:
    """Iterate (timestamp_s, msg) over a .tlog, skipping and counting bad records.

    Records are found by their MAVLink frame (magic byte, length, CRC): bytes
    that are no record (garbage inserted, a truncated or corrupted frame)
    are skipped up to the next record that decodes (``defects["garbled"]``
    counts the skipped runs). A record's time stamp must be a plausible
    date (``garbage_time``), not more than ``BACKWARDS_TOLERANCE_S`` before
    the last accepted one (``backwards``) and not more than ``max_gap_s``
    after it (``jump``); such records are skipped, so one bad stamp can never
    make a paced or clock-gated replay wait for ever. If
    ``RESYNC_RECORDS`` records in a row are skipped for going backwards or
    jumping but agree with each other, the log's clock really stepped: the
    reader follows it (``resync``). ``types`` keeps only those message types.
    The scan (recordings.telemetry_scan) and the replay
    (mavlink.telemetry_source) read through this one reader, so they see the
    same records.
    """

    CHUNK = 1 << 20

    def __init__(self, path, types=None, max_gap_s=MAX_GAP_S):
        why = not_a_file(path)
        if why:
            raise FileNotFoundError(f"tlog {path}: {why}")
        self.path = path
        self.types = None if types is None else set([types] if isinstance(types, str) else types)
        self.max_gap_s = float(max_gap_s)
        self.defects = {k: 0 for k in DEFECTS}
        self.n_records = 0
        self._decoder = FrameDecoder()
        self._last = None
        self._pending = []          # stamps of consecutive skipped records (resync)

    def _agree(self, earlier, later):
        return earlier - BACKWARDS_TOLERANCE_S <= later <= earlier + self.max_gap_s

    def _accept(self, stamp):
        """Is the record stamped ``stamp`` accepted (once the first two have agreed)?"""
        if not (EPOCH_MIN_S <= stamp <= EPOCH_MAX_S):
            self.defects["garbage_time"] += 1
            return False
        last = self._last
        if self._agree(last, stamp):
            self._last = max(last, stamp)
            self._pending = []
            return True
        self.defects["backwards" if stamp < last else "jump"] += 1
        p = self._pending
        if p and not self._agree(p[-1], stamp):
            p.clear()
        p.append(stamp)
        if len(p) >= RESYNC_RECORDS:
            self.defects["resync"] += 1
            self._last = max(p)
            p.clear()
        return False

    def __iter__(self):
        buf = bytearray()
        eof = False
        in_garbage = False
        held = None
        with open(self.path, "rb") as f:
            i = 0
            while True:
                if not eof and len(buf) - i < 8 + 280 + 13:
                    del buf[:i]
                    i = 0
                    chunk = f.read(self.CHUNK)
                    eof = not chunk
                    buf += chunk
                if len(buf) - i < 8 + 8:
                    if len(buf) - i > 0 and not in_garbage:
                        self.defects["garbled"] += 1       # a truncated last record
                    return
                n = frame_length(buf, i + 8)
                msg = None
                if n is not None and i + 8 + n <= len(buf):
                    msg = self._decoder.decode(bytes(buf[i + 8:i + 8 + n]))
                if msg is None:
                    if not in_garbage:
                        self.defects["garbled"] += 1
                        in_garbage = True
                    i += 1
                    continue
                in_garbage = False
                stamp = int.from_bytes(buf[i:i + 8], "big") / 1e6
                i += 8 + n
                self.n_records += 1
                if self._last is None:
                    # the time base is set by the first two plausible records that agree
                    # (a bad first stamp must not become the reference)
                    if not (EPOCH_MIN_S <= stamp <= EPOCH_MAX_S):
                        self.defects["garbage_time"] += 1
                        continue
                    if held is None or not self._agree(held[0], stamp):
                        if held is not None:
                            self.defects["jump" if held[0] > stamp else "backwards"] += 1
                        held = (stamp, msg)
                        continue
                    self._last = held[0]
                    yield from self._emit(*held)
                if self._accept(stamp):
                    yield from self._emit(stamp, msg)

    def _emit(self, stamp, msg):
        if self.types is None or msg.get_type() in self.types:
            msg._timestamp = stamp
            yield stamp, msg

    def summary(self):
        """One sentence for a report, or "" when the log had no defect."""
        d = self.defects
        parts = [f"{d['garbled']} run(s) of garbled bytes skipped" if d["garbled"] else "",
                 f"{d['garbage_time']} record(s) with an implausible time stamp" if d["garbage_time"] else "",
                 f"{d['backwards']} record(s) whose time stamp goes backwards" if d["backwards"] else "",
                 f"{d['jump']} record(s) more than {self.max_gap_s:g} s ahead" if d["jump"] else "",
                 f"{d['resync']} clock step(s) followed" if d["resync"] else ""]
        parts = [p for p in parts if p]
        return f"{self.path}: " + "; ".join(parts) + " (skipped)" if parts else ""


def read_tlog(path, types=None, max_gap_s=MAX_GAP_S):
    """Yield (timestamp_s, msg) from a .tlog, optionally only some types (TlogReader)."""
    yield from TlogReader(path, types, max_gap_s)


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
