"""One clock: the autopilot's clocks mapped onto the receiver clock.

Three clocks meet at the MAVLink boundary (docs/field.md, "One clock"):

* the autopilot's **boot clock**: ``time_boot_ms`` in every telemetry message,
  and TIMESYNC's ``tc1`` (nanoseconds since boot, ArduPilot and PX4 alike);
* the autopilot's **UTC**, from its GPS: SYSTEM_TIME ``time_unix_usec``
  (0 until the GPS knows the time), sent with the ``time_boot_ms`` of the
  same instant;
* the **receiver clock**: UNIX seconds of the companion computer, read once
  and then advanced without steps (``SteadyUnixClock``), exactly as UHD's
  ``rx_time`` is with Sync = PC Clock (set once from the host clock when the
  flowgraph starts, then counted by the radio). Pulses carry it; so must
  poses.

``LinkClock`` estimates

* ``boot_offset`` = receiver - boot (s). With TIMESYNC (we send ``tc1 = 0``,
  ``ts1`` = our receiver time in ns; the autopilot answers ``tc1`` = its boot
  time in ns and our ``ts1``): the round trip ``rtt = t_rx - ts1`` brackets
  the instant ``tc1`` was read, so ``offset = (ts1 + t_rx) / 2 - tc1`` with
  an error of at most ``rtt / 2`` (none when the link is symmetric); the
  least-delayed of the last 16 round trips is used. Without TIMESYNC
  answers: the running minimum of ``receipt - time_boot`` over messages
  (late by the link's smallest one-way delay: tens of ms on a 57600 baud
  radio, below 1 ms on a USB or UART link at 921600), allowed to creep up by
  200 ppm so it follows the autopilot crystal's drift.
* ``utc_offset`` = UTC - boot: the median of the last 16 SYSTEM_TIME samples
  whose time lies in 2020..2100.
* ``clock_offset_s`` = UTC - receiver = ``utc_offset - boot_offset``: what
  the recording stores as ``gyrocopter:clock_offset_s`` (the receiver
  clock's UTC is its time plus this). Without GPS time it is unknown and the
  host clock stands for UTC (``utc_source`` "host", a logged warning).

Pose time (receiver clock) = ``time_boot_ms`` + ``boot_offset``: it never
depends on the host clock being right, only on it not stepping (which
``SteadyUnixClock`` guarantees), so poses and pulses share one time base
however far the host clock is from UTC (UAV-RT reports companion clocks
22 min off in the field). Every number from the link is checked for
finiteness and range before it is used; a sample that fails is counted in
``counts`` and dropped, never fatal.
"""
from __future__ import annotations

import collections
import math
import statistics
import time

TIMESYNC_WINDOW = 16          # round trips kept; the least delayed is used
TIMESYNC_MAX_AGE_S = 30.0     # a round trip older than this no longer counts
TIMESYNC_PENDING = 32         # requests awaiting an answer
UTC_WINDOW = 16               # SYSTEM_TIME samples kept; their median is used
UTC_MIN = 1577836800.0        # 2020-01-01T00:00:00Z: an earlier "UTC" is an unset RTC
UTC_MAX = 4102444800.0        # 2100-01-01T00:00:00Z
UTC_STEP_S = 1.0              # a UTC sample this far from the median restarts the window
MAX_BOOT_S = 1e8              # an autopilot up for more than ~3 years is not believed
RESTART_JUMP_S = 5.0          # receipt - boot grew this much: the autopilot rebooted
REBOOT_BACK_S = 1.0           # time_boot_ms this far below the last one: the autopilot rebooted
# the autopilot's crystal may run slow by tens of ppm: the receipt minimum may
# creep up this fast (s per s), far below link jitter
OFFSET_CREEP = 2e-4
LARGE_OFFSET_S = 1.0          # |UTC - receiver| above this is worth a warning
TIMESYNC_QUIET_REQUESTS = 5   # unanswered requests before "no TIMESYNC" is logged


class SteadyUnixClock:
    """UNIX seconds that never step: the host clock read once, then advanced by
    the monotonic clock, as UHD's ``rx_time`` is with Sync = PC Clock."""

    def __init__(self, wall=None, monotonic=None):
        self._monotonic = monotonic or time.monotonic
        self._t0 = (wall or time.time)()
        self._m0 = self._monotonic()

    def __call__(self):
        return self._t0 + (self._monotonic() - self._m0)


