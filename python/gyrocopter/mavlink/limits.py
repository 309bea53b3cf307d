"""Limits at the MAVLink boundary: what the airframe can do, checked once more
before a setpoint leaves the companion computer (docs/field.md, "Flight safety").

The planner has its own speed, acceleration and geofence limits, but they
are settings: a planner configured with an acceleration above the
airframe's overshoots its own fence. The commander therefore clamps every
setpoint to the airframe's limits and keeps the vehicle inside the geofence
with the braking distance v^2 / (2 a) of the airframe's deceleration, so no
planner setting can take the vehicle out.

Default ``Airframe``: a typical 5 kg multirotor flown by ArduCopter at its
default navigation limits (WPNAV_SPEED 10 m/s, LOIT_SPEED 12.5 m/s,
WPNAV_SPEED_UP 2.5 m/s, WPNAV_ACCEL 2.5 m/s^2): 12 m/s horizontal,
2.5 m/s vertical, 90 deg/s yaw rate (the gyration needs 40-75 deg/s), and
2.5 m/s^2 of braking. Set them to your airframe's tested values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..core.validate import check_area, non_negative, positive

VELOCITY_KEYS = ("vx", "vy", "vz", "yaw_rate")


@dataclass(frozen=True)
class Airframe:
    """Airframe limits (m/s, m/s, deg/s, m/s^2); see the module docstring for the defaults."""
    max_speed_h: float = 12.0
    max_speed_v: float = 2.5
    max_yaw_rate_deg: float = 90.0
    max_decel: float = 2.5

    def __post_init__(self):
        for name in ("max_speed_h", "max_speed_v", "max_yaw_rate_deg", "max_decel"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))

    @property
    def max_yaw_rate(self):
        return math.radians(self.max_yaw_rate_deg)


def is_finite_setpoint(setpoint):
    """Every velocity / yaw-rate value of a setpoint dict is a finite number."""
    try:
        return all(math.isfinite(float(setpoint[k])) for k in VELOCITY_KEYS)
    except (KeyError, TypeError, ValueError, OverflowError):
        return False


def clamp_setpoint(setpoint, airframe):
    """(setpoint within the airframe's speed and yaw-rate limits, whether anything changed).

    The horizontal speed keeps its direction; vertical speed and yaw rate
    are clipped. The input must be finite (``is_finite_setpoint``).
    """
    vx, vy, vz, yr = (float(setpoint[k]) for k in VELOCITY_KEYS)
    out = dict(setpoint)
    h = math.hypot(vx, vy)
    changed = False
    if h > airframe.max_speed_h:
        scale = airframe.max_speed_h / h
        vx, vy = vx * scale, vy * scale
        changed = True
    if abs(vz) > airframe.max_speed_v:
        vz = math.copysign(airframe.max_speed_v, vz)
        changed = True
    if abs(yr) > airframe.max_yaw_rate:
        yr = math.copysign(airframe.max_yaw_rate, yr)
        changed = True
    out.update(vx=vx, vy=vy, vz=vz, yaw_rate=yr)
    return out, changed


def speed_toward_boundary(distance_m, decel, reaction_s):
    """Largest speed (m/s) toward a boundary ``distance_m`` away that can still stop
    before it: v t_r + v^2 / (2 a) <= d  ->  v = -a t_r + sqrt((a t_r)^2 + 2 a d)."""
    if distance_m <= 0.0:
        return 0.0
    at = decel * reaction_s
    return -at + math.sqrt(at * at + 2.0 * decel * distance_m)


class Geofence:
    """Rectangle (xmin, xmax, ymin, ymax) in ENU metres, kept with braking distance.

    ``limit(vx, vy, x, y, reaction_s)`` returns the commanded horizontal
    velocity with each component toward a boundary reduced so that the
    vehicle, reacting after ``reaction_s`` and braking at ``decel`` per axis
    (``max_decel / sqrt(2)``: a diagonal approach brakes both axes at once
    within the airframe's total deceleration), stops ``stop_margin_m``
    before the boundary. Components pointing inside are never reduced, so a
    vehicle outside can always be brought back.
    """

    def __init__(self, fence, max_decel, stop_margin_m=1.0):
        self.fence = check_area(fence, "geofence")
        self.decel = positive("max_decel", max_decel) / math.sqrt(2.0)
        self.stop_margin_m = non_negative("stop_margin_m", stop_margin_m)

    @classmethod
    def from_area(cls, area, margin_m, max_decel, stop_margin_m=1.0):
        xmin, xmax, ymin, ymax = check_area(area)
        m = non_negative("geofence_margin", margin_m)
        return cls((xmin - m, xmax + m, ymin - m, ymax + m), max_decel, stop_margin_m)

    def contains(self, x, y):
        xmin, xmax, ymin, ymax = self.fence
        return xmin <= x <= xmax and ymin <= y <= ymax

    def limit(self, vx, vy, x, y, reaction_s):
        xmin, xmax, ymin, ymax = self.fence
        s = self.stop_margin_m
        out = []
        for v, p, lo, hi in ((vx, x, xmin, xmax), (vy, y, ymin, ymax)):
            if v > 0.0:
                v = min(v, speed_toward_boundary(hi - s - p, self.decel, reaction_s))
            elif v < 0.0:
                v = max(v, -speed_toward_boundary(p - (lo + s), self.decel, reaction_s))
            out.append(v)
        return out[0], out[1], (out[0], out[1]) != (vx, vy)


def planner_warnings(airframe, speed=None, max_accel=None, max_climb=None, yaw_rate_deg=None,
                     vehicle_accel=None):
    """Sentences naming each planner setting above what the airframe (or the simulated
    vehicle's ``vehicle_accel``) can do. The commander's limits hold anyway."""
    out = []
    if speed is not None and speed > airframe.max_speed_h:
        out.append(f"planner speed {speed:g} m/s > airframe max_speed_h {airframe.max_speed_h:g} m/s")
    if max_climb is not None and max_climb > airframe.max_speed_v:
        out.append(f"planner max_climb {max_climb:g} m/s > airframe max_speed_v "
                   f"{airframe.max_speed_v:g} m/s")
    if yaw_rate_deg is not None and abs(yaw_rate_deg) > airframe.max_yaw_rate_deg:
        out.append(f"planner yaw rate {yaw_rate_deg:g} deg/s > airframe max_yaw_rate_deg "
                   f"{airframe.max_yaw_rate_deg:g} deg/s")
    accel = vehicle_accel if vehicle_accel is not None else airframe.max_decel
    if max_accel is not None and max_accel > accel:
        out.append(f"planner max_accel {max_accel:g} m/s^2 > the airframe's {accel:g} m/s^2: its "
                   f"own geofence look-ahead is too short (the commander's fence still holds)")
    return out


# -- ArduPilot MAV_CMD_DO_GUIDED_LIMITS: the autopilot's second fence (docs/field.md,
# "Autopilot backstops"). Its params: 1 the longest time under external control (s),
# 2 / 3 the lowest / highest altitude (m), 4 the largest horizontal distance (m) from
# where external control began; 0 = no limit for each.
GUIDED_LIMITS_EXTRA_M = 20.0     # beyond the commander's own fence, as the polygon fence
GUIDED_LIMIT_KEYS = ("timeout_s", "alt_min_m", "alt_max_m", "horiz_max_m")


@dataclass(frozen=True)
class GuidedLimits:
    """The numbers of a DO_GUIDED_LIMITS (s, m, m, m; 0 = no limit).

    ``horiz_max_m`` None: taken from the area at the hand-over, the farthest
    corner of the commander's geofence (area + margin) from the hand-over
    point plus ``GUIDED_LIMITS_EXTRA_M``, so the autopilot's limit lies
    beyond every place the commander may fly and still catches a companion
    that flies off.
    """
    timeout_s: float = 0.0
    alt_min_m: float = 0.0
    alt_max_m: float = 0.0
    horiz_max_m: float = None

    def __post_init__(self):
        for name in ("timeout_s", "alt_min_m", "alt_max_m"):
            object.__setattr__(self, name, non_negative(f"guided_limits.{name}",
                                                        getattr(self, name)))
        if self.horiz_max_m is not None:
            object.__setattr__(self, "horiz_max_m",
                               non_negative("guided_limits.horiz_max_m", self.horiz_max_m))
        if self.alt_max_m and self.alt_min_m >= self.alt_max_m:
            raise ValueError(f"guided_limits: alt_min_m {self.alt_min_m:g} m must be below "
                             f"alt_max_m {self.alt_max_m:g} m")

    @classmethod
    def from_value(cls, value):
        """None / "" / {} (not sent), a GuidedLimits, a dict of GUIDED_LIMIT_KEYS, or a
        sequence (timeout_s, alt_min_m, alt_max_m[, horiz_max_m]); horiz_max_m None,
        "auto" or a negative number: from the area at the hand-over."""
        if value is None or isinstance(value, cls):
            return value
        if isinstance(value, str):
            if not value.strip():
                return None
            value = [v.strip() for v in value.split(",")]
        if isinstance(value, dict):
            if not value:
                return None
            unknown = set(value) - set(GUIDED_LIMIT_KEYS)
            if unknown:
                raise ValueError(f"guided_limits: unknown key {sorted(unknown)[0]!r}; "
                                 f"give {', '.join(GUIDED_LIMIT_KEYS)}")
            value = [value.get(k) for k in GUIDED_LIMIT_KEYS]
        try:
            items = list(value)
        except TypeError:
            raise ValueError(f"guided_limits: expected (timeout_s, alt_min_m, alt_max_m, "
                             f"horiz_max_m), got {value!r}") from None
        if not 3 <= len(items) <= 4:
            raise ValueError(f"guided_limits: expected 3 or 4 numbers, got {len(items)}")
        items += [None] * (4 - len(items))
        horiz = items[3]
        if isinstance(horiz, str) and horiz.lower() in ("", "auto"):
            horiz = None
        numbers = []
        for name, v in zip(GUIDED_LIMIT_KEYS, items[:3] + [horiz]):
            if v is None and name == "horiz_max_m":
                numbers.append(None)
                continue
            try:
                f = float(v if v is not None else 0.0)
            except (TypeError, ValueError):
                raise ValueError(f"guided_limits.{name}: not a number: {v!r}") from None
            if not math.isfinite(f):
                raise ValueError(f"guided_limits.{name}: must be finite, got {v!r}")
            numbers.append(None if name == "horiz_max_m" and f < 0 else f)
        return cls(*numbers)

    def horizontal_limit(self, fence, x, y):
        """param4 (m) for a hand-over at ENU (x, y) inside ``fence`` (xmin, xmax, ymin,
        ymax: the commander's area + margin)."""
        if self.horiz_max_m is not None:
            return self.horiz_max_m
        xmin, xmax, ymin, ymax = fence
        far = max(math.hypot(cx - x, cy - y) for cx in (xmin, xmax) for cy in (ymin, ymax))
        return far + GUIDED_LIMITS_EXTRA_M

    def params(self, fence, x, y):
        """(param1, param2, param3, param4) of the COMMAND_LONG."""
        return (self.timeout_s, self.alt_min_m, self.alt_max_m,
                self.horizontal_limit(fence, x, y))
