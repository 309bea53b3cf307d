"""Message schemas (docs/architecture.md, "Messages").

Messages travel as PMT dicts whose keys are symbols (see ``pmtdict``); in the
algorithms they are plain Python dicts with these keys. ``validate`` checks a
dict against a schema and raises ``MessageError`` naming the bad key, so that
blocks can drop malformed messages with a warning and keep running;
``classify`` tells the kinds apart in a mixed stream (the monitors).
"""
from __future__ import annotations

import math
import numbers

import numpy as np


class MessageError(ValueError):
    """A message that does not follow its schema."""


# key -> kind: 'float', 'int', 'bool', 'vec' (f64vector), 'str'
POSE = {"time": "float", "x": "float", "y": "float", "z": "float", "yaw": "float"}
# the airframe's attitude (rad, MAVLink ATTITUDE's roll and pitch; core/frames.py),
# both or neither: on a pulse, the antenna frame's (docs/architecture.md "Attitude")
ATTITUDE = {"roll": "float", "pitch": "float"}
POSE_OPTIONAL = {"vx": "float", "vy": "float", "vz": "float", "yaw_rate": "float", **ATTITUDE}

PULSE = {"tag": "int", "freq_hz": "float", "time": "float", "rssi_db": "float",
         "snr_db": "float", "noise_db": "float", "width_s": "float", "pose_valid": "bool"}
PULSE_POSE = {"x": "float", "y": "float", "z": "float", "yaw": "float"}

WINDOW = {"tag": "int", "time": "float", "m": "int", "rssi_db": "vec", "diff_db": "vec",
          "time_s": "vec", "x": "vec", "y": "vec", "z": "vec", "yaw": "vec"}

ESTIMATE = {"tag": "int", "time": "float", "x": "float", "y": "float", "cov": "vec",
            "det_cov": "float", "localized": "bool", "n_eff": "float", "n_updates": "int"}

SETPOINT = {"time": "float", "vx": "float", "vy": "float", "vz": "float",
            "yaw_rate": "float", "mode": "str", "target_tag": "int"}
SETPOINT_MODES = ("continuous", "discretized", "informative", "hold", "return", "search")

# one tag channel of the pulse detector, once a second (docs/detector.md
# "Channel state"); noise_db only while detecting (the floor is measured)
CHANNEL_STATE = {"tag": "int", "time": "float", "detecting": "bool", "masked": "bool",
                 "masked_cells": "int", "pulses": "int", "pulses_last_s": "int",
                 "rejected_events": "int", "false_alarm_budget_used": "float"}
CHANNEL_STATE_OPTIONAL = {"noise_db": "float"}

# one tag's characterization, per pulse it uses (estimation.tag_state,
# docs/detector.md "Tags characterized in flight")
TAG_STATE = {"tag": "int", "time": "float", "carrier_hz": "float",
             "carrier_offset_hz": "float", "carrier_sd_hz": "float",
             "drift_hz_per_s": "float", "drift_sd_hz_per_s": "float",
             "period_s": "float", "period_sd_s": "float", "jitter_s": "float",
             "rate_period_s": "float", "pulses": "int", "missed_pulses": "int",
             "outliers": "int", "locked": "bool", "off_nominal": "bool", "switched": "bool"}
TAG_STATE_OPTIONAL = {"switch_from_s": "float", "switch_since": "float"}
# bounds of a tag_state's numbers: a carrier within 1 MHz of its nominal, a
# drift under 1 kHz/s, a period of 10 ms to an hour (the scenario's ranges)
TAG_STATE_MAX_OFFSET_HZ = 1e6
TAG_STATE_MAX_DRIFT_HZ_PER_S = 1e3
TAG_STATE_PERIOD_S = (0.01, 3600.0)


# what a stream of mixed messages (a ZMQ feed, a JSON-lines file) can hold
MESSAGE_KINDS = ("pulse", "estimate", "setpoint", "pose", "window", "channel_state", "tag_state",
                 "unknown")


def classify(msg):
    """Kind of a message (one of MESSAGE_KINDS) from the keys only its schema
    has, checked from the most specific: a setpoint's mode, yaw_rate and
    target_tag; an estimate's cov, det_cov and localized; a window's
    diff_db; a channel state's false_alarm_budget_used, masked and tag; a
    tag state's carrier_offset_hz, rate_period_s and tag; a pulse's rssi_db, pose_valid and tag; a pose's time, x, y, yaw.
    The values are not checked (``validate_*`` does that)."""
    keys = set(msg)
    if {"mode", "yaw_rate", "target_tag"} <= keys:
        return "setpoint"
    if {"det_cov", "cov", "localized"} <= keys:
        return "estimate"
    if "diff_db" in keys:
        return "window"
    if {"false_alarm_budget_used", "masked", "tag"} <= keys:
        return "channel_state"
    if {"carrier_offset_hz", "rate_period_s", "tag"} <= keys:
        return "tag_state"
    if {"rssi_db", "pose_valid", "tag"} <= keys:
        return "pulse"
    if {"time", "x", "y", "yaw"} <= keys:
        return "pose"
    return "unknown"


def _check(name, key, value, kind):
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            raise MessageError(f"{name}: key '{key}' must be a finite number, got {value!r}")
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise MessageError(f"{name}: key '{key}' must be an integer, got {value!r}")
    elif kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise MessageError(f"{name}: key '{key}' must be a bool, got {value!r}")
    elif kind == "vec":
        arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
        if arr is None or arr.ndim != 1 or not np.all(np.isfinite(arr)):
            raise MessageError(f"{name}: key '{key}' must be a finite 1-D vector, got {value!r}")
    elif kind == "str":
        if not isinstance(value, str):
            raise MessageError(f"{name}: key '{key}' must be a string, got {value!r}")


