"""What the live web map shows: the feed state and its JSON events (docs/web_map.md).

Messages arrive as dicts in the schemas of docs/architecture.md "Messages"
(ENU metres about a geodetic origin), with their kind given by whoever hands
them over (a GRC port, or the monitor's classifier); it must be the kind
core.messages.classify reads from the keys, so a message on the wrong port
is dropped. Each is validated (core.messages) and checked for range, then
turned into one JSON event: the message's own keys, ``"kind"``, and
``"lat_deg"``/``"lon_deg"`` where the message has a position, converted
about the configured origin with core.frames.enu_to_geodetic: this is the
only place the page's coordinates are made. Estimates also carry their
status and 95 % ellipse (core.confidence). A malformed message is dropped
with a logged warning and counted; nothing here raises for bad input.

The events are fanned out to subscribers (one per browser), each a bounded
queue: a subscriber that does not keep up is cut off (the page reconnects
and starts again from a full snapshot) rather than slowing the flowgraph.
No GNU Radio here: the GRC block and ``gyrocopter monitor --web`` feed it.
"""
from __future__ import annotations

import collections
import datetime
import json
import logging
import math
import queue
import threading
import time

import numpy as np

from ..core import messages
from ..core.confidence import CONFIDENCE_LEVEL, N_SIGMA_95, ellipse_axes, grown_covariance
from ..core.ellipse import covariance_ellipse
from ..core.frames import enu_to_geodetic, wrap_pi
from ..core.jsonutil import to_jsonable

log = logging.getLogger("gyrocopter.web")

KINDS = ("pulse", "estimate", "pose", "setpoint", "tag_state", "channel_state")
# kinds that are valid messages but not drawn (the monitor also sees rssi windows)
IGNORED_KINDS = ("window",)
STATUSES = ("searching", "tracking", "localized")

# Plausibility bounds where numbers enter: an ENU position or ellipse farther
# than this from the origin is not a field site (the flat-origin conversion
# would also be meaningless there).
MAX_ENU_M = 1.0e6
MAX_TAGS = 64
MAX_SIGMA_Q = 100.0          # m per sqrt(s): a random walk beyond this is no animal's
ELLIPSE_POINTS = 48
_VALIDATORS = {"pulse": messages.validate_pulse, "estimate": messages.validate_estimate,
               "pose": messages.validate_pose, "setpoint": messages.validate_setpoint,
               "tag_state": messages.validate_tag_state,
               "channel_state": messages.validate_channel_state}
# a noise floor outside this (dBFS + the RSSI offset) is no receiver's
NOISE_DB_RANGE = (-300.0, 100.0)
MAX_FLIGHT_TIME_S = 86400.0
# the pulse detector's settings the page shows (docs/detector.md), each checked
# finite within these bounds where it enters (the block's parameter ranges)
DETECTOR_SETTINGS = {"pulse_width_s": (1e-4, 1.0), "freq_tolerance_hz": (0.0, 1e6),
                     "threshold_db": (0.0, 60.0), "false_alarms_per_hour": (1e-6, 1e6),
                     "min_width_factor": (0.0, 10.0), "max_width_factor": (0.0, 100.0),
                     "fold_pulses": (1, 1000)}


def check_origin(origin):
    """(lat_deg, lon_deg[, alt_m]) -> checked (lat, lon, alt) floats; ValueError naming it."""
    try:
        vals = [float(v) for v in origin]
    except (TypeError, ValueError):
        raise ValueError(f"origin must be (lat_deg, lon_deg[, alt_m]), got {origin!r}") from None
    if len(vals) == 2:
        vals.append(0.0)
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals) \
            or not (-90.0 <= vals[0] <= 90.0 and -180.0 <= vals[1] <= 180.0):
        raise ValueError(f"origin must be finite (lat_deg in [-90, 90], lon_deg in [-180, 180]"
                         f"[, alt_m]), got {origin!r}")
    return tuple(vals)


