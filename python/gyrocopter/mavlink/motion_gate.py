"""Motion gate: a reported position must agree with where the vehicle could be.

Every position message passes ``PoseAssembler``'s range checks (finite,
within 1000 km, below 500 m/s) and can still be a glitch: a GPS multipath
jump, an EKF that teleports LOCAL_POSITION_NED for a second. A pulse stamped
with such a pose puts a bearing a kilometre away, so the assembler asks this
gate before it uses a position (live and in replay alike, docs/field.md
"Bad telemetry").

For a position at boot time ``t`` after the last accepted one at ``t0``
(``dt = t - t0``):

* the displacement from the last accepted position must match the reported
  velocities, ``|p - (p0 + (v0 + v) / 2 dt)| <= gps_error_m + max_accel dt^2 / 2``
  (the trapezoid of the two velocities is exact for a constant
  acceleration; ``max_accel`` bounds what it can change in between), and
* the ground speed it implies must be one the airframe can fly:
  ``|p - p0| <= gps_error_m + max_ground_speed dt`` (the airframe's horizontal
  limit, mavlink.limits.Airframe, plus a wind margin), and the same
  vertically with its climb limit.

A position that fails is dropped and counted (``n_glitches``). If the
dropped positions keep agreeing with each other for ``resync_s`` (a real
EKF reset, or the first fix was the glitch), the gate believes them and
re-anchors (``n_resets``), so one bad first position never locks the vehicle
out. A time that goes backwards (an autopilot reboot restarts
``time_boot_ms``) or a first position re-anchors without judgement.
"""
from __future__ import annotations

import math

from .limits import Airframe

GPS_ERROR_M = 10.0         # a GPS/EKF position may be this far off without being a glitch
MAX_ACCEL = 10.0           # m/s^2: 1 g, far above any multirotor's commanded acceleration
WIND_MARGIN = 15.0         # m/s of ground speed beyond the airframe's limit (wind)
RESYNC_S = 5.0             # rejected positions agreeing this long are believed


class MotionGate:
    """Check position samples (boot s, ENU x, y, z, vx, vy, vz) one by one (module docstring)."""

    def __init__(self, airframe=None, gps_error_m=GPS_ERROR_M, max_accel=MAX_ACCEL,
                 wind_margin=WIND_MARGIN, resync_s=RESYNC_S):
        airframe = airframe or Airframe()
        self.gps_error_m = float(gps_error_m)
        self.max_accel = float(max_accel)
        self.max_ground_speed = airframe.max_speed_h + float(wind_margin)
        self.max_climb = airframe.max_speed_v + float(wind_margin)
        self.resync_s = float(resync_s)
        self.n_glitches = 0
        self.n_resets = 0
        self.worst_jump_m = 0.0
        self._last = None          # the last accepted sample
        self._run = None           # (first, last) rejected samples that agree with each other

    def _agrees(self, a, b):
        """Is sample ``b`` where the vehicle could be after sample ``a``?"""
        dt = b[0] - a[0]
        if dt <= 0.0:
            return dt == 0.0 and math.dist(a[1:4], b[1:4]) <= self.gps_error_m
        pred = [a[i] + 0.5 * (a[i + 3] + b[i + 3]) * dt for i in (1, 2, 3)]
        slack = self.gps_error_m + 0.5 * self.max_accel * dt * dt
        if math.dist(pred, b[1:4]) > slack:
            return False
        horizontal = math.hypot(b[1] - a[1], b[2] - a[2])
        return (horizontal <= self.gps_error_m + self.max_ground_speed * dt
                and abs(b[3] - a[3]) <= self.gps_error_m + self.max_climb * dt)

    def accept(self, sample):
        """True if the position ``sample`` is plausible (then it is the new reference)."""
        last = self._last
        if last is None or sample[0] < last[0]:
            self._last, self._run = sample, None       # first position, or a reboot
            return True
        if self._agrees(last, sample):
            self._last, self._run = sample, None
            return True
        self.n_glitches += 1
        self.worst_jump_m = max(self.worst_jump_m, math.dist(last[1:4], sample[1:4]))
        run = self._run
        if run is not None and self._agrees(run[1], sample):
            self._run = (run[0], sample)
            if sample[0] - run[0][0] >= self.resync_s:
                self.n_resets += 1
                self._last, self._run = sample, None
                return True
        else:
            self._run = (sample, sample)
        return False
