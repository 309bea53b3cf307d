"""Tag reports for the ground station: the tracker's results as MAVLink text and values.

What the operator on QGroundControl or Mission Planner sees of the search
(docs/field.md, "Ground-station messages"), made here from the detector's
pulses and the tracker's estimates and sent by ``mavlink_commander``'s
``gcs`` port (the commander owns the link to the autopilot, rate-limits and
sends; the telemetry radio carries them to the ground station):

* STATUSTEXT (at most 50 characters) when a tag is first heard,
  ``"tag3 heard 150.0215MHz -71dB"``, and when it is localized,
  ``"tag3 loc -34.43780 148.72250 +-34m"``: latitude and longitude (5
  decimals, about 1 m) about the ENU ``origin`` (ENU metres, ``"tag3 loc
  E123 N-45 +-34m"``, without one) and the radius of the circle around the
  95 % confidence ellipse (its semi-major axis, core.confidence: the tag is
  inside with at least 95 % probability). A localized tag is reported again
  when its estimate has moved by more than half that radius (at least 5 m)
  or the radius shrank by 30 %, at most every ``update_interval_s``.
* NAMED_VALUE_FLOAT per tag for the ground station's plots (names of at
  most 10 characters): ``t3_rssi`` (dB, the last pulse) and ``t3_r95`` (m,
  the 95 % radius), each at most every ``value_interval_s``.

Times are the messages' own (receiver clock), so a replay reports as the
flight did. Messages that do not follow their schema (core.messages), a
tag index out of range, a covariance that is not finite and positive
semi-definite, a position beyond 1000 km or an RSSI outside -250..+50 dB are
dropped, counted by reason (``dropped``) and logged (the first, then every
100th); nothing raises.
"""
from __future__ import annotations

import collections
import math

from ..core.confidence import ellipse_axes
from ..core.frames import enu_to_geodetic
from ..core.messages import MessageError, validate_estimate, validate_pulse

STATUSTEXT_LEN = 50                  # MAVLink STATUSTEXT text field
NAMED_VALUE_LEN = 10                 # MAVLink NAMED_VALUE_FLOAT name field
MAX_TAG_INDEX = 9999                 # "t9999_rssi" is 10 characters
MAX_POSITION_M = 1e6
RSSI_RANGE_DB = (-250.0, 50.0)
MAX_RADIUS_M = 9_999_999
SEVERITY_INFO, SEVERITY_NOTICE = 6, 5
UPDATE_MIN_MOVE_M = 5.0
UPDATE_SHRINK = 0.7


def radius_95(cov):
    """Radius (m) of the circle around the 95 % ellipse of a 2x2 ENU covariance."""
    major, _, _ = ellipse_axes(cov)
    return float(major)


def _ascii_name(name):
    text = "".join(c if 32 < ord(c) < 127 else "_" for c in str(name))
    return text or "tag"


def _fit(name, rest):
    """``name + rest`` within STATUSTEXT_LEN characters, the name cut first."""
    room = STATUSTEXT_LEN - len(rest)
    return (name[:max(room, 1)] + rest)[:STATUSTEXT_LEN]