def tag_status(estimate):
    """searching | tracking | suspect | localized (mission.result.tag_status, the one rule);
    an estimate flagged ``suspect`` is shown suspect even if it says localized: the
    page never shows a belief the model does not explain as localized."""
    from ..mission.result import tag_status as record_status
    if estimate is not None and estimate.get("suspect"):
        return "suspect"
    return record_status(estimate)


def utc_iso(unix_s):
    """UNIX seconds -> ISO 8601 UTC with milliseconds and a Z."""
    dt = datetime.datetime.fromtimestamp(unix_s, tz=datetime.timezone.utc)
    return dt.strftime("%Y-%m-%dT%H:%M:%S.") + f"{dt.microsecond // 1000:03d}Z"


class Subscription:
    """One client's bounded queue of JSON event strings."""

    def __init__(self, maxsize):
        self.queue = queue.Queue(maxsize=maxsize)
        self.overflowed = False

    def offer(self, line):
        try:
            self.queue.put_nowait(line)
        except queue.Full:
            self.overflowed = True


class Feed:
    """Feed state of the web map (see module docstring).

    Parameters
    ----------
    origin : (lat_deg, lon_deg[, alt_m]) of the ENU frame of the messages.
    tag_names : optional names by tag index (default "tag<k>"); named tags
        are listed from the start, as searching.
    track_len, pulses_len : how many track points / recent pulses are kept.
    pose_interval_s : poses closer than this in message time are folded
        into the state but not sent as events (the state snapshot still
        carries the latest), so a 50 Hz telemetry does not flood a tablet.
    queue_len : events buffered per client before it is cut off.
    clock : UNIX-time source (the host clock), for when a message arrived.
    tag_freqs : optional carriers (Hz) by tag index, shown before a tag is heard.
    utc_offset_s : flight UTC minus the messages' receiver time (0: the
        receiver clock is UNIX time, as live and in the project's recordings);
        "last heard" is the flight's UTC of the pulse, not the host's clock,
        so a paced replay shows when the tag was heard in the flight.
    detector : the pulse detector's settings shown beside the channels
        (``check_detector_settings``: pulse_width_s, freq_tolerance_hz,
        threshold_db, false_alarms_per_hour, ...), or None (not known, e.g.
        the monitor of a ZMQ feed).
    """

    def __init__(self, origin, tag_names=None, track_len=3000, pulses_len=1000,
                 pose_interval_s=0.1, queue_len=2000, clock=time.time, tag_freqs=None,
                 utc_offset_s=0.0, detector=None):
        self.origin = check_origin(origin)
        self._init_operator(tag_freqs, utc_offset_s)
        self.detector = None if detector is None else check_detector_settings(detector)
        self.tag_names = list(tag_names) if tag_names else []
        self.pose_interval_s = float(pose_interval_s)
        self.queue_len = int(queue_len)
        self.clock = clock
        self._lock = threading.Lock()
        self._subs = set()
        self.seq = 0
        self.received = {k: 0 for k in KINDS}
        self.ignored = 0
        self.dropped = collections.Counter()      # reason -> count
        self.slow_clients = 0
        self.tags = {}                            # tag -> row dict
        self.channels = {}                        # tag -> the detector's channel state
        self.estimates = {}                       # tag -> last estimate event
        self.pose = None                          # last pose event
        self.setpoint = None
        self.track = collections.deque(maxlen=int(track_len))     # [lat, lon]
        self.pulses = collections.deque(maxlen=int(pulses_len))   # pulse events with a position
        self._last_pose_time = None
        for k in range(min(len(self.tag_names), MAX_TAGS)):
            self._tag_row(k)        # expected tags are listed, "searching", before first heard
        for k in range(min(len(self.tag_freqs), MAX_TAGS)):
            self._channel_row(k)    # and their channels, "waiting" for the detector's state

    # -- input ------------------------------------------------------------

    @property
    def n_dropped(self):
        return sum(self.dropped.values())

    def publish(self, kind, msg):
        """Hand over one message; returns its event (dict) or None if it was not sent.

        Never raises: malformed messages are dropped, logged and counted in
        ``dropped`` (by reason); windows are counted in ``ignored``.
        """
        try:
            with self._lock:
                if kind in IGNORED_KINDS:
                    self.ignored += 1
                    return None
                if kind not in KINDS:
                    return self._drop("unknown kind", f"message of unknown kind {kind!r}")
                if not isinstance(msg, dict):
                    return self._drop(f"malformed {kind}", f"dropping {kind}: not a dict "
                                      f"({type(msg).__name__})")
                if messages.classify(msg) != kind:      # e.g. a pulse wired to the pose port
                    return self._drop(f"not a {kind}", f"dropping a {messages.classify(msg)} "
                                      f"handed over as a {kind}")
                try:
                    event = self._event(kind, msg)
                except (messages.MessageError, ValueError, TypeError, KeyError) as exc:
                    return self._drop(f"malformed {kind}", f"dropping {kind}: {exc}")
                self.received[kind] += 1
                if event is None:              # folded in, not sent (decimated pose)
                    return None
                self.seq += 1
                event["seq"] = self.seq
                line = json.dumps(to_jsonable(event), allow_nan=False, separators=(",", ":"))
                for sub in self._subs:
                    sub.offer(line)
                return event
        except Exception as exc:  # noqa: BLE001  (never into a message handler)
            return self._drop("internal error", f"dropping {kind}: {type(exc).__name__}: {exc}")

    def _drop(self, reason, text):
        self.dropped[reason] += 1
        n = self.n_dropped
        if n <= 10 or n % 100 == 0:
            log.warning("web map: %s (%d dropped so far)", text, n)
        return None

    def _latlon(self, x, y, z=0.0):
        for key, v in (("x", x), ("y", y), ("z", z)):
            if abs(v) > MAX_ENU_M:
                raise ValueError(f"key '{key}' = {v!r} m is beyond {MAX_ENU_M:g} m of the origin")
        lat, lon, _ = enu_to_geodetic(np.array([x]), np.array([y]), np.array([z]), *self.origin)
        return float(lat[0]), float(lon[0])

    def _tag_row(self, tag):
        if tag < 0:
            raise ValueError(f"key 'tag' must be >= 0, got {tag}")
        if tag not in self.tags:
            if len(self.tags) >= MAX_TAGS:
                raise ValueError(f"tag {tag}: more than {MAX_TAGS} tags")
            name = self.tag_names[tag] if tag < len(self.tag_names) else f"tag{tag}"
            self.tags[tag] = {"tag": tag, "name": name, "status": "searching",
                              "lat_deg": None, "lon_deg": None, "semi_major_m": None,
                              "semi_minor_m": None, "orientation_deg": None,
                              "estimate_time": None, "n_updates": 0, "pulses": 0,
                              "last_heard_unix_s": None, "last_heard_utc": None,
                              "last_heard_time": None, "last_rssi_db": None,
                              "freq_hz": (self.tag_freqs[tag] if tag < len(self.tag_freqs)
                                          else None),
                              "snr_db": None, "age_s": None}
        return self.tags[tag]

    def _event(self, kind, msg):
        msg = _VALIDATORS[kind](msg)
        event = {k: v for k, v in msg.items() if k != "kind"}
        event["kind"] = kind
        now = self.clock()
        event["received_unix_s"] = now
        self._note_flight_time(msg["time"])
        if kind == "pulse":
            if msg["pose_valid"]:
                event["lat_deg"], event["lon_deg"] = self._latlon(msg["x"], msg["y"], msg["z"])
            row = self._tag_row(int(msg["tag"]))
            row["pulses"] += 1
            row["last_heard_unix_s"] = now
            event["flight_utc"] = self._flight_utc(msg["time"])
            row["last_heard_utc"] = event["flight_utc"]
            row["last_heard_time"] = float(msg["time"])
            row["last_rssi_db"] = float(msg["rssi_db"])
            row["snr_db"] = float(msg["snr_db"])
            row["freq_hz"] = float(msg["freq_hz"])
            if msg["pose_valid"]:
                self.pulses.append(event)
        elif kind == "estimate":
            growth = _checked_growth(msg)
            event["lat_deg"], event["lon_deg"] = self._latlon(msg["x"], msg["y"])
            major, minor, heading = ellipse_axes(msg["cov"])
            if not major <= MAX_ENU_M:
                raise ValueError(f"key 'cov': 95 % semi-axis {major:g} m beyond {MAX_ENU_M:g} m")
            ring = covariance_ellipse(msg["cov"], n_sigma=N_SIGMA_95, n_points=ELLIPSE_POINTS)
            rlat, rlon, _ = enu_to_geodetic(msg["x"] + ring[0], msg["y"] + ring[1],
                                            np.zeros(ring.shape[1]), *self.origin)
            event.update(status=tag_status(msg), confidence=CONFIDENCE_LEVEL,
                         semi_major_m=major, semi_minor_m=minor,
                         orientation_deg=math.degrees(heading),
                         ellipse=[[float(a), float(b)] for a, b in zip(rlat, rlon)])
            row = self._tag_row(int(msg["tag"]))
            row.update(status=event["status"], lat_deg=event["lat_deg"], lon_deg=event["lon_deg"],
                       semi_major_m=major, semi_minor_m=minor,
                       orientation_deg=event["orientation_deg"], estimate_time=float(msg["time"]),
                       n_updates=int(msg["n_updates"]))
            self._grown[int(msg["tag"])] = dict(growth, x=float(msg["x"]), y=float(msg["y"]),
                                                cov=[float(v) for v in msg["cov"]],
                                                time=float(msg["time"]))
            self.estimates[int(msg["tag"])] = event
        elif kind == "pose":
            event["lat_deg"], event["lon_deg"] = self._latlon(msg["x"], msg["y"], msg["z"])
            event["heading_deg"] = math.degrees(float(wrap_pi(msg["yaw"]))) % 360.0
            last = self._last_pose_time
            self.pose = event
            if last is not None and 0.0 <= msg["time"] - last < self.pose_interval_s:
                return None
            self._last_pose_time = float(msg["time"])
            self.track.append([event["lat_deg"], event["lon_deg"]])
        elif kind == "setpoint":
            self.setpoint = event
        elif kind == "tag_state":
            # the tag's measured carrier and rate in its row (docs/detector.md
            # "Tags characterized in flight")
            row = self._tag_row(int(msg["tag"]))
            row.update(carrier_offset_hz=float(msg["carrier_offset_hz"]),
                       period_s=float(msg["period_s"]), off_nominal=bool(msg["off_nominal"]))
        elif kind == "channel_state":
            self._channel_state(msg)
            return None        # folded into the state (it comes once a second anyway)
        return event

    def _channel_row(self, tag):
        tag = _tag_index("tag", tag)
        if tag not in self.channels:
            name = self.tag_names[tag] if tag < len(self.tag_names) else f"tag{tag}"
            self.channels[tag] = {
                "tag": tag, "name": name,
                "freq_hz": self.tag_freqs[tag] if tag < len(self.tag_freqs) else None,
                "time": None, "detecting": False, "noise_db": None, "masked": False,
                "masked_cells": 0, "pulses": 0, "pulses_last_s": 0, "rejected_events": 0,
                "false_alarm_budget_used": 0.0}
        return self.channels[tag]

    def _channel_state(self, msg):
        """One channel_state (validated): the channel's row, its noise floor checked for range."""
        noise = msg.get("noise_db")
        if noise is not None and not NOISE_DB_RANGE[0] <= noise <= NOISE_DB_RANGE[1]:
            raise ValueError(f"key 'noise_db' = {noise!r} dB is outside {NOISE_DB_RANGE}")
        row = self._channel_row(int(msg["tag"]))
        row.update(time=float(msg["time"]), detecting=bool(msg["detecting"]),
                   noise_db=None if noise is None else float(noise),
                   masked=bool(msg["masked"]), masked_cells=int(msg["masked_cells"]),
                   pulses=int(msg["pulses"]), pulses_last_s=int(msg["pulses_last_s"]),
                   rejected_events=int(msg["rejected_events"]),
                   false_alarm_budget_used=float(msg["false_alarm_budget_used"]))

    # -- output -----------------------------------------------------------

    def subscribe(self):
        sub = Subscription(self.queue_len)
        with self._lock:
            self._subs.add(sub)
        return sub

    def unsubscribe(self, sub):
        with self._lock:
            self._subs.discard(sub)
            if sub.overflowed:
                self.slow_clients += 1

    @property
    def n_subscribers(self):
        with self._lock:
            return len(self._subs)

    def snapshot(self, full=False):
        """The "state" event: tag table, counts, last pose and setpoint; with
        ``full`` also the track, recent pulses and every estimate (a new client's start)."""
        with self._lock:
            now = self.clock()
            lat, lon, alt = self.origin
            snap = {"kind": "state", "seq": self.seq, "server_unix_s": now,
                    "server_utc": utc_iso(now), "full": bool(full),
                    "origin": {"lat_deg": lat, "lon_deg": lon, "alt_m": alt},
                    "confidence": CONFIDENCE_LEVEL,
                    "received": dict(self.received), "ignored": self.ignored,
                    "dropped": self.n_dropped, "dropped_by_reason": dict(self.dropped),
                    "tags": [self._row_now(self.tags[k]) for k in sorted(self.tags)],
                    "pose": self.pose, "setpoint": self.setpoint}
            snap.update(self._operator_snapshot())
            if full:
                snap["track"] = [list(p) for p in self.track]
                snap["pulses"] = list(self.pulses)
                snap["estimates"] = [self.estimates[k] for k in sorted(self.estimates)]
            return to_jsonable(snap)

    def snapshot_json(self, full=False):
        return json.dumps(self.snapshot(full), allow_nan=False, separators=(",", ":"))


    # -- the operator's view: flight time, vehicle, commander, actions ------------------
    # (kept apart from the map's state above; docs/web_map.md "Operator")

    def _init_operator(self, tag_freqs, utc_offset_s):
        self.tag_freqs = [float(f) for f in (tag_freqs or [])]
        if not all(math.isfinite(f) and f > 0 for f in self.tag_freqs):
            raise ValueError(f"tag_freqs must be positive finite Hz, got {tag_freqs!r}")
        if not (isinstance(utc_offset_s, (int, float)) and math.isfinite(utc_offset_s)):
            raise ValueError(f"utc_offset_s must be a finite number, got {utc_offset_s!r}")
        self.utc_offset_s = float(utc_offset_s)
        self.flight_time = None                   # latest receiver time of any message
        self.vehicle = {"mode": None, "armed": None, "battery_pct": None, "gps_fix": None,
                        "commander_state": None, "commander_text": None,
                        "battery_time_left_s": None, "guided_limits": None}
        self.actions_enabled = False
        self.clips_enabled = False                # the server serves /clip/<tag>.wav (.png)
        self.action_log = collections.deque(maxlen=50)
        self.planner = None                       # the planner's operator state (update_planner)
        self._grown = {}                          # tag -> what its ellipse is grown from

    def _flight_utc(self, t):
        try:
            return utc_iso(float(t) + self.utc_offset_s)
        except (OverflowError, OSError, ValueError):
            return None

    def _note_flight_time(self, t):
        t = float(t)
        if math.isfinite(t) and (self.flight_time is None or t > self.flight_time):
            self.flight_time = t

    def _row_now(self, row):
        out = dict(row)
        if row["last_heard_time"] is not None and self.flight_time is not None:
            out["age_s"] = max(0.0, self.flight_time - row["last_heard_time"])
        out["planner"] = self._planner_role(row["tag"])
        out.update(self._grown_ellipse(row["tag"]))
        return out

    def _grown_ellipse(self, tag):
        """The tag's 95 % ellipse grown by its random walk (the estimate's
        ``sigma_q``, core.confidence.grown_covariance) from the estimate's time to
        the flight clock (``flight_time``): semi-axes, orientation, the ring in
        lat/lon and the time it is grown to (receiver s, flight UTC). Without
        ``sigma_q`` it is the estimate's own; no estimate: nothing."""
        g = self._grown.get(tag)
        if g is None:
            return {"ellipse": None, "ellipse_time": None, "ellipse_utc": None, "grown_s": None}
        shown = g["time"] if self.flight_time is None else max(g["time"], self.flight_time)
        age = shown - g["time"] if g["sigma_q"] is not None else 0.0
        cov = grown_covariance(g["cov"], g["sigma_q"] or 0.0, age).ravel()
        major, minor, heading = ellipse_axes(cov)
        out = {"ellipse_time": g["time"] + age, "ellipse_utc": self._flight_utc(g["time"] + age),
               "grown_s": age, "ellipse": None}
        if major <= MAX_ENU_M:
            ring = covariance_ellipse(cov, n_sigma=N_SIGMA_95, n_points=ELLIPSE_POINTS)
            rlat, rlon, _ = enu_to_geodetic(g["x"] + ring[0], g["y"] + ring[1],
                                            np.zeros(ring.shape[1]), *self.origin)
            out.update(semi_major_m=major, semi_minor_m=minor,
                       orientation_deg=math.degrees(heading),
                       ellipse=[[float(a), float(b)] for a, b in zip(rlat, rlon)])
        return out

    def _planner_role(self, tag):
        """What the planner makes of the tag: "chosen", "set aside", "silent" or None."""
        p = self.planner
        if p is None:
            return None
        if p["chosen"] == tag:
            return "chosen"
        if tag in p["set_aside"]:
            return "set aside"
        return "silent" if tag in p["silent"] else None

    def _operator_snapshot(self):
        return {"flight_time": self.flight_time,
                "flight_utc": None if self.flight_time is None
                else self._flight_utc(self.flight_time),
                "vehicle": dict(self.vehicle, **self._flight_time_left()),
                "actions_enabled": self.actions_enabled, "clips_enabled": self.clips_enabled,
                "actions": list(self.action_log), "planner": self.planner,
                "channels": [self._channel_now(self.channels[k]) for k in sorted(self.channels)],
                "detector": self.detector}

    def _channel_now(self, row):
        out = dict(row)
        out["age_s"] = (None if row["time"] is None or self.flight_time is None
                        else max(0.0, self.flight_time - row["time"]))
        return out

    def _flight_time_left(self):
        """The vehicle's flight time left (s) at the flight clock: the planner's
        budget (its flight-time budget or the battery's figure, whichever is lower,
        docs/planner.md "Endurance") counted down from when it said it, else the
        autopilot's own battery figure; None when neither is known."""
        p = self.planner
        if p is not None and p.get("flight_time_left_s") is not None:
            said = p["budget_time"]
            now = said if self.flight_time is None else max(said, self.flight_time)
            return {"flight_time_left_s": max(0.0, p["flight_time_left_s"] - (now - said)),
                    "flight_time_left_from": "planner"}
        left = self.vehicle.get("battery_time_left_s")
        if left is not None:
            return {"flight_time_left_s": left, "flight_time_left_from": "battery"}
        return {"flight_time_left_s": None, "flight_time_left_from": None}

    def tag_name(self, tag):
        """The name the page shows for ``tag`` (``tag<N>`` when it has none yet)."""
        with self._lock:
            row = self.tags.get(tag)
            return str(row["name"]) if row and row.get("name") else f"tag{tag}"

    def update_vehicle(self, status):
        """Vehicle status (any of mode, armed, battery_pct, gps_fix) or the
        commander's status message (state, text, mode, armed); never raises:
        a bad value is dropped and counted like a bad message."""
        try:
            with self._lock:
                if not isinstance(status, dict):
                    raise ValueError(f"not a dict ({type(status).__name__})")
                v = dict(self.vehicle)
                if "state" in status:                       # mavlink_commander's status port
                    v["commander_state"] = str(status["state"])[:32]
                if "text" in status:                        # a gate change (not a report)
                    v["commander_text"] = str(status["text"])[:120]
                limits = status.get("guided_limits")
                if limits is not None:                      # ArduPilot's DO_GUIDED_LIMITS
                    if not isinstance(limits, dict):
                        raise ValueError("key 'guided_limits' must be a dict")
                    v["guided_limits"] = str(limits.get("text", ""))[:120]
                if status.get("mode"):
                    v["mode"] = str(status["mode"])[:32]
                if "armed" in status:
                    v["armed"] = bool(status["armed"])
                battery = status.get("battery")
                if battery is not None:                     # the commander's BATTERY_STATUS
                    if not isinstance(battery, dict):
                        raise ValueError("key 'battery' must be a dict")
                    if battery.get("remaining_pct") is not None:
                        status = dict(status, battery_pct=battery["remaining_pct"])
                    left = battery.get("time_left_s")
                    if left is not None:
                        left = float(left)
                        if not (math.isfinite(left) and 0.0 <= left <= MAX_FLIGHT_TIME_S):
                            raise ValueError(f"key 'battery.time_left_s' = {left!r} is not "
                                             f"0..{MAX_FLIGHT_TIME_S:g} s")
                        v["battery_time_left_s"] = left
                if status.get("battery_pct") is not None:
                    pct = float(status["battery_pct"])
                    if not (math.isfinite(pct) and 0.0 <= pct <= 100.0):
                        raise ValueError(f"key 'battery_pct' = {pct!r} is not 0..100 %")
                    v["battery_pct"] = pct
                if status.get("gps_fix") is not None:
                    fix = status["gps_fix"]
                    if isinstance(fix, bool) or not isinstance(fix, int) or not 0 <= fix <= 8:
                        raise ValueError(f"key 'gps_fix' = {fix!r} is not a GPS fix type 0..8")
                    v["gps_fix"] = fix
                self.vehicle = v
            return True
        except (ValueError, TypeError) as exc:
            with self._lock:
                self._drop("malformed vehicle status", f"dropping vehicle status: {exc}")
            return False

    def note_action(self, record):
        """An operator action (web/actions.py) for the page's log, fanned out as an
        event; stamped with the flight clock (``flight_time``, receiver s, and
        ``flight_utc``) the page showed when it was taken, for the flight record."""
        with self._lock:
            t = self.flight_time
            record = dict(record, flight_time=t,
                          flight_utc=None if t is None else self._flight_utc(t))
            self.action_log.append(record)
            self.seq += 1
            event = dict(record, kind="action", seq=self.seq)
            line = json.dumps(to_jsonable(event), allow_nan=False, separators=(",", ":"))
            for sub in self._subs:
                sub.offer(line)
            return event

    def update_planner(self, state):
        """The planner's operator state (planner block ``state`` port: paused, held,
        chosen, set_aside, silent, choice_ended, and the answer to a command);
        checked, kept for the page and fanned out as a ``planner`` event; never
        raises: a bad one is dropped and counted like a bad message."""
        try:
            p = check_planner_state(state)
        except (ValueError, TypeError) as exc:
            with self._lock:
                self._drop("malformed planner state", f"dropping planner state: {exc}")
            return False
        with self._lock:
            if p["command"] is None and self.planner is not None:
                p["command"] = self.planner["command"]      # keep the last answer shown
            self.planner = p
            self.seq += 1
            line = json.dumps(to_jsonable(dict(p, kind="planner", seq=self.seq)),
                              allow_nan=False, separators=(",", ":"))
            for sub in self._subs:
                sub.offer(line)
        return True


