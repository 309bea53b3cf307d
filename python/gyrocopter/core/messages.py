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
POSE_OPTIONAL = {"vx": "float", "vy": "float", "vz": "float", "yaw_rate": "float"}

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


# what a stream of mixed messages (a ZMQ feed, a JSON-lines file) can hold
MESSAGE_KINDS = ("pulse", "estimate", "setpoint", "pose", "window", "channel_state", "unknown")


def classify(msg):
    """Kind of a message (one of MESSAGE_KINDS) from the keys only its schema
    has, checked from the most specific: a setpoint's mode, yaw_rate and
    target_tag; an estimate's cov, det_cov and localized; a window's
    diff_db; a channel state's false_alarm_budget_used, masked and tag; a
    pulse's rssi_db, pose_valid and tag; a pose's time, x, y, yaw.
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


def validate_pose(msg):
    return validate(msg, POSE, "pose", POSE_OPTIONAL)


def validate_pulse(msg):
    validate(msg, PULSE, "pulse")
    if msg["pose_valid"]:
        validate(msg, PULSE_POSE, "pulse")
    return msg


def validate_window(msg):
    validate(msg, WINDOW, "window")
    m = msg["m"]
    if m < 2:
        raise MessageError(f"window: key 'm' must be >= 2, got {m}")
    for key in ("rssi_db", "time_s", "x", "y", "z", "yaw"):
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
