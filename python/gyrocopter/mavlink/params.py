"""The autopilot parameters a gyrating search depends on, and what they must be.

docs/field.md ("Yaw-rate limits", "Autopilot backstops") says which
ArduCopter and PX4 parameters matter and the values they need; this module
is that table in code, used by two sides:

* ``requirements(autopilot, ...)``: the rules the pre-flight check
  (``gyrocopter fly SITE --check``, docs/site.md) applies to the values it
  reads back with PARAM_REQUEST_READ; some depend on the site (the
  commanded yaw rate, the flight altitude, how far the area reaches from
  home);
* ``DEFAULTS``: the values the simulated vehicle (``gyrocopter vehicle``)
  starts with, chosen to pass the rules of the bundled example site, and
  overridable (``--param NAME=VALUE``) so each rule can be made to fail on
  purpose.

Pure Python (no pymavlink): the values are plain floats, as PARAM_VALUE
carries them.
"""
from __future__ import annotations

import math

PASS, WARN, FAIL = "pass", "warn", "fail"

# MAV_PARAM_TYPE: how PARAM_VALUE says a value is stored (it always carries a float)
PARAM_TYPE_INT32 = 6
PARAM_TYPE_REAL32 = 9

# name -> (value, MAV_PARAM_TYPE); what docs/field.md recommends for a 1 km area
DEFAULTS = {
    "ardupilot": {
        "SYSID_THISMAV": (1, PARAM_TYPE_INT32),
        "SYSID_MYGCS": (255, PARAM_TYPE_INT32),
        "GUID_TIMEOUT": (3.0, PARAM_TYPE_REAL32),
        "ATC_SLEW_YAW": (9000.0, PARAM_TYPE_REAL32),
        "ATC_RATE_Y_MAX": (0.0, PARAM_TYPE_REAL32),
        "ATC_ACCEL_Y_MAX": (27000.0, PARAM_TYPE_REAL32),
        "FENCE_ENABLE": (1, PARAM_TYPE_INT32),
        "FENCE_TYPE": (7, PARAM_TYPE_INT32),
        "FENCE_ACTION": (1, PARAM_TYPE_INT32),
        "FENCE_ALT_MAX": (60.0, PARAM_TYPE_REAL32),
        "FENCE_RADIUS": (1600.0, PARAM_TYPE_REAL32),
        "FENCE_MARGIN": (5.0, PARAM_TYPE_REAL32),
        "BATT_LOW_VOLT": (21.0, PARAM_TYPE_REAL32),
        "BATT_FS_LOW_ACT": (2, PARAM_TYPE_INT32),
        "WPNAV_SPEED": (1000.0, PARAM_TYPE_REAL32),
    },
    "px4": {
        "MAV_SYS_ID": (1, PARAM_TYPE_INT32),
        "COM_OF_LOSS_T": (1.0, PARAM_TYPE_REAL32),
        "COM_OBL_RC_ACT": (0, PARAM_TYPE_INT32),
        "COM_RC_OVERRIDE": (3, PARAM_TYPE_INT32),
        "MC_YAWRATE_MAX": (90.0, PARAM_TYPE_REAL32),
        "GF_ACTION": (3, PARAM_TYPE_INT32),
        "GF_MAX_HOR_DIST": (1600.0, PARAM_TYPE_REAL32),
        "GF_MAX_VER_DIST": (60.0, PARAM_TYPE_REAL32),
        "BAT_LOW_THR": (0.25, PARAM_TYPE_REAL32),
    },
}

PARAM_ID_LENGTH = 16        # PARAM_VALUE.param_id is char[16]


class Requirement:
    """One rule: ``check(value)`` -> (status, text); ``value`` None = not answered."""

    def __init__(self, name, rule, why):
        self.name = name
        self._rule = rule
        self.why = why

    def check(self, value):
        if value is None:
            return FAIL, f"{self.name}: not answered (PARAM_REQUEST_READ)"
        if not math.isfinite(value):
            return FAIL, f"{self.name} = {value}: not a number"
        status, expected = self._rule(float(value))
        shown = f"{value:g}"
        if status == PASS:
            return PASS, f"{self.name} = {shown} ({self.why})"
        return status, f"{self.name} = {shown}, expected {expected} ({self.why})"


def _between(lo, hi):
    return lambda v: (PASS if lo <= v <= hi else FAIL, f"{lo:g}..{hi:g}")


def _at_least(fail_below, warn_below=None):
    def rule(v):
        if v < fail_below:
            return FAIL, f">= {warn_below if warn_below is not None else fail_below:g}"
        if warn_below is not None and v < warn_below:
            return WARN, f">= {warn_below:g}"
        return PASS, ""
    return rule


