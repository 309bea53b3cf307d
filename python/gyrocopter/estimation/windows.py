"""Window policy: m successive RSSI values of one tag (paper eq. (diff_norm)).

A window is the set of m pulses of one tag, with valid poses, whose RSSI
values are finite-differenced into the pseudo-bearing measurement
``Z = [z_{t-m+2} - z_{t-m+1}, ..., z_t - z_{t-1}]``. The policy has three
parameters:

* ``m`` -- pulses per window (>= 2);
* ``max_gap`` -- seconds; a longer gap between two pulses of a tag restarts
  its window, because the transmit power, path loss and shadowing that the
  differences cancel are only constant over a short time;
* ``hop`` -- pulses between the starts of successive windows. ``hop = 1`` is
  the paper's rolling window as written (each new pulse completes a window
  sharing m-1 pulses with the previous one, so each pulse enters up to m-1
  likelihoods); ``hop = m`` gives disjoint windows in which every pulse is
  used once.

Windows are plain dicts in the docs/architecture.md window schema (``tag, time, m,
rssi_db[m], diff_db[m-1], time_s[m], x[m], y[m], z[m], yaw[m]``).
"""
from __future__ import annotations

from collections import Counter, deque

import numpy as np

from ..core import validate as check
from ..core.messages import validate_pulse
from .gates import DEFAULT_MAX_ABS_TIME_S, DEFAULT_RSSI_LIMITS_DB, ImplausibleMessage

DEFAULT_M = 4
DEFAULT_MAX_GAP_S = 2.5  # one missed pulse at 1 Hz is bridged, two are not
# a pulse whose own RSSI sigma (rssi_sigma_db, from its SNR) is over this is
# skipped like one without a pose (the pulse_detector's posterior sd stays
# under 2.7 dB: its prior starts at 0 dB; other sources may report more)
DEFAULT_MAX_PULSE_SIGMA_DB = 3.0
# a pulse whose noise_p (the chance that noise alone reaches its power in its
# search, pulse_detector) is over this is skipped too: a K-pulse fold's
# constituent at an antenna null, emitted because the fold's other pulses
# carry it, whose RSSI is the noise's (measured in the weak-tag missions:
# 10-17 dB above the truth, docs/detector.md "RSSI at low SNR"). The level
# is the detector's own per-pulse false-evidence level (its anchored folds'
# FOLD_ANCHOR_FALSE): a pulse that noise explains as often is not a measurement
DEFAULT_MAX_NOISE_P = 1e-3


def check_window_policy(m, max_gap, hop=1):
    """Raise ValueError naming the bad window-policy parameter."""
    if isinstance(m, bool) or int(m) != m or m < 2:
        raise ValueError(f"m must be an integer >= 2, got {m!r}")
    if not (np.isfinite(max_gap) and max_gap > 0):
        raise ValueError(f"max_gap must be a positive number of seconds, got {max_gap!r}")
    if isinstance(hop, bool) or int(hop) != hop or not 1 <= hop <= m:
        raise ValueError(f"hop must be an integer in [1, m={m}], got {hop!r}")


def window_from_pulses(pulses, tag=None):
    """Window dict (docs/architecture.md schema) from a sequence of m >= 2 pulse dicts."""
    if len(pulses) < 2:
        raise ValueError("a window needs at least 2 pulses")
    rssi = np.array([p["rssi_db"] for p in pulses], dtype=float)
    window = {
        "tag": int(pulses[-1]["tag"] if tag is None else tag),
        "time": float(pulses[-1]["time"]),
        "m": len(pulses),
        "rssi_db": rssi,
        "diff_db": np.diff(rssi),  # paper eq. (diff_norm)
        "time_s": np.array([p["time"] for p in pulses], dtype=float),
        "x": np.array([p["x"] for p in pulses], dtype=float),
        "y": np.array([p["y"] for p in pulses], dtype=float),
        "z": np.array([p["z"] for p in pulses], dtype=float),
        "yaw": np.array([p["yaw"] for p in pulses], dtype=float),
        # the pulses' own RSSI sigma (pulse_detector, docs/detector.md "RSSI at
        # low SNR"), 0 where a pulse has none: the tracker adds it to sigma_db
        "rssi_sigma_db": np.array([p.get("rssi_sigma_db", 0.0) for p in pulses], dtype=float),
    }
    if any("roll" in p for p in pulses):
        # the antenna's attitude (docs/architecture.md "Conventions"); a pulse without
        # it was level
        for key in ("roll", "pitch"):
            window[key] = np.array([p.get(key, 0.0) for p in pulses], dtype=float)
    return window