def validate(msg, required, name, optional=None):
    """Raise MessageError unless ``msg`` is a dict with every required key of the right kind."""
    if not isinstance(msg, dict):
        raise MessageError(f"{name}: expected a dict, got {type(msg).__name__}")
    for key, kind in required.items():
        if key not in msg:
            raise MessageError(f"{name}: missing key '{key}'")
        _check(name, key, msg[key], kind)
    for key, kind in (optional or {}).items():
        if key in msg:
            _check(name, key, msg[key], kind)
    return msg


def _attitude_pair(msg, name):
    """Roll and pitch come together: one without the other is malformed."""
    present = [k for k in ATTITUDE if k in msg]
    if len(present) == 1:
        missing = "pitch" if present[0] == "roll" else "roll"
        raise MessageError(f"{name}: key '{present[0]}' without '{missing}' (attitude needs both)")
    return msg


def validate_pose(msg):
    return _attitude_pair(validate(msg, POSE, "pose", POSE_OPTIONAL), "pose")


def validate_pulse(msg):
    validate(msg, PULSE, "pulse")
    if msg["pose_valid"]:
        _attitude_pair(validate(msg, PULSE_POSE, "pulse", ATTITUDE), "pulse")
    return msg


def validate_window(msg):
    validate(msg, WINDOW, "window")
    m = msg["m"]
    if m < 2:
        raise MessageError(f"window: key 'm' must be >= 2, got {m}")
    validate(msg, {}, "window", {"roll": "vec", "pitch": "vec"})
    _attitude_pair(msg, "window")
    for key in ("rssi_db", "time_s", "x", "y", "z", "yaw") + tuple(k for k in ATTITUDE if k in msg):
        if len(msg[key]) != m:
            raise MessageError(f"window: key '{key}' has length {len(msg[key])}, expected m={m}")
    if len(msg["diff_db"]) != m - 1:
        raise MessageError(f"window: key 'diff_db' has length {len(msg['diff_db'])}, expected m-1={m - 1}")
    return msg


def validate_estimate(msg):
    validate(msg, ESTIMATE, "estimate")
    if len(msg["cov"]) != 4:
        raise MessageError("estimate: key 'cov' must have 4 elements (xx, xy, yx, yy)")
    return msg


def validate_channel_state(msg):
    validate(msg, CHANNEL_STATE, "channel_state", CHANNEL_STATE_OPTIONAL)
    for key in ("masked_cells", "pulses", "pulses_last_s", "rejected_events"):
        if msg[key] < 0:
            raise MessageError(f"channel_state: key '{key}' must be >= 0, got {msg[key]}")
    if msg["false_alarm_budget_used"] < 0:
        raise MessageError("channel_state: key 'false_alarm_budget_used' must be >= 0, "
                           f"got {msg['false_alarm_budget_used']}")
    if msg["masked"] != (msg["masked_cells"] > 0):
        raise MessageError("channel_state: key 'masked' must be true exactly when masked_cells > 0")
    if msg["detecting"] and "noise_db" not in msg:
        raise MessageError("channel_state: missing key 'noise_db' (detecting)")
    return msg


def validate_setpoint(msg):
    validate(msg, SETPOINT, "setpoint")
    if msg["mode"] not in SETPOINT_MODES:
        raise MessageError(f"setpoint: key 'mode' must be one of {SETPOINT_MODES}, got {msg['mode']!r}")
    return msg


def validate_tag_state(msg):
    validate(msg, TAG_STATE, "tag_state", TAG_STATE_OPTIONAL)
    if msg["tag"] < 0:
        raise MessageError(f"tag_state: key 'tag' must be >= 0, got {msg['tag']}")
    for key in ("pulses", "missed_pulses", "outliers"):
        if msg[key] < 0:
            raise MessageError(f"tag_state: key '{key}' must be >= 0, got {msg[key]}")
    for key in ("carrier_sd_hz", "drift_sd_hz_per_s", "period_sd_s", "jitter_s"):
        if msg[key] < 0:
            raise MessageError(f"tag_state: key '{key}' must be >= 0, got {msg[key]}")
    if abs(msg["carrier_offset_hz"]) > TAG_STATE_MAX_OFFSET_HZ:
        raise MessageError(f"tag_state: key 'carrier_offset_hz' must be within "
                           f"+-{TAG_STATE_MAX_OFFSET_HZ:g} Hz, got {msg['carrier_offset_hz']}")
    if abs(msg["drift_hz_per_s"]) > TAG_STATE_MAX_DRIFT_HZ_PER_S:
        raise MessageError(f"tag_state: key 'drift_hz_per_s' must be within "
                           f"+-{TAG_STATE_MAX_DRIFT_HZ_PER_S:g} Hz/s, got {msg['drift_hz_per_s']}")
    lo, hi = TAG_STATE_PERIOD_S
    for key in ("period_s", "rate_period_s") + (("switch_from_s",) if "switch_from_s" in msg else ()):
        if not lo <= msg[key] <= hi:
            raise MessageError(f"tag_state: key '{key}' must be in [{lo:g}, {hi:g}] s, "
                               f"got {msg[key]}")
    if msg["switched"] and "switch_from_s" not in msg:
        raise MessageError("tag_state: missing key 'switch_from_s' (switched)")
    return msg