def _one_of(values):
    return lambda v: (PASS if v in values else FAIL,
                      "one of " + ", ".join(f"{x:g}" for x in sorted(values)))


def _has_bits(bits, names):
    return lambda v: (PASS if v == int(v) and int(v) & bits == bits else FAIL,
                      f"bits {bits} ({names}) set")


def _zero_or_at_least(limit):
    return lambda v: (PASS if v == 0 or v >= limit else FAIL, f"0 (no limit) or >= {limit:g}")


def requirements(autopilot, yaw_rate_deg=40.0, altitude_m=30.0, reach_m=0.0):
    """The rules of docs/field.md for ``autopilot`` ("ardupilot" | "px4").

    yaw_rate_deg : the planner's commanded yaw rate (deg/s)
    altitude_m : the flight altitude above home (m)
    reach_m : the largest horizontal distance (m) from home to the search
        area's boundary (the circle fence must contain the whole area)
    """
    if autopilot == "ardupilot":
        return [
            Requirement("GUID_TIMEOUT", _between(1.0, 3.0),
                        "stops the vehicle 1-3 s after setpoints stop"),
            Requirement("ATC_SLEW_YAW", _at_least(100.0 * yaw_rate_deg, 120.0 * yaw_rate_deg),
                        f"yaw slew above the commanded {yaw_rate_deg:g} deg/s, cdeg/s"),
            Requirement("ATC_RATE_Y_MAX", _zero_or_at_least(yaw_rate_deg),
                        "yaw-rate cap, deg/s"),
            Requirement("FENCE_ENABLE", _one_of({1.0}), "the autopilot's fence is on"),
            Requirement("FENCE_TYPE", _has_bits(1 | 2, "max altitude, circle"),
                        "altitude and circle fences"),
            Requirement("FENCE_ACTION", _one_of({1.0, 2.0, 3.0, 4.0, 5.0}),
                        "a breach acts (0 only reports)"),
            Requirement("FENCE_ALT_MAX", _at_least(altitude_m, altitude_m + 10.0),
                        f"above the flight altitude {altitude_m:g} m with margin"),
            Requirement("FENCE_RADIUS", _at_least(reach_m, reach_m + 50.0),
                        f"the circle fence holds the whole area ({reach_m:.0f} m from home)"),
        ]
    if autopilot == "px4":
        return [
            Requirement("COM_OF_LOSS_T", _between(0.5, 3.0),
                        "OFFBOARD loss noticed within 0.5-3 s"),
            Requirement("COM_OBL_RC_ACT", _one_of({0.0, 1.0, 3.0, 4.0, 5.0}),
                        "OFFBOARD loss with RC: Position, Altitude, Return, Land or Hold"),
            Requirement("COM_RC_OVERRIDE", _has_bits(2, "sticks override OFFBOARD"),
                        "the pilot's sticks take over"),
            Requirement("MC_YAWRATE_MAX", _at_least(yaw_rate_deg, 1.2 * yaw_rate_deg),
                        f"yaw-rate cap above the commanded {yaw_rate_deg:g} deg/s"),
            Requirement("GF_ACTION", _one_of({2.0, 3.0, 5.0}),
                        "a breach holds, returns or lands"),
            Requirement("GF_MAX_HOR_DIST", _at_least(reach_m, reach_m + 50.0),
                        f"the horizontal fence holds the whole area ({reach_m:.0f} m from home)"),
            Requirement("GF_MAX_VER_DIST", _at_least(altitude_m, altitude_m + 10.0),
                        f"above the flight altitude {altitude_m:g} m with margin"),
        ]
    raise ValueError(f"autopilot must be 'ardupilot' or 'px4', got {autopilot!r}")


def param_name(raw):
    """PARAM_VALUE / PARAM_SET ``param_id`` (char[16], NUL-padded, bytes or str) -> the name."""
    text = raw.decode("ascii", "replace") if isinstance(raw, (bytes, bytearray)) else str(raw)
    return text.split("\x00", 1)[0].strip()


def parse_assignment(text):
    """'NAME=VALUE' (the vehicle's --param) -> (NAME, float); one-line errors."""
    name, sep, value = str(text).partition("=")
    name = name.strip().upper()
    if not sep or not name or len(name) > PARAM_ID_LENGTH or not name.replace("_", "").isalnum():
        raise ValueError(f"--param {text!r}: expected NAME=VALUE with a parameter name of "
                         f"at most {PARAM_ID_LENGTH} letters, digits or '_'")
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"--param {text!r}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise ValueError(f"--param {text!r}: the value must be finite")
    return name, number
