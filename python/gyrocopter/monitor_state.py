"""What a live monitor has seen of a message feed: counts per kind, per-tag
pulses and latest estimate, the vehicle path and the last setpoint; and the
decoding of untrusted frames into it.

Shared by `gyrocopter monitor` (cli/monitor.py) and the QT panel
(qt_monitor_block.py); messages are told apart by ``core.messages.classify``
and checked against their schema (``core.messages.validate_*``). Frames are
decoded without GNU Radio (``pmtwire``, bounded; or JSON).
"""
from __future__ import annotations

import json
import math
from collections import deque

from .analysis.channel_clips import ChannelHistory, is_channel_iq
from .core.validate import finite
from .mission.result import check_origin, format_tag_table, tag_result
from .core.messages import (MESSAGE_KINDS, MessageError, classify, validate_channel_state,
                            validate_estimate, validate_pose, validate_pulse, validate_setpoint,
                            validate_tag_state,
                            validate_window)
from .pmtwire import MAX_FRAME_BYTES, FrameError, decode_dict

BAD_FRAME_REASONS = ("oversize", "undecodable", "invalid", "tag_cap")
MAX_TAGS = 256                           # tags shown; a frame for a further tag is bad
CLIP_HISTORY_S = 10.0                    # seconds of each tag's channel kept for the page
VALIDATORS = {"pulse": validate_pulse, "estimate": validate_estimate,
              "setpoint": validate_setpoint, "pose": validate_pose, "window": validate_window,
              "tag_state": validate_tag_state, "channel_state": validate_channel_state}