def _median(values):
    return statistics.median(values) if values else None


class LinkClock:
    """The autopilot's boot clock and UTC on the receiver clock (module docstring).

    ``observe(boot_ms, receipt_s)`` for every message with ``time_boot_ms``;
    ``on_system_time`` / ``on_timesync`` for those messages;
    ``timesync_request(receipt_s)`` gives the ``ts1`` of a request to send;
    ``receiver_time(boot_ms)`` maps a boot time; ``report(receipt_s)`` is the
    state as a dict (the telemetry block's ``clock_offset`` message);
    ``supervise(receipt_s)`` logs the fall-backs. All times are receiver-clock
    UNIX seconds except ``boot_ms`` (ms) and the TIMESYNC fields (ns).
    """

    def __init__(self, log=None, max_rtt_s=1.0, utc_timeout_s=10.0):
        if not (isinstance(max_rtt_s, (int, float)) and math.isfinite(max_rtt_s) and max_rtt_s > 0):
            raise ValueError(f"max_rtt_s must be a positive number, got {max_rtt_s!r}")
        if not (isinstance(utc_timeout_s, (int, float)) and math.isfinite(utc_timeout_s)
                and utc_timeout_s > 0):
            raise ValueError(f"utc_timeout_s must be a positive number, got {utc_timeout_s!r}")
        self.max_rtt_s = float(max_rtt_s)
        self.utc_timeout_s = float(utc_timeout_s)
        self._log = log or (lambda level, text: None)
        self.counts = {"timesync": 0, "timesync_rejected": 0, "timesync_requests": 0,
                       "system_time": 0, "system_time_rejected": 0, "no_gps_time": 0,
                       "restarts": 0, "bad_time": 0}
        self.rejections = collections.Counter()   # reason -> count
        self._pending = collections.OrderedDict()  # ts1 (ns) -> receipt time of the request
        self._first_receipt = None
        self._last_receipt = None
        self._logged = set()
        self._reported_offset = None
        self._restart()

    def _restart(self):
        self._receipt_offset = None   # running minimum of receipt - boot (s)
        self._last_boot = None
        self._timesync = collections.deque(maxlen=TIMESYNC_WINDOW)   # (rtt, offset, receipt)
        self._utc = collections.deque(maxlen=UTC_WINDOW)             # UTC - boot (s)

    def log(self, level, text):
        try:
            self._log(level, text)
        except Exception:  # noqa: BLE001  (a broken logger must not stop the link)
            pass

    def _once(self, key, level, text):
        if key not in self._logged:
            self._logged.add(key)
            self.log(level, text)

    def _reject(self, counter, reason, text):
        self.counts[counter] += 1
        self.rejections[reason] += 1
        n = self.rejections[reason]
        if n == 1 or n % 100 == 0:
            self.log("warn", f"clock: {text} ({n} so far); ignored")
        return False

    # -- the boot clock ------------------------------------------------------------
    def observe(self, boot_ms, receipt_s):
        """A message stamped ``boot_ms`` (autopilot ms) received at ``receipt_s``.
        Returns False (counted) if either number is unusable."""
        try:
            boot_s = float(boot_ms) / 1e3
            receipt = float(receipt_s)
        except (TypeError, ValueError, OverflowError):
            boot_s = receipt = math.nan
        if not (math.isfinite(boot_s) and math.isfinite(receipt) and 0.0 <= boot_s <= MAX_BOOT_S):
            self.counts["bad_time"] += 1
            return False
        if self._first_receipt is None:
            self._first_receipt = receipt
        self._last_receipt = receipt if self._last_receipt is None else max(self._last_receipt,
                                                                             receipt)
        sample = receipt - boot_s
        if self._receipt_offset is not None and self._last_boot is not None:
            self._receipt_offset += OFFSET_CREEP * max(0.0, boot_s - self._last_boot)
        rebooted = self._last_boot is not None and boot_s < self._last_boot - REBOOT_BACK_S
        if self._receipt_offset is not None and (rebooted or
                                                 sample > self._receipt_offset + RESTART_JUMP_S):
            # the autopilot rebooted (or its clock jumped; a boot clock never
            # runs backwards otherwise): everything measured against the old
            # boot clock is void, and the new one is anchored afresh
            self.counts["restarts"] += 1
            n = self.counts["restarts"]
            if n <= 3 or n % 100 == 0:
                self.log("warn", f"clock: the autopilot's boot clock restarted or jumped "
                                 f"(time_boot_ms {self._last_boot * 1e3:.0f} -> {boot_ms}; "
                                 f"{n} so far); re-synchronising")
            self._restart()
        if self._receipt_offset is None or sample < self._receipt_offset:
            self._receipt_offset = sample      # first message, or a less delayed one
        self._last_boot = boot_s
        return True

    def timesync_request(self, receipt_s):
        """``ts1`` (ns) of a TIMESYNC request sent now; the answer must echo it."""
        ts1 = int(round(float(receipt_s) * 1e9))
        self._pending[ts1] = float(receipt_s)
        while len(self._pending) > TIMESYNC_PENDING:
            self._pending.popitem(last=False)
        self.counts["timesync_requests"] += 1
        return ts1

    def on_timesync(self, tc1, ts1, receipt_s):
        """A TIMESYNC received at ``receipt_s``. A request (tc1 = 0) from someone
        else is not ours to use (False); an answer is used if it echoes one of our
        requests and its round trip and boot time are plausible."""
        try:
            tc1, ts1, receipt = int(tc1), int(ts1), float(receipt_s)
        except (TypeError, ValueError, OverflowError):
            return self._reject("timesync_rejected", "malformed", "malformed TIMESYNC")
        if tc1 == 0:
            return False
        if ts1 not in self._pending:
            return self._reject("timesync_rejected", "unknown",
                                "TIMESYNC answer to a request we did not send (another "
                                "client's, or replayed)")
        sent = self._pending.pop(ts1)
        rtt = receipt - sent
        if not (math.isfinite(rtt) and 0.0 <= rtt <= self.max_rtt_s):
            return self._reject("timesync_rejected", "rtt",
                                f"TIMESYNC round trip {rtt:.3f} s outside 0..{self.max_rtt_s:g} s")
        boot_s = tc1 / 1e9
        if not 0.0 < boot_s <= MAX_BOOT_S:
            return self._reject("timesync_rejected", "range",
                                f"TIMESYNC boot time {boot_s:.3g} s out of range")
        offset = 0.5 * (sent + receipt) - boot_s
        if self._receipt_offset is not None:
            # causality: every message arrives after it was stamped, so the
            # true offset is at most the receipt minimum (boot ms truncate
            # down, which only loosens this), and not far below it
            if offset > self._receipt_offset + 0.5 * rtt + 0.002:
                return self._reject("timesync_rejected", "inconsistent",
                                    f"TIMESYNC offset {offset - self._receipt_offset:+.3f} s after "
                                    f"the telemetry's own time stamps (another boot clock?)")
            if offset < self._receipt_offset - self.max_rtt_s:
                return self._reject("timesync_rejected", "inconsistent",
                                    "TIMESYNC offset implies telemetry more than "
                                    f"{self.max_rtt_s:g} s late")
        if not self._timesync:
            self._once("timesync", "info", f"clock: the autopilot answers TIMESYNC (round trip "
                                           f"{rtt * 1e3:.1f} ms): link latency compensated")
        self._timesync.append((rtt, offset, receipt))
        self._last_receipt = receipt if self._last_receipt is None else max(self._last_receipt,
                                                                             receipt)
        self.counts["timesync"] += 1
        return True

    def _best_timesync(self):
        if not self._timesync or self._last_receipt is None:
            return None
        fresh = [s for s in self._timesync if self._last_receipt - s[2] <= TIMESYNC_MAX_AGE_S]
        return min(fresh) if fresh else None

    @property
    def boot_offset(self):
        """receiver - boot (s), or None before the first message."""
        best = self._best_timesync()
        return best[1] if best is not None else self._receipt_offset

    @property
    def sync(self):
        """How boot times are mapped: 'timesync', 'receipt' or None (nothing yet)."""
        if self._best_timesync() is not None:
            return "timesync"
        return "receipt" if self._receipt_offset is not None else None

    @property
    def latency_s(self):
        """Half the best round trip (s) with TIMESYNC, else None (unknown)."""
        best = self._best_timesync()
        return None if best is None else 0.5 * best[0]

    def receiver_time(self, boot_ms):
        """Receiver time (UNIX s) of the autopilot instant ``boot_ms``."""
        offset = self.boot_offset
        return None if offset is None else float(boot_ms) / 1e3 + offset

    # -- UTC -------------------------------------------------------------------
    def on_system_time(self, time_unix_usec, time_boot_ms, receipt_s):
        """SYSTEM_TIME received at ``receipt_s``; True if its UTC was used. (Its
        ``time_boot_ms`` does not enter the boot offset: the pose mapping stays
        that of the telemetry messages alone.)"""
        try:
            utc = int(time_unix_usec) / 1e6
            boot_s = float(time_boot_ms) / 1e3
        except (TypeError, ValueError, OverflowError):
            return self._reject("system_time_rejected", "utc_malformed", "malformed SYSTEM_TIME")
        if not (math.isfinite(boot_s) and 0.0 <= boot_s <= MAX_BOOT_S):
            return self._reject("system_time_rejected", "boot_range",
                                f"SYSTEM_TIME time_boot_ms {time_boot_ms!r} out of range")
        if utc == 0.0:
            self.counts["no_gps_time"] += 1      # the GPS does not know the time yet
            return False
        if not UTC_MIN <= utc < UTC_MAX:
            return self._reject("system_time_rejected", "utc_range",
                                f"SYSTEM_TIME UTC {utc:.0f} s outside 2020..2100 (an unset clock)")
        sample = utc - boot_s
        median = _median(self._utc)
        if median is not None and abs(sample - median) > UTC_STEP_S:
            self.log("warn", f"clock: the autopilot's UTC stepped by {sample - median:+.3f} s "
                             f"(a new GPS time); following it")
            self._utc.clear()
        self._utc.append(sample)
        self.counts["system_time"] += 1
        return True

    @property
    def utc_offset(self):
        """UTC - boot (s) from the autopilot's GPS, or None."""
        return _median(self._utc)

    @property
    def utc_source(self):
        """'autopilot' (its GPS time) or 'host' (the receiver clock stands for UTC)."""
        return "autopilot" if self._utc else "host"

    @property
    def clock_offset_s(self):
        """Autopilot UTC minus the receiver clock (s), or None if either is unknown."""
        utc, boot = self.utc_offset, self.boot_offset
        return None if utc is None or boot is None else utc - boot

    def utc(self, receipt_s):
        """UTC (UNIX s) of the receiver time ``receipt_s``: the autopilot's if
        known, else the receiver clock itself (the host's)."""
        offset = self.clock_offset_s
        return float(receipt_s) + (offset if offset is not None else 0.0)

    # -- reporting -----------------------------------------------------------------
    def report(self, receipt_s):
        """The clock's state at ``receipt_s`` (a receiver time, UNIX s)."""
        offset = self.clock_offset_s
        out = {"time": float(receipt_s), "clock_offset_s": float(offset) if offset is not None else 0.0,
               "utc_source": self.utc_source, "sync": self.sync or "none",
               "utc": self.utc(receipt_s)}
        if self.latency_s is not None:
            out["latency_s"] = float(self.latency_s)
        return out

    def supervise(self, receipt_s):
        """Log the fall-backs once, and large offsets; call it now and then."""
        if self._first_receipt is None:
            return
        up = float(receipt_s) - self._first_receipt
        if (self.counts["timesync_requests"] >= TIMESYNC_QUIET_REQUESTS and not self._timesync
                and self.counts["timesync"] == 0):
            self._once("no_timesync", "warn",
                       "clock: no TIMESYNC answer from the autopilot: poses are mapped with the "
                       "least-delayed message instead (late by the link's one-way delay)")
        offset = self.clock_offset_s
        if offset is None:
            if up >= self.utc_timeout_s:
                self._once("no_utc", "warn",
                           f"clock: no GPS time (SYSTEM_TIME) from the autopilot after "
                           f"{self.utc_timeout_s:g} s: UTC falls back to the host clock "
                           f"(its error unknown); pulses and poses still share the receiver clock")
            return
        if self._reported_offset is None:
            self._reported_offset = offset
            behind = "behind" if offset > 0 else "ahead of"
            level = "warn" if abs(offset) > LARGE_OFFSET_S else "info"
            self.log(level, f"clock: the receiver (host) clock is {abs(offset):.3f} s {behind} "
                            f"the autopilot's GPS UTC; times stay on the receiver clock and "
                            f"recordings store the offset (gyrocopter:clock_offset_s)")
        elif abs(offset - self._reported_offset) > 0.05:
            self.log("warn", f"clock: UTC - receiver changed by "
                             f"{offset - self._reported_offset:+.3f} s since it was first "
                             f"measured (a clock stepped?)")
            self._reported_offset = offset
