"""Scan a telemetry log before replaying it: coverage, gaps, origin, pose times.

The ``mavlink_telemetry`` block replays the .tlog in its own thread; this
module reads the same log once beforehand with the same reader and the same
``mavlink.codec.PoseAssembler``, so the replay knows

* which poses the block will publish and at what receiver times (the
  ``stream_clock`` gate waits for exactly those, which makes an unthrottled
  replay deterministic however the threads are scheduled);
* whether the telemetry covers the IQ: late start, early end, gaps longer
  than ``gap_s``, no overlap at all (each becomes a sentence in ``issues``,
  and pulses outside the coverage are reported as having no pose);
* the log's defects, counted per class (``defects``: garbled bytes, time
  stamps that are no date, go backwards or jump ahead, clock steps
  followed; recordings.tlog_io.TlogReader skips them, in the scan and in
  the replay alike);
* an ENU origin when the recording has none (the first GLOBAL_POSITION_INT
  fix), so a real flight log with no scenario beside it still gives
  geodetic GeoJSON/KML;
* which sender is the vehicle (``select_vehicle``): the one given
  (``target_system``/``target_component``, as the live link is configured),
  or else the autopilot that sends the most position messages, announced;
  every other sender is reported with its message count, and the motion
  gate's glitches (mavlink.motion_gate) are counted.
"""
from __future__ import annotations

import collections
import os
from dataclasses import dataclass, field

import numpy as np

from ..core.files import not_a_file
from ..mavlink.codec import NOT_A_VEHICLE, PoseAssembler
from ..mavlink.link import MAV_AUTOPILOT_INVALID
from .tlog_io import TlogReader, read_tlog


class TelemetryError(ValueError):
    """A telemetry log that cannot be used; the message names the file."""


@dataclass
class TelemetryScan:
    path: str
    origin: tuple | None            # what the poses are relative to (None: EKF local frame)
    position_source: str            # 'global' or 'local' (PoseAssembler)
    start_epoch: float              # UNIX s subtracted from record stamps
    n_messages: int
    n_bad: int
    poses: dict                     # arrays time, x, y, z, yaw (receiver s, ENU m, rad)
    first_pose: dict | None = None  # the first pose exactly as the block will publish it
    gaps: list = field(default_factory=list)      # (start_s, end_s) of gaps > gap_s
    issues: list = field(default_factory=list)
    defects: dict = field(default_factory=dict)   # TlogReader's counts, per defect class
    vehicle: tuple | None = None    # (system, component) whose telemetry is used
    others: dict = field(default_factory=dict)    # "system/component" -> messages ignored
    glitches: int = 0               # positions the motion gate dropped
    restarts: int = 0               # autopilot boot-clock restarts followed

    @property
    def n_poses(self):
        return int(self.poses["time"].size)

    @property
    def first(self):
        return float(self.poses["time"][0]) if self.n_poses else None

    @property
    def last(self):
        return float(self.poses["time"][-1]) if self.n_poses else None

    def covered(self, t, max_gap_s):
        """Boolean array: is each time inside the poses' span with neighbours <= max_gap_s apart?"""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        pt = self.poses["time"]
        if pt.size < 2:
            return np.zeros(t.shape, dtype=bool)
        k = np.searchsorted(pt, t, side="right")
        inside = (k > 0) & (k < pt.size)
        ok = np.zeros(t.shape, dtype=bool)
        kk = k[inside]
        ok[inside] = (pt[kk] - pt[kk - 1]) <= max_gap_s
        exact_end = t == pt[-1]
        return ok | exact_end

    def summary(self):
        return {"path": self.path, "messages": self.n_messages, "bad_packets": self.n_bad,
                "poses": self.n_poses, "first_pose_s": self.first, "last_pose_s": self.last,
                "gaps": [list(g) for g in self.gaps], "origin": self.origin,
                "position_source": self.position_source, "defects": dict(self.defects),
                "vehicle": list(self.vehicle) if self.vehicle else None,
                "other_senders": dict(self.others), "position_glitches": self.glitches,
                "autopilot_restarts": self.restarts, "issues": list(self.issues)}


POSITION_TYPES = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")


def sender_label(src):
    return f"{src[0]}/{src[1]}"