class MonitorState:
    """What the monitor has seen: per-tag pulses and estimate, vehicle path, setpoint.

    ``origin`` (lat, lon[, alt] of the feed's ENU frame), ``start_epoch``
    (UNIX seconds of receiver time 0; 0.0 when the receiver clock is UNIX
    time, as UHD's rx_time from the PC clock) and ``tag_names`` only serve
    the tag table (``records``, mission.result.tag_result): without an origin
    it shows ENU metres, without a start epoch receiver seconds. With
    ``tag_freqs`` (the expected tags' carriers, Hz) every expected tag is
    listed from the start, as searching, with its nominal carrier.
    """

    def __init__(self, path_len=5000, pulses_len=5000, max_tags=MAX_TAGS, origin=None,
                 start_epoch=None, tag_names=None, tag_freqs=None):
        self.origin = check_origin(origin)
        self.start_epoch = None if start_epoch is None else finite("start_epoch", start_epoch)
        self.tag_names = list(tag_names) if tag_names else []
        self.tag_freqs = [finite(f"tag_freqs[{k}]", f) for k, f in enumerate(tag_freqs or [])]
        self.counts = {k: 0 for k in MESSAGE_KINDS}
        self.bad_frames = 0
        self.bad_reasons = {k: 0 for k in BAD_FRAME_REASONS}
        self.links_dropped = 0   # connections ZMQ closed (e.g. a frame above ZMQ_MAX_MSG_BYTES)
        self.max_tags = int(max_tags)
        self.tags = {}                      # tag -> dict(pulses, last_pulse, estimate)
        self.pose = None
        self.path = deque(maxlen=path_len)  # (x, y)
        self.pulses = deque(maxlen=pulses_len)
        self.setpoint = None
        self.t_first = None
        self.t_last = None
        # the detector's channel_iq (not a classify kind): the last seconds of each
        # tag's channel, for the web page's confirmation clip (analysis.channel_clips)
        self.clip_history = ChannelHistory(CLIP_HISTORY_S)
        self.n_channel_iq = 0
        for k in range(min(len(self.tag_freqs), self.max_tags)):
            self._tag(k)

    def _tag(self, k):
        return self.tags.setdefault(int(k), {"pulses": 0, "with_pose": 0, "last_pulse": None,
                                             "estimate": None})

    def ingest(self, frame, max_bytes=MAX_FRAME_BYTES):
        """One untrusted frame: decode, check, add. Returns its kind, or None if it was bad
        (counted in ``bad_frames`` and ``bad_reasons``)."""
        if len(frame) > max_bytes:
            return self._bad("oversize")
        try:
            d = decode(frame, max_bytes)
        except ValueError:
            return self._bad("undecodable")
        try:
            return self.add(d)
        except TagCapError:
            return self._bad("tag_cap")
        except (MessageError, TypeError, ValueError):
            return self._bad("invalid")

    def _bad(self, reason):
        self.bad_frames += 1
        self.bad_reasons[reason] += 1
        return None

    def add(self, d):
        """Add one decoded message; MessageError (nothing changed) unless it follows the
        schema of its kind. A channel_iq message (the detector's channel samples) goes to
        ``clip_history`` (ValueError naming the key if malformed) as kind "channel_iq"."""
        if is_channel_iq(d):
            self.clip_history.add(d)
            self.n_channel_iq += 1
            return "channel_iq"
        kind = classify(d)
        validator = VALIDATORS.get(kind)
        if validator is not None:
            validator(d)
        if kind in ("pulse", "estimate", "tag_state") and d["tag"] < 0:
            raise MessageError(f"{kind}: key 'tag' must be >= 0, got {d['tag']!r}")
        if kind in ("pulse", "estimate", "tag_state") and int(d["tag"]) not in self.tags \
                and len(self.tags) >= self.max_tags:
            raise TagCapError(f"tag {d['tag']}: already {len(self.tags)} tags shown (max {self.max_tags})")
        self.counts[kind] += 1
        t = d.get("time")
        if isinstance(t, (int, float)) and math.isfinite(t):
            self.t_first = t if self.t_first is None else min(self.t_first, t)
            self.t_last = t if self.t_last is None else max(self.t_last, t)
        if kind == "pulse":
            row = self._tag(d["tag"])
            row["pulses"] += 1
            row["last_pulse"] = d
            if d.get("pose_valid"):
                row["with_pose"] += 1
                self.pulses.append((d["tag"], d["x"], d["y"]))
        elif kind == "estimate":
            self._tag(d["tag"])["estimate"] = d
        elif kind == "tag_state":
            self._tag(d["tag"])["tag_state"] = d      # carrier, period, rate (docs/detector.md)
        elif kind == "setpoint":
            self.setpoint = d
        elif kind == "pose":
            self.pose = d
            self.path.append((d["x"], d["y"]))
        return kind

    def records(self):
        """The tag table's records (mission.result.tag_result), by tag."""
        out = []
        for k in sorted(self.tags):
            r = self.tags[k]
            freq = self.tag_freqs[k] if k < len(self.tag_freqs) else \
                (r["last_pulse"] or {}).get("freq_hz")       # nominal, else as last measured
            kw = dict(name=self.tag_names[k] if k < len(self.tag_names) else None, freq_hz=freq,
                      origin=self.origin, start_epoch=self.start_epoch,
                      last_pulse=r["last_pulse"], pulses_used=r["with_pose"],
                      shown_time_s=self.t_last)   # ellipses grown to the feed's latest time
            try:
                out.append(tag_result(k, estimate=r["estimate"], **kw))
            except ValueError:          # an estimate the table cannot place: shown without it
                out.append(tag_result(k, **kw))
        return out

    def status_lines(self):
        """Message counts, the vehicle pose and the last setpoint (text lines)."""
        lines = [f"messages: " + ", ".join(f"{k} {v}" for k, v in self.counts.items() if v)
                 + (f", bad frames {self.bad_frames} ("
                    + ", ".join(f"{k} {v}" for k, v in self.bad_reasons.items() if v) + ")"
                    if self.bad_frames else "")]
        if self.pose is not None:
            p = self.pose
            lines.append(f"vehicle t={p['time']:.1f} s  x={p['x']:.1f} y={p['y']:.1f} "
                         f"z={p['z']:.1f} m  heading={math.degrees(p['yaw']) % 360:.0f} deg")
        if self.setpoint is not None:
            s = self.setpoint
            lines.append(f"setpoint {s['mode']} target={s['target_tag']} v=({s['vx']:.1f}, "
                         f"{s['vy']:.1f}, {s['vz']:.1f}) m/s yaw_rate="
                         f"{math.degrees(s['yaw_rate']):.0f} deg/s")
        return lines

    def table(self):
        """The status lines and the tag table (mission.result.format_tag_table)."""
        lines = self.status_lines()
        if self.tags:
            lines.append(format_tag_table(self.records()))
        return "\n".join(lines)

    def to_dict(self):
        return {"counts": dict(self.counts), "channel_iq": self.n_channel_iq,
                "bad_frames": self.bad_frames,
                "bad_frame_reasons": dict(self.bad_reasons), "links_dropped": self.links_dropped,
                "time_span": [self.t_first, self.t_last], "pose": self.pose,
                "setpoint": self.setpoint,
                "tags": {str(k): {"pulses": r["pulses"], "pulses_with_pose": r["with_pose"],
                                  "estimate": r["estimate"]} for k, r in sorted(self.tags.items())}}


class TagCapError(MessageError):
    """A message for one tag too many."""


def _refuse_constant(name):
    raise FrameError(f"JSON constant {name} is not a finite number")


def decode(frame, max_bytes=MAX_FRAME_BYTES):
    """One ZMQ frame -> dict: a JSON object (first byte '{'; a serialized PMT dict starts
    with 0x09) or a serialized PMT dict (pmtwire, bounded). ValueError (FrameError) if it is
    neither, or too long."""
    if len(frame) > max_bytes:
        raise FrameError(f"frame of {len(frame)} bytes exceeds the {max_bytes}-byte limit")
    if bytes(frame[:1]) == b"{":
        try:
            d = json.loads(bytes(frame).decode("utf-8"), parse_constant=_refuse_constant)
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise FrameError(f"not a JSON object ({exc.__class__.__name__})") from None
        if not isinstance(d, dict):
            raise FrameError(f"the JSON frame is a {type(d).__name__}, not an object")
        return d
    return decode_dict(frame, max_bytes)