def _checked_growth(msg):
    """The estimate's optional ``sigma_q`` (m per sqrt(s), finite, 0..MAX_SIGMA_Q)
    and ``suspect`` (bool), checked where they enter; ValueError naming the key."""
    q = msg.get("sigma_q")
    if q is not None:
        if isinstance(q, bool) or not isinstance(q, (int, float, np.floating)) \
                or not (math.isfinite(q) and 0.0 <= q <= MAX_SIGMA_Q):
            raise ValueError(f"key 'sigma_q' must be 0..{MAX_SIGMA_Q:g} m per sqrt(s), got {q!r}")
        q = float(q)
    suspect = msg.get("suspect", False)
    if not isinstance(suspect, (bool, np.bool_)):
        raise ValueError(f"key 'suspect' must be a bool, got {suspect!r}")
    return {"sigma_q": q}


def _tag_index(key, v, allow_none=False):
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int) or not (-1 if allow_none else 0) <= v < MAX_TAGS:
        raise ValueError(f"key '{key}' must be a tag index, got {v!r}")
    return v


def check_detector_settings(settings):
    """The pulse detector's settings for the page -> a checked copy (known keys of
    DETECTOR_SETTINGS only, each finite within its bounds); ValueError naming the key."""
    if not isinstance(settings, dict):
        raise ValueError(f"detector: expected a dict of settings, got {type(settings).__name__}")
    unknown = sorted(set(settings) - set(DETECTOR_SETTINGS))
    if unknown:
        raise ValueError(f"detector: unknown setting(s) {', '.join(map(str, unknown))} "
                         f"(known: {', '.join(DETECTOR_SETTINGS)})")
    out = {}
    for key, (lo, hi) in DETECTOR_SETTINGS.items():
        if key not in settings:
            continue
        v = settings[key]
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not (math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"detector: key '{key}' must be a finite number in [{lo:g}, {hi:g}], "
                             f"got {v!r}")
        out[key] = int(v) if key == "fold_pulses" else float(v)
    return out