def format_senders(counts):
    """'2/1: 120 messages, 1/191: 40 messages' for {(system, component): n}."""
    return ", ".join(f"{sender_label(k)}: {n} messages"
                     for k, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def select_vehicle(path, target_system=None, target_component=None):
    """(system, component, note) of the vehicle whose telemetry a replay uses.

    With ``target_system`` (and ``target_component``, default 1, the
    autopilot's) given, that sender, which must have sent position messages
    (else TelemetryError naming the option). Without, the sender of the most
    position messages (GLOBAL_POSITION_INT, LOCAL_POSITION_NED) among those
    whose HEARTBEAT, if any, is an autopilot's (not a ground station,
    companion computer, gimbal, ...). ``note`` announces the choice when the
    log has other senders of positions ("" otherwise). None when no sender
    sent a position (the scan reports that).
    """
    positions = collections.Counter()
    not_vehicle = set()
    for _, msg in read_tlog(path, types=POSITION_TYPES + ("HEARTBEAT",)):
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "HEARTBEAT":
            if int(msg.autopilot) == MAV_AUTOPILOT_INVALID or int(msg.type) in NOT_A_VEHICLE:
                not_vehicle.add(src)
        else:
            positions[src] += 1
    if target_system is not None:
        src = (int(target_system), int(target_component if target_component is not None else 1))
        if positions[src] == 0:
            raise TelemetryError(
                f"target_system/target_component {sender_label(src)}: no position messages from "
                f"that sender in {path} (senders of positions: "
                f"{format_senders(positions) or 'none'})")
        return src[0], src[1], ""
    candidates = {k: n for k, n in positions.items() if k not in not_vehicle} or dict(positions)
    if not candidates:
        return None
    best = max(candidates, key=lambda k: (candidates[k], -k[0], -k[1]))
    rest = {k: n for k, n in positions.items() if k != best}
    note = ""
    if rest:
        note = (f"{path}: several senders of positions; following {sender_label(best)} "
                f"({candidates[best]} position messages, the most; give target_system/"
                f"target_component to choose another): also {format_senders(rest)}")
    return best[0], best[1], note


def _first_fix(path, vehicle=None):
    for _, msg in read_tlog(path, types=["GLOBAL_POSITION_INT"]):
        if vehicle is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != vehicle:
            continue
        if msg.lat or msg.lon:
            return (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3)
    return None


def scan_tlog(path, start_epoch=None, origin=None, duration_s=None, gap_s=0.5,
              target_system=None, target_component=None):
    """Read ``path`` as ``mavlink_telemetry`` will replay it; returns a TelemetryScan.

    ``start_epoch``: UNIX s of receiver time 0 (the IQ's first sample; None:
    the first record). ``origin``: (lat, lon, alt) or None (then the first
    GPS fix, else the autopilot's local frame). ``duration_s``: length of
    the IQ, to report coverage against it. ``gap_s``: poses further apart
    than this are a gap (the pulse_detector's max_pose_gap, 0.5 s by default,
    gives such pulses no pose); a start or end more than this away from the
    IQ's is reported too. ``target_system``/``target_component``: the
    vehicle (``select_vehicle``; None: the most prolific autopilot).
    """
    why = not_a_file(path)
    if why:
        raise TelemetryError(f"telemetry log {path}: {why}")
    if os.path.getsize(path) == 0:
        raise TelemetryError(f"{path}: empty telemetry log")
    issues = []
    chosen = select_vehicle(path, target_system, target_component)
    vehicle = None
    if chosen is not None:
        vehicle = chosen[:2]
        if chosen[2]:
            issues.append(chosen[2])
    if origin is None:
        origin = _first_fix(path, vehicle)
        if origin is not None:
            issues.append(f"{path}: no ENU origin given; using the first GPS fix "
                          f"({origin[0]:.6f}, {origin[1]:.6f}, {origin[2]:.1f} m) as the origin")
    source = "global" if origin is not None else "local"
    asm = PoseAssembler(origin, source, system_id=vehicle[0] if vehicle else None,
                        component_id=vehicle[1] if vehicle else None)
    rows = []
    first_pose = None
    t0 = start_epoch
    n_msgs = 0
    reader = TlogReader(path)
    for stamp, msg in reader:
        n_msgs += 1
        if t0 is None:
            t0 = stamp
        pose = asm.feed(msg, stamp)
        if pose is not None:
            pose["time"] -= t0
            if first_pose is None:
                first_pose = dict(pose)
            rows.append((pose["time"], pose["x"], pose["y"], pose["z"], pose["yaw"]))
    arr = np.array(rows, dtype=float).reshape(-1, 5)
    poses = {k: arr[:, i] for i, k in enumerate(("time", "x", "y", "z", "yaw"))}
    if n_msgs == 0 and reader.n_records == 0:
        raise TelemetryError(f"{path}: no MAVLink messages (not a .tlog?)")
    if n_msgs == 0:
        raise TelemetryError(f"{path}: {reader.n_records} MAVLink records but no usable time "
                             f"stamp ({reader.summary()})")
    scan = TelemetryScan(path=path, origin=origin, position_source=source,
                         start_epoch=float(t0), n_messages=n_msgs,
                         n_bad=asm.n_bad + reader.defects["garbled"], poses=poses,
                         first_pose=first_pose, issues=issues, defects=dict(reader.defects),
                         vehicle=(asm.system_id, asm.component_id) if asm.system_id else None,
                         others={sender_label(k): n for k, n in asm.others.items()},
                         glitches=asm.gate.n_glitches, restarts=asm.clock.counts["restarts"])
    if reader.summary():
        issues.append(reader.summary())
    if asm.others:
        issues.append(f"{path}: messages of other MAVLink senders ignored (the vehicle is "
                      f"{sender_label(scan.vehicle)}): {format_senders(asm.others)}")
    if asm.n_no_fix:
        issues.append(f"{path}: {asm.n_no_fix} GLOBAL_POSITION_INT without a GPS fix "
                      f"(lat = lon = 0) skipped")
    if asm.n_far:
        o = "the autopilot's EKF origin" if origin is None else \
            f"the ENU origin ({origin[0]:.6f}, {origin[1]:.6f}, {origin[2]:.1f} m)"
        issues.append(f"{path}: {asm.n_far} positions more than "
                      f"{asm.MAX_POSITION_M / 1e3:.0f} km from {o} skipped: a wrong origin?")
    if asm.n_bad - asm.n_far:
        issues.append(f"{path}: {asm.n_bad - asm.n_far} MAVLink packets with non-finite or "
                      f"out-of-range values skipped")
    if asm.gate.n_glitches:
        issues.append(f"{path}: {asm.gate.n_glitches} position(s) dropped by the motion gate "
                      f"(a jump of up to {asm.gate.worst_jump_m:.0f} m the reported velocity and "
                      f"the airframe cannot make; GPS glitch?)"
                      + (f"; {asm.gate.n_resets} re-anchoring(s) on positions that kept agreeing"
                         if asm.gate.n_resets else ""))
    if scan.restarts:
        issues.append(f"{path}: the autopilot's boot clock restarted {scan.restarts} time(s) "
                      f"(a reboot?); poses re-anchored on the new boot clock")
    if scan.n_poses == 0:
        issues.append(f"{path}: {n_msgs} messages but no pose (needs ATTITUDE and "
                      f"{'GLOBAL_POSITION_INT' if source == 'global' else 'LOCAL_POSITION_NED'})")
        return scan
    t = poses["time"]
    d = np.diff(t)
    for i in np.flatnonzero(d > gap_s):
        scan.gaps.append((float(t[i]), float(t[i + 1])))
    if scan.gaps:
        worst = max(b - a for a, b in scan.gaps)
        issues.append(f"{path}: {len(scan.gaps)} telemetry gap(s) longer than {gap_s:g} s "
                      f"(longest {worst:.1f} s, first at {scan.gaps[0][0]:.1f} s); pulses in "
                      f"them have no pose")
    if duration_s is not None:
        if t[-1] < 0 or t[0] > duration_s:
            issues.append(f"{path}: telemetry ({t[0]:.1f} .. {t[-1]:.1f} s) does not overlap the "
                          f"IQ recording (0 .. {duration_s:.1f} s): wrong log or clock?")
        else:
            if t[0] > gap_s:
                issues.append(f"{path}: telemetry starts {t[0]:.1f} s after the IQ; pulses "
                              f"before that have no pose")
            if t[-1] < duration_s - gap_s:
                issues.append(f"{path}: telemetry ends at {t[-1]:.1f} s, before the end of the "
                              f"IQ ({duration_s:.1f} s); later pulses have no pose")
    return scan