class RssiWindower:
    """Per-tag windows of m pulses with valid poses.

    ``push(pulse)`` validates the pulse (core.messages.validate_pulse; raises
    MessageError before touching any state), skips it if ``pose_valid`` is
    false, its own RSSI sigma exceeds ``max_pulse_sigma_db`` or its ``noise_p``
    exceeds ``max_noise_p`` (heard, but not a measurement of the tag's RSSI) and returns the
    list of windows it completes (empty or one). A pulse
    whose RSSI lies outside ``rssi_limits_db`` or whose time is absurd
    (estimation/gates.py) raises ``ImplausibleMessage`` and leaves the buffers
    as they were, so one absurd pulse costs no window; ``rejections`` counts
    them per reason.
    """

    def __init__(self, m=DEFAULT_M, max_gap=DEFAULT_MAX_GAP_S, hop=1,
                 rssi_limits_db=DEFAULT_RSSI_LIMITS_DB, max_pulse_sigma_db=DEFAULT_MAX_PULSE_SIGMA_DB,
                 max_noise_p=DEFAULT_MAX_NOISE_P):
        check_window_policy(m, max_gap, hop)
        self.max_pulse_sigma_db = check.positive("max_pulse_sigma_db", max_pulse_sigma_db)
        self.max_noise_p = check.positive("max_noise_p", max_noise_p)
        if self.max_noise_p > 1.0:
            raise ValueError(f"max_noise_p must be a probability in (0, 1], got {max_noise_p!r}")
        self.m = int(m)
        self.max_gap = float(max_gap)
        self.hop = int(hop)
        lo, hi = (float(v) for v in rssi_limits_db)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"rssi_limits_db must be finite (low, high), got {rssi_limits_db!r}")
        self.rssi_limits_db = (lo, hi)
        self.rejections = Counter()
        self._buffers = {}   # tag -> deque of pulses
        self._pending = {}   # tag -> pulses still to arrive before the next window

    def _check_plausible(self, pulse):
        lo, hi = self.rssi_limits_db
        if not lo <= pulse["rssi_db"] <= hi:
            self.rejections["rssi_range"] += 1
            raise ImplausibleMessage("rssi_range", f"pulse: key 'rssi_db' outside the RSSI "
                                     f"limits [{lo:g}, {hi:g}] dB: {pulse['rssi_db']!r}")
        if not abs(pulse["time"]) <= DEFAULT_MAX_ABS_TIME_S:
            self.rejections["time_absurd"] += 1
            raise ImplausibleMessage("time_absurd", f"pulse: key 'time' beyond "
                                     f"+-{DEFAULT_MAX_ABS_TIME_S:g} s: {pulse['time']!r}")

    def push(self, pulse):
        validate_pulse(pulse)
        if not pulse["pose_valid"]:
            return []
        self._check_plausible(pulse)
        sigma = pulse.get("rssi_sigma_db")
        if sigma is not None and not sigma <= self.max_pulse_sigma_db:
            self.rejections["rssi_sigma"] += 1   # (NaN too) too weak to tell its RSSI
            return []
        noise_p = pulse.get("noise_p")
        if noise_p is not None and not noise_p <= self.max_noise_p:
            self.rejections["noise_like"] += 1   # (NaN too) noise explains its power
            return []
        tag = int(pulse["tag"])
        buf = self._buffers.get(tag)
        if buf is None:
            buf = self._buffers[tag] = deque(maxlen=self.m)
        if buf and not 0.0 < pulse["time"] - buf[-1]["time"] <= self.max_gap:
            # a gap (or a pulse out of order / repeated) restarts the window
            buf.clear()
        if not buf:
            self._pending[tag] = self.m
        buf.append(pulse)
        self._pending[tag] -= 1
        if self._pending[tag] > 0:
            return []
        self._pending[tag] = self.hop
        return [window_from_pulses(list(buf), tag)]

    def reset(self, tag=None):
        """Forget the buffered pulses of one tag (or of every tag)."""
        if tag is None:
            self._buffers.clear()
            self._pending.clear()
        else:
            self._buffers.pop(tag, None)
            self._pending.pop(tag, None)
