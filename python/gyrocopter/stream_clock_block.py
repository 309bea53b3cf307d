"""GNU Radio block: paces a recorded replay by its sample stream.

In a replay the IQ comes from a file and the poses from a .tlog read by
``mavlink_telemetry`` in its own thread; nothing ties the two together, so an
unthrottled flowgraph can run the detector ahead of the telemetry (pulses
without a pose) or the telemetry far ahead of the detector (poses pushed
out of the detector's history). This block, connected beside the
pulse_detector to the same source, ties them to the stream:

* it publishes the receiver time the stream has reached plus
  ``lookahead_s`` on ``clock`` (connect to mavlink_telemetry's ``clock``
  port, which then reads at most its ``max_lead_s`` beyond that);
* before it consumes a block of samples it waits until the poses (from
  mavlink_telemetry's ``pose`` port) have reached the same time; because a
  source cannot overwrite samples a reader has not consumed, the detector
  can run at most one stream buffer ahead of this block, so with a
  ``lookahead_s`` longer than a buffer every pulse finds its pose;
* with ``pace`` > 0 it also holds the stream to ``pace`` x real time
  (1 = as recorded), which is the "paced" replay.

Telemetry that stops (end of log, gaps, late start) is detected by a
wall-clock stall timeout: the block stops waiting until poses resume.
Python callers that know which poses will come (``replay.scan_tlog``) pass
``expected_pose_times`` and the wait becomes exact and scheduling-proof.

Internally a hierarchical block: a stream sink that waits and publishes,
and a message-only pose listener with its own thread (a block cannot
handle messages while it waits inside its own work()).
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pmt
from gnuradio import gr

from .pmtdict import from_pmt, to_pmt


class _PoseProgress:
    """Poses seen so far, shared by the listener (writer) and the gate (reader)."""

    def __init__(self):
        self.cond = threading.Condition()
        self.count = 0
        self.latest = -math.inf

    def add(self, t):
        with self.cond:
            self.count += 1
            if t > self.latest:
                self.latest = t
            self.cond.notify_all()


class _pose_listener(gr.basic_block):
    def __init__(self, progress):
        gr.basic_block.__init__(self, name="stream_clock_pose_listener", in_sig=None, out_sig=None)
        self.progress = progress
        self.n_dropped = 0
        self.message_port_register_in(pmt.intern("pose"))
        self.set_msg_handler(pmt.intern("pose"), self._on_pose)

    def _on_pose(self, msg):
        try:
            t = float(from_pmt(msg)["time"])
            if not math.isfinite(t):
                raise ValueError("time is not finite")
        except (ValueError, KeyError, TypeError) as exc:
            self.n_dropped += 1
            self.logger.warn(f"dropping malformed pose: {exc}")
            return
        self.progress.add(t)


class _stream_gate(gr.sync_block):
    def __init__(self, owner, itemsize):
        dtype = {8: np.complex64, 4: np.float32, 2: np.int16, 1: np.uint8}.get(itemsize)
        if dtype is None:
            raise ValueError(f"itemsize must be 1, 2, 4 or 8 bytes, got {itemsize!r}")
        gr.sync_block.__init__(self, name="stream_clock_gate", in_sig=[dtype], out_sig=None)
        self.owner = owner
        self.message_port_register_out(pmt.intern("clock"))

    def work(self, input_items, output_items):
        n = len(input_items[0])
        self.owner._advance(self, n)
        return n


class stream_clock(gr.hier_block2):
    """Stream-time clock for mavlink_telemetry and pose gate for a replay.

    Parameters
    ----------
    samp_rate : sample rate of the stream (Hz).
    start_time : receiver time of the first sample (s).
    lookahead_s : publish and wait for this far (s) beyond the stream
        position; longer than one stream buffer (see module docstring).
    interval_s : at most one clock message per this much stream time (s).
    pace : 0 = as fast as possible; > 0 = hold the stream to pace x real time.
    wait_for_poses : False = only publish the clock (no telemetry to wait for).
    stall_timeout_s : stop waiting when no pose arrives for this long (wall s).
    first_pose_timeout_s : how long (wall s) to wait for the first pose.
    itemsize : bytes per stream item (8 = complex64).
    expected_pose_times : Python only: receiver times of the poses that will
        arrive, in arrival order (exact waiting; see module docstring).
    """

    def __init__(self, samp_rate, start_time=0.0, lookahead_s=2.0, interval_s=0.25, pace=0.0,
                 wait_for_poses=True, stall_timeout_s=1.0, first_pose_timeout_s=5.0, itemsize=8,
                 expected_pose_times=None):
        gr.hier_block2.__init__(self, "stream_clock", gr.io_signature(1, 1, int(itemsize)),
                                gr.io_signature(0, 0, 0))
        for name, v, lo in (("samp_rate", samp_rate, 0.0), ("lookahead_s", lookahead_s, 0.0),
                            ("interval_s", interval_s, 0.0)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > lo):
                raise ValueError(f"{name} must be a number > {lo:g}, got {v!r}")
        if not (pace >= 0 and math.isfinite(pace)):
            raise ValueError(f"pace must be >= 0 (0 = as fast as possible), got {pace!r}")
        if not (stall_timeout_s > 0 and first_pose_timeout_s >= 0):
            raise ValueError("stall_timeout_s must be > 0 and first_pose_timeout_s >= 0 (s)")
        self.samp_rate = float(samp_rate)
        self.start_time = float(start_time)
        self.lookahead_s = float(lookahead_s)
        self.interval_s = float(interval_s)
        self.pace = float(pace)
        self.wait_for_poses = bool(wait_for_poses)
        self.stall_timeout_s = float(stall_timeout_s)
        self.first_pose_timeout_s = float(first_pose_timeout_s)
        self._expected = None
        if expected_pose_times is not None:
            # poses arrive in log order; the k-th has arrived => all before it have
            self._expected = np.maximum.accumulate(np.asarray(expected_pose_times, dtype=float))
        self.progress = _PoseProgress()
        self.samples = 0
        self.stream_time = self.start_time
        self.wait_wall_s = 0.0       # time spent waiting for telemetry
        self.n_stalls = 0
        self._next_clock = -math.inf
        self._stalled_at = None      # pose count when the telemetry was declared stalled
        self._waited_first = False
        self._wall0 = None

        self.message_port_register_hier_in("pose")
        self.message_port_register_hier_out("clock")
        self._gate = _stream_gate(self, int(itemsize))
        self._listener = _pose_listener(self.progress)
        self.connect(self, self._gate)
        self.msg_connect(self, "pose", self._listener, "pose")
        self.msg_connect(self._gate, "clock", self, "clock")

    # -- called from the gate's work() ---------------------------------------
    def _advance(self, gate, n):
        t_end = self.start_time + (self.samples + n) / self.samp_rate
        target = t_end + self.lookahead_s
        if target >= self._next_clock:
            gate.message_port_pub(pmt.intern("clock"), to_pmt({"time": target}))
            self._next_clock = target + self.interval_s
        if self.wait_for_poses:
            self._wait_for(target)
        if self.pace > 0:
            now = time.monotonic()
            if self._wall0 is None:
                self._wall0 = now - (self.samples / self.samp_rate) / self.pace
            delay = self._wall0 + (self.samples + n) / self.samp_rate / self.pace - now
            if delay > 0:
                time.sleep(delay)
        self.samples += n
        self.stream_time = t_end

    def _reached(self, target):
        p = self.progress
        if self._expected is not None:
            need = int(np.searchsorted(self._expected, target, side="right"))
            return p.count >= need
        return p.latest >= target

    def _wait_for(self, target):
        p = self.progress
        with p.cond:
            if self._reached(target):
                return
            if self._stalled_at is not None:
                if p.count == self._stalled_at:
                    return              # still stalled: don't wait again until poses resume
                self._stalled_at = None
            first = p.count == 0
            if first and self._waited_first:
                return
            timeout = self.first_pose_timeout_s if first else self.stall_timeout_s
            t0 = time.monotonic()
            last_count, last_change = p.count, t0
            while not self._reached(target):
                now = time.monotonic()
                if p.count != last_count:
                    last_count, last_change = p.count, now
                if now - last_change >= timeout:
                    self._stalled_at = p.count
                    self.n_stalls += 1
                    break
                p.cond.wait(min(0.05, timeout))
            self._waited_first = True
            self.wait_wall_s += time.monotonic() - t0

    @property
    def poses_seen(self):
        return self.progress.count
