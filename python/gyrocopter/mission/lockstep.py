"""Back-pressure for the IQ-level mission: sample time never runs ahead of the messages it caused.

GNU Radio runs every block in its own thread and delivers messages
asynchronously, so left alone the RF simulator and the vehicle run ahead of
the tracker and the planner by however much the CPU lets them: a seed would
give a different mission on a different machine (or under load). The IQ
engine (iq_engine.py) therefore advances sample time in fixed chunks (one
vehicle pose period each) and, between chunks, waits until every message
the chunk caused has been handled, then hands the new poses on in a fixed
order. What this module provides:

* ``SampleGate``: the RF source may produce samples only up to the released
  count (``lockstep_source`` blocks in ``work`` until then, or ends the
  stream once the gate is closed);
* ``HandledCounter``: counts the messages a Python block's handler has
  *finished* with on one port (GNU Radio tells when a message leaves a
  queue, ``nmsgs``, not when its handler returns);
* ``pose_tap``: keeps the poses the vehicle publishes;
* ``Waiter``: waits for a condition on these counters, and fails with the
  name of what it waited for instead of hanging if nothing moves for
  ``stall_s`` of wall time.

Why this cannot deadlock and does not rely on thread timing: the engine's
driver (one thread) is the only one that waits on the others, and it waits
only for work already handed to them (samples released, messages posted);
no block waits for the driver except the source, which waits on the gate
and never holds anything another block needs. Each wait is on an exact
count (messages published by one block = messages handled by the next), so
the state between chunks is the same whatever the scheduling; messages to
a block's two ports are ordered by posting the second only after the first
has left its queue (one thread handles a block's messages one at a time, so
the first is handled before the second).
"""
from __future__ import annotations

import threading
import time

import numpy as np
import pmt
from gnuradio import gr

from ..pmtdict import from_pmt
from ..rf_simulator_source_block import rf_simulator_source

STALL_S = 120.0     # wall seconds without the awaited progress before the engine gives up
POLL_MIN_S, POLL_FINE_MAX_S, POLL_MAX_S = 20e-6, 200e-6, 2e-3   # Waiter's polling periods
POLL_FINE_S = 0.02  # poll at most every POLL_FINE_MAX_S for this long, then POLL_MAX_S


class SampleGate:
    """How many samples the RF source may have produced; closed = end of stream."""

    def __init__(self):
        self._cond = threading.Condition()
        self._released = 0
        self._closed = False

    def release(self, n_samples):
        with self._cond:
            self._released = max(self._released, int(n_samples))
            self._cond.notify_all()

    @property
    def released(self):
        """Samples released so far: the stream has reached at most this far."""
        with self._cond:
            return self._released

    def close(self):
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def wait(self, produced):
        """Block until more than ``produced`` samples are released; the released
        count, or None once the gate is closed."""
        with self._cond:
            while self._released <= produced and not self._closed:
                self._cond.wait()
            return None if self._closed else self._released


class lockstep_source(rf_simulator_source):
    """rf_simulator_source producing only the samples its SampleGate releases.

    Poses reach it through ``set_pose`` (not its `pose` port, whose handler
    could not run while ``work`` waits on the gate).
    """

    def __init__(self, scenario, gate, notify=None, **kwargs):
        rf_simulator_source.__init__(self, scenario, mode="pose", **kwargs)
        self.gate = gate
        self.notify = notify
        self.n_produced = 0

    def work(self, input_items, output_items):
        released = self.gate.wait(self.n_produced)
        if released is None:
            return -1      # WORK_DONE: the mission is over
        out = output_items[0]
        n = rf_simulator_source.work(self, input_items, [out[:released - self.n_produced]])
        if n > 0:
            self.n_produced += n
        if self.notify is not None:
            self.notify()
        return n


class HandledCounter:
    """Number of messages a Python block's handler has returned from on ``port``.

    Wraps the handler the block registered (gateway ``msg_handlers``): the
    count rises after the handler returns, whether it published, dropped the
    message or raised.
    """

    def __init__(self, block, port, notify=None):
        handlers = {pmt.symbol_to_string(k): h for k, h in block.msg_handlers.items()}
        if port not in handlers:
            raise ValueError(f"{block.name()}: no message handler on port {port!r}")
        original = handlers[port]
        self.n = 0

        def counted(msg):
            try:
                original(msg)
            finally:
                self.n += 1
                if notify is not None:
                    notify()

        # the gateway calls a handler by its attribute name on the block
        counted.__name__ = f"_lockstep_handled_{port}"
        setattr(block, counted.__name__, counted)
        block.set_msg_handler(pmt.intern(port), counted)


class pose_tap(gr.basic_block):
    """Keeps every pose message it receives (``poses``) and counts them."""

    def __init__(self, notify=None):
        gr.basic_block.__init__(self, name="pose_tap", in_sig=None, out_sig=None)
        self.poses = []
        self.notify = notify
        self.message_port_register_in(pmt.intern("pose"))
        self.set_msg_handler(pmt.intern("pose"), self._on_pose)

    def _on_pose(self, msg):
        try:
            self.poses.append(from_pmt(msg))
        finally:
            if self.notify is not None:
                self.notify()


class Waiter:
    """Waits (polling with back-off, woken early by ``notify``) for a condition.

    Only progress depends on how fast the other threads are, never what the
    condition means: it is re-checked until it holds.
    """

    def __init__(self, stall_s=STALL_S):
        self._cond = threading.Condition()
        self.stall_s = float(stall_s)
        self.wait_s = 0.0

    def notify(self):
        with self._cond:
            self._cond.notify_all()

    def until(self, condition, what):
        if condition():
            return
        t0 = time.monotonic()
        delay = POLL_MIN_S
        with self._cond:
            while not condition():
                waited = time.monotonic() - t0
                if waited > self.stall_s:
                    raise RuntimeError(f"IQ-level mission stalled: nothing moved for "
                                       f"{waited:.0f} s while waiting for {what()}")
                self._cond.wait(delay)
                # C++ counters (the detector's) wake nobody: poll them finely
                # for the first milliseconds, when a chunk's work usually ends
                delay = min(2.0 * delay, POLL_MAX_S if waited > POLL_FINE_S else POLL_FINE_MAX_S)
        self.wait_s += time.monotonic() - t0


def tick_samples(samp_rate, period_s, start_time=0.0):
    """Sample counts at which the vehicle block reaches its pose ticks, in order.

    The vehicle accumulates its tick times (``next += period``) and publishes a
    pose once the sample time reaches one; the same sums here give chunk ends
    that fall on the ticks (a chunk end one sample late only delays a
    setpoint by one sample, it changes nothing else).
    """
    t = float(start_time) + float(period_s)
    while True:
        yield int(np.ceil((t - start_time) * samp_rate - 1e-9))
        t += float(period_s)