class TagReporter:
    """Pulses and estimates -> ground-station messages (see the module docstring).

    ``on_pulse(pulse)`` and ``on_estimate(estimate)`` return the list of
    messages to send: ``{"text", "severity"}`` (STATUSTEXT) or ``{"name",
    "value"}`` (NAMED_VALUE_FLOAT), the forms ``mavlink_commander``'s ``gcs``
    port takes.

    Parameters
    ----------
    origin : (lat_deg, lon_deg[, alt_m]) of the ENU frame, or None (ENU metres)
    tag_names : a name per tag index ("" or missing: ``tag<i>``)
    n_tags : tags expected (indices 0..n_tags-1); None or 0: up to 9999
    value_interval_s : seconds between two values of the same name
    update_interval_s : seconds between two location reports of one tag
    log : callable(level, text)
    """

    def __init__(self, origin=None, tag_names=(), n_tags=None, value_interval_s=5.0,
                 update_interval_s=60.0, log=None):
        self.origin = self._check_origin(origin)
        self.tag_names = [str(n) for n in (tag_names or ())]
        if n_tags is not None and (isinstance(n_tags, bool) or not isinstance(n_tags, int)
                                   or n_tags < 0):
            raise ValueError(f"n_tags must be an integer >= 0 (0 = not known), got {n_tags!r}")
        self.n_tags = int(n_tags) if n_tags else None
        for label, value in (("value_interval_s", value_interval_s),
                             ("update_interval_s", update_interval_s)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{label} must be a number >= 0 s, got {value!r}")
        self.value_interval_s = float(value_interval_s)
        self.update_interval_s = float(update_interval_s)
        self._log = log or (lambda level, text: None)
        self._tags = {}
        self.dropped = collections.Counter()
        self.stats = {"pulses": 0, "estimates": 0, "dropped": 0, "texts": 0, "values": 0}

    @staticmethod
    def _check_origin(origin):
        if origin is None or (hasattr(origin, "__len__") and len(origin) == 0):
            return None
        o = tuple(origin)
        if len(o) not in (2, 3):
            raise ValueError(f"origin must be (lat_deg, lon_deg[, alt_m]), got {origin!r}")
        values = []
        for label, v in zip(("origin lat_deg", "origin lon_deg", "origin alt_m"), o):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{label} must be a finite number, got {v!r}")
            values.append(float(v))
        if not (abs(values[0]) <= 90.0 and abs(values[1]) <= 180.0):
            raise ValueError(f"origin must be within +-90 deg latitude, +-180 deg longitude, "
                             f"got {origin!r}")
        return tuple(values) + ((0.0,) if len(values) == 2 else ())

    # -- helpers -------------------------------------------------------------------
    def name(self, tag):
        if 0 <= tag < len(self.tag_names) and self.tag_names[tag]:
            return _ascii_name(self.tag_names[tag])
        return f"tag{tag}"

    def _state(self, tag):
        return self._tags.setdefault(tag, {"heard": False, "loc": None, "values": {}})

    def drop(self, reason, text):
        """Count and log a message that cannot be reported (returns [])."""
        self.dropped[reason] += 1
        self.stats["dropped"] += 1
        n = self.stats["dropped"]
        if n <= 3 or n % 100 == 0:
            try:
                self._log("warn", f"gcs reports: dropping {text} ({n} dropped so far)")
            except Exception:  # noqa: BLE001
                pass
        return []

    def _tag_ok(self, tag):
        limit = self.n_tags if self.n_tags is not None else MAX_TAG_INDEX + 1
        return 0 <= tag < limit

    def _value(self, state, name, value, t):
        last = state["values"].get(name)
        if last is not None and t - last < self.value_interval_s:
            return []
        state["values"][name] = t
        self.stats["values"] += 1
        return [{"name": name[:NAMED_VALUE_LEN], "value": float(value)}]

    def _text(self, text, severity):
        self.stats["texts"] += 1
        return [{"text": text[:STATUSTEXT_LEN], "severity": severity}]

    def location_text(self, tag, x, y, r95):
        r = min(int(round(r95)), MAX_RADIUS_M)
        if self.origin is None:
            rest = f" loc E{x:.0f} N{y:.0f} +-{r}m"
        else:
            lat, lon, _ = enu_to_geodetic(x, y, 0.0, *self.origin)
            rest = f" loc {float(lat):.5f} {float(lon):.5f} +-{r}m"
        return _fit(self.name(tag), rest)

    # -- inputs ----------------------------------------------------------------------
    def on_pulse(self, pulse):
        """A detector pulse (docs/architecture.md schema) -> messages."""
        try:
            validate_pulse(pulse)
        except MessageError as exc:
            return self.drop("malformed", f"a malformed pulse: {exc}")
        tag, rssi, t = int(pulse["tag"]), float(pulse["rssi_db"]), float(pulse["time"])
        if not self._tag_ok(tag):
            return self.drop("tag", f"a pulse of tag {tag} (out of range)")
        if not RSSI_RANGE_DB[0] <= rssi <= RSSI_RANGE_DB[1]:
            return self.drop("rssi", f"a pulse with RSSI {rssi:g} dB")
        self.stats["pulses"] += 1
        state = self._state(tag)
        out = []
        if not state["heard"]:
            state["heard"] = True
            freq = float(pulse["freq_hz"]) / 1e6
            out += self._text(_fit(self.name(tag), f" heard {freq:.4f}MHz {rssi:.0f}dB"),
                              SEVERITY_INFO)
        out += self._value(state, f"t{tag}_rssi", rssi, t)
        return out

    def on_estimate(self, estimate):
        """A tracker estimate (docs/architecture.md schema) -> messages."""
        try:
            validate_estimate(estimate)
        except MessageError as exc:
            return self.drop("malformed", f"a malformed estimate: {exc}")
        tag, t = int(estimate["tag"]), float(estimate["time"])
        x, y = float(estimate["x"]), float(estimate["y"])
        if not self._tag_ok(tag):
            return self.drop("tag", f"an estimate of tag {tag} (out of range)")
        if max(abs(x), abs(y)) > MAX_POSITION_M:
            return self.drop("position", f"an estimate at x={x:g}, y={y:g} m")
        xx, xy, yx, yy = (float(v) for v in estimate["cov"])
        scale = max(1.0, abs(xx) + abs(yy))
        if (xx < 0 or yy < 0 or abs(xy - yx) > 1e-6 * scale
                or xx * yy - xy * yx < -1e-9 * scale * scale or estimate["det_cov"] < 0):
            return self.drop("covariance", f"an estimate whose covariance {[xx, xy, yx, yy]} "
                                            f"is not positive semi-definite")
        try:
            r95 = radius_95([xx, xy, yx, yy])
        except (ValueError, ArithmeticError) as exc:
            return self.drop("covariance", f"an estimate whose covariance fails ({exc})")
        if not math.isfinite(r95):
            return self.drop("covariance", "an estimate with a non-finite radius")
        self.stats["estimates"] += 1
        state = self._state(tag)
        out = []
        if not state["heard"]:
            state["heard"] = True
            out += self._text(_fit(self.name(tag), " heard"), SEVERITY_INFO)
        if estimate["localized"]:
            loc = state["loc"]
            if loc is None:
                state["loc"] = (x, y, r95, t)
                out += self._text(self.location_text(tag, x, y, r95), SEVERITY_NOTICE)
            elif t - loc[3] >= self.update_interval_s and (
                    math.hypot(x - loc[0], y - loc[1]) > max(UPDATE_MIN_MOVE_M, 0.5 * loc[2])
                    or r95 < UPDATE_SHRINK * loc[2]):
                state["loc"] = (x, y, r95, t)
                out += self._text(self.location_text(tag, x, y, r95), SEVERITY_NOTICE)
        out += self._value(state, f"t{tag}_r95", min(r95, float(MAX_RADIUS_M)), t)
        return out
