"""Plausibility gates on the tracker's inputs (docs/tracker.md, "Bad input").

A message can follow its schema (core.messages: every number finite) and still
be absurd: a pulse stamped by another clock, an RSSI of 1e308 dB, a pose on the
other side of the planet. One such message must not freeze or poison a tag's
particle filter, so ``MultiTagTracker`` checks every message against these
bounds before any filter sees it, drops what fails with an
``ImplausibleMessage`` (a ``MessageError`` carrying a ``reason``, counted per
reason) and goes on with the next message.

Bounds (module constants, each a keyword of ``MultiTagTracker``):

* time, against the tracker's clock (the latest time of an accepted message
  with a pose): at most ``DEFAULT_MAX_LATE_S`` before it (pulses of a folded
  K-pulse detection arrive up to K pulse periods late: 8 periods of 1 s plus
  a margin) and at most ``DEFAULT_MAX_AHEAD_S`` after it (the longest silence
  between two heard pulses in one flight: no battery lasts an hour). Every
  time also within +-``DEFAULT_MAX_ABS_TIME_S`` (receiver time counts seconds
  from the stream start, or UNIX seconds when the SDR's clock is set to UTC).
* clock recovery: the first message sets the clock, and it may itself be the
  absurd one (another clock), or the whole stream may switch time base. When
  ``DEFAULT_CLOCK_CORROBORATION`` successive messages are rejected by the time
  window but agree with each other, the clock is re-anchored on them: the
  filters whose last message is implausible against the new clock forget
  their time (their particles are kept), and the agreeing messages are
  processed, so nothing valid is lost.
* RSSI (``rssi_db``, ``rssi_omni_db``, window RSSI) within
  ``DEFAULT_RSSI_LIMITS_DB``: wider than any receiver's range in dBm or dBFS
  (thermal noise in 1 Hz is -174 dBm); window differences within the span.
* poses: x, y within ``DEFAULT_POSITION_MARGIN_M`` of the search area, |z| at
  most ``DEFAULT_MAX_ABS_Z_M``, |yaw| at most ``DEFAULT_MAX_ABS_YAW_RAD``
  (headings are wrapped to [-pi, pi) by convention; a few unwrapped turns
  are tolerated), roll and pitch (when given) at most ``DEFAULT_MAX_TILT_RAD``
  (60 deg: a multirotor leaning further is not flying a survey; reason
  ``attitude_range``).
* tags: with ``n_tags`` unset, at most ``DEFAULT_MAX_TAGS`` filters (a flood of
  bogus tag indices would otherwise cost memory without bound).
"""
from __future__ import annotations

import math

import numpy as np

from ..core import validate as check
from ..core.messages import MessageError

DEFAULT_MAX_LATE_S = 10.0        # K = 8 folded pulses at 1 s plus 2 s margin (weak-tag mode)
DEFAULT_MAX_AHEAD_S = 3600.0     # longest plausible silence between heard pulses
DEFAULT_MAX_ABS_TIME_S = 1e11    # receiver seconds (from stream start, or UNIX time)
DEFAULT_CLOCK_CORROBORATION = 3  # agreeing rejected messages that re-anchor the clock
DEFAULT_RSSI_LIMITS_DB = (-200.0, 100.0)
DEFAULT_POSITION_MARGIN_M = 10000.0
DEFAULT_MAX_ABS_Z_M = 10000.0
DEFAULT_MAX_ABS_YAW_RAD = 4.0 * math.pi
DEFAULT_MAX_TILT_RAD = math.radians(60.0)
DEFAULT_MAX_TAGS = 64            # filters when n_tags is unset

# the pulse_detector keyword arguments max_late_for_fold_s reads
FOLD_LATENESS_KEYS = ("fold_pulses", "fold_period_s", "fold_period_tolerance_s", "fold_jitter_s")


def max_late_for_fold_s(fold_pulses, fold_period_s=1.0, fold_period_tolerance_s=0.002,
                        fold_jitter_s=0.002):
    """The tracker's ``max_late_s`` for a detector folding K pulses (docs/detector.md
    "K-pulse mode"): a fold emits its oldest pulse (K - 1) fold periods (each up to
    the period tolerance long) after it arrived, plus a pulse's jitter, and 2 s of
    margin; never less than DEFAULT_MAX_LATE_S. The defaults are the pulse_detector
    block's."""
    k = check.integer("fold_pulses", fold_pulses, 1)
    period = check.positive("fold_period_s", fold_period_s)
    tol = check.non_negative("fold_period_tolerance_s", fold_period_tolerance_s)
    jitter = check.non_negative("fold_jitter_s", fold_jitter_s)
    return max(DEFAULT_MAX_LATE_S, (k - 1) * (period + tol) + jitter + 2.0)


# why a message was dropped (keys of MultiTagTracker.rejections)
REASONS = ("malformed", "unknown_tag", "tag_cap", "time_absurd", "time_late", "time_ahead",
           "rssi_range", "position_range", "attitude_range", "non_finite_update",
           "handler_error")


class ImplausibleMessage(MessageError):
    """A schema-valid message outside the plausibility bounds; ``reason`` is one of REASONS."""

    def __init__(self, reason, text):
        super().__init__(text)
        self.reason = reason