def check_planner_state(state):
    """The planner block's state dict -> a checked copy (ValueError naming the key)."""
    if not isinstance(state, dict):
        raise ValueError(f"not a dict ({type(state).__name__})")
    out = {}
    for key in ("paused", "held"):
        if not isinstance(state.get(key), (bool, np.bool_)):
            raise ValueError(f"key '{key}' must be a bool, got {state.get(key)!r}")
        out[key] = bool(state[key])
    out["chosen"] = _tag_index("chosen", state.get("chosen", -1), allow_none=True)
    for key in ("set_aside", "silent"):
        values = state.get(key, [])
        if isinstance(values, (str, bytes, dict)) or not hasattr(values, "__len__") \
                or len(values) > MAX_TAGS:
            raise ValueError(f"key '{key}' must be a list of tag indices")
        out[key] = sorted(_tag_index(key, float(v)) for v in values)
    out["choice_ended"] = str(state.get("choice_ended", ""))[:120]
    left = state.get("flight_time_left_s")
    out["flight_time_left_s"] = out["budget_time"] = None
    if left is not None:                  # the planner's budget at its time budget_time
        for key in ("flight_time_left_s", "budget_time"):
            v = state.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) \
                    or not math.isfinite(v):
                raise ValueError(f"key '{key}' must be a finite number, got {v!r}")
        if not 0.0 <= left <= MAX_FLIGHT_TIME_S:
            raise ValueError(f"key 'flight_time_left_s' = {left!r} is not 0..{MAX_FLIGHT_TIME_S:g} s")
        out["flight_time_left_s"], out["budget_time"] = float(left), float(state["budget_time"])
    cmd = state.get("command")
    if cmd is None:
        out["command"] = None
    else:
        if not isinstance(cmd, dict):
            raise ValueError("key 'command' must be a dict")
        cid = cmd.get("id", 0)
        if isinstance(cid, float) and cid.is_integer():
            cid = int(cid)
        if isinstance(cid, bool) or not isinstance(cid, int) or cid < 0:
            raise ValueError(f"key 'command.id' must be an integer >= 0, got {cid!r}")
        if not isinstance(cmd.get("ok"), (bool, np.bool_)):
            raise ValueError(f"key 'command.ok' must be a bool, got {cmd.get('ok')!r}")
        out["command"] = {"id": cid, "cmd": str(cmd.get("cmd", ""))[:32],
                          "tag": _tag_index("command.tag", cmd.get("tag", -1), allow_none=True),
                          "ok": bool(cmd["ok"]), "text": str(cmd.get("text", ""))[:160]}
    return out
