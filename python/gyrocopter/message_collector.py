"""A message sink that keeps every message as a Python dict.

Used where a flowgraph's messages are read back by Python after (or while)
it runs: the replay, the `detect` command, the QA tests and the benchmarks.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .pmtdict import from_pmt


def drain_queued(block, port, handler):
    """Hand the messages still queued on ``block``'s input ``port`` to ``handler``
    (once the flowgraph has stopped: what a block's stop() published after the
    receiving block's thread had ended); returns how many."""
    bb = block.to_basic_block()
    name = pmt.intern(port)
    n = 0
    while bb.nmsgs(name):
        handler(bb.delete_head_nowait(name))
        n += 1
    return n


class message_collector(gr.basic_block):
    """Appends each message on port `in` to ``items`` (dicts); messages that
    are not PMT dicts are counted in ``n_bad`` and dropped."""

    def __init__(self, name="collector"):
        gr.basic_block.__init__(self, name=f"gyrocopter_{name}", in_sig=None, out_sig=None)
        self.items = []
        self.n_bad = 0
        self.message_port_register_in(pmt.intern("in"))
        # a bound method: the block gateway cannot dispatch to a lambda
        self.set_msg_handler(pmt.intern("in"), self._on_msg)

    def drain(self):
        """Handle the messages still queued when the flowgraph stopped: a
        block's stop() can publish (the pulse detector's held folds and
        pose-waiting pulses), after this block's thread has ended. Call it
        once tb.run() (or wait()) has returned; returns the number handled."""
        return drain_queued(self, "in", self._on_msg)

    def _on_msg(self, msg):
        try:
            self.items.append(from_pmt(msg))
        except ValueError:
            self.n_bad += 1