class TrackerClock:
    """The tracker's notion of "now": the latest accepted time, with corroborated re-anchoring."""

    def __init__(self, max_late_s=DEFAULT_MAX_LATE_S, max_ahead_s=DEFAULT_MAX_AHEAD_S,
                 max_abs_time_s=DEFAULT_MAX_ABS_TIME_S, corroboration=DEFAULT_CLOCK_CORROBORATION):
        self.max_late_s = check.non_negative("max_late_s", max_late_s)
        self.max_ahead_s = check.positive("max_ahead_s", max_ahead_s)
        self.max_abs_time_s = check.positive("max_abs_time_s", max_abs_time_s)
        if isinstance(corroboration, bool) or int(corroboration) != corroboration or corroboration < 1:
            raise ValueError(f"clock_corroboration must be an integer >= 1, got {corroboration!r}")
        self.corroboration = int(corroboration)
        self.time = None
        self._dissent = []      # (time, payload) of successive rejected, mutually agreeing messages
        self.n_reanchored = 0

    def plausible_against(self, reference, t):
        return reference - self.max_late_s <= t <= reference + self.max_ahead_s

    def judge(self, t):
        """None if ``t`` is plausible now, else the reason ("time_absurd", "time_late", "time_ahead")."""
        if not abs(t) <= self.max_abs_time_s:
            return "time_absurd"
        if self.time is None or self.plausible_against(self.time, t):
            return None
        return "time_late" if t < self.time else "time_ahead"

    def accept(self, t):
        self.time = t if self.time is None else max(self.time, t)
        self._dissent.clear()

    def dissent(self, t, payload):
        """Record a message rejected by the time window; returns the payloads to replay when
        ``corroboration`` successive ones agree (the clock is then re-anchored: ``time`` is
        None until they are accepted), else None."""
        if self._dissent and not self.plausible_against(self._dissent[-1][0], t):
            self._dissent.clear()
        self._dissent.append((t, payload))
        if len(self._dissent) < self.corroboration:
            return None
        payloads = [p for _, p in self._dissent]
        self._dissent.clear()
        self.time = None
        self.n_reanchored += 1
        return payloads

    def reset(self):
        self.time = None
        self._dissent.clear()


class ValueGates:
    """RSSI and pose bounds (module docstring); ``check(msg, kind)`` raises ImplausibleMessage."""

    def __init__(self, area, rssi_limits_db=DEFAULT_RSSI_LIMITS_DB,
                 position_margin_m=DEFAULT_POSITION_MARGIN_M, max_abs_z_m=DEFAULT_MAX_ABS_Z_M,
                 max_abs_yaw_rad=DEFAULT_MAX_ABS_YAW_RAD):
        try:
            lo, hi = (float(v) for v in rssi_limits_db)
        except (TypeError, ValueError):
            raise ValueError(f"rssi_limits_db must be (low, high) in dB, got {rssi_limits_db!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"rssi_limits_db must be finite with low < high, got {rssi_limits_db!r}")
        self.rssi_lo, self.rssi_hi = lo, hi
        margin = check.non_negative("position_margin_m", position_margin_m)
        xmin, xmax, ymin, ymax = area
        self.xy_box = (xmin - margin, xmax + margin, ymin - margin, ymax + margin)
        self.max_abs_z = check.positive("max_abs_z_m", max_abs_z_m)
        self.max_abs_yaw = check.positive("max_abs_yaw_rad", max_abs_yaw_rad)

    def _rssi(self, name, values):
        v = np.asarray(values, dtype=float)
        if not (np.all(v >= self.rssi_lo) and np.all(v <= self.rssi_hi)):
            raise ImplausibleMessage("rssi_range", f"key '{name}' outside the RSSI limits "
                                     f"[{self.rssi_lo:g}, {self.rssi_hi:g}] dB: {values!r}")

    def _poses(self, msg, keys=("x", "y", "z", "yaw")):
        x0, x1, y0, y1 = self.xy_box
        bounds = {"x": (x0, x1), "y": (y0, y1), "z": (-self.max_abs_z, self.max_abs_z),
                  "yaw": (-self.max_abs_yaw, self.max_abs_yaw)}
        for key in keys:
            lo, hi = bounds[key]
            v = np.asarray(msg[key], dtype=float)
            if not (np.all(v >= lo) and np.all(v <= hi)):
                raise ImplausibleMessage("position_range", f"key '{key}' outside the plausible "
                                         f"range [{lo:g}, {hi:g}]: {msg[key]!r}")
        for key in ("roll", "pitch"):
            if key in msg and not np.all(np.abs(np.asarray(msg[key], dtype=float))
                                         <= DEFAULT_MAX_TILT_RAD):
                raise ImplausibleMessage("attitude_range", f"key '{key}' beyond the plausible "
                                         f"tilt {DEFAULT_MAX_TILT_RAD:.3f} rad: {msg[key]!r}")

    def check(self, msg, kind, dual=False):
        """kind: "pulse" (pose only if pose_valid; ``rssi_omni_db`` too if ``dual``),
        "window", "bearing" or "pose". The message must already follow its schema."""
        if kind == "pulse":
            self._rssi("rssi_db", msg["rssi_db"])
            if dual:
                self._rssi("rssi_omni_db", msg["rssi_omni_db"])
            if msg["pose_valid"]:
                self._poses(msg)
        elif kind == "window":
            self._rssi("rssi_db", msg["rssi_db"])
            span = self.rssi_hi - self.rssi_lo
            if not np.all(np.abs(np.asarray(msg["diff_db"], dtype=float)) <= span):
                raise ImplausibleMessage("rssi_range", f"key 'diff_db' beyond the RSSI span "
                                         f"{span:g} dB: {msg['diff_db']!r}")
            self._poses(msg)
        elif kind == "bearing":
            self._poses(msg, ("x", "y"))
        elif kind == "pose":
            self._poses(msg)
        return msg
