"""The pulse detector with the tag_state block fed back, over rendered IQ in
lockstep: the fixture of the QA test and the benchmark of docs/detector.md
"Tags characterized in flight".

A source renders the stream chunk by chunk and, before each chunk, waits
(polling, with a generous deadline) until the detector has read every sample
so far and the tag_state block and the detector have handled every pulse and
tag_state published so far: the feedback is then as timely on any machine,
and a run is deterministic.
"""
from __future__ import annotations

import time

import numpy as np
from gnuradio import gr

from .. import pulse_detector, tag_state
from ..message_collector import message_collector

LOCKSTEP_DEADLINE_S = 30.0     # a wait that long means a stalled flowgraph: go on


class lockstep_source(gr.sync_block):
    """``render(n0, n)`` -> complex64 samples [n0, n0 + n), ``total`` of them,
    ``chunk`` at a time, each once ``caught_up()`` holds."""

    def __init__(self, render, total, chunk, caught_up):
        gr.sync_block.__init__(self, name="gyrocopter_lockstep_source", in_sig=None,
                               out_sig=[np.complex64])
        self.render, self.total, self.chunk, self.caught_up = render, int(total), int(chunk), caught_up
        self.produced = 0
        self.timeouts = 0
        self._buf = np.empty(0, dtype=np.complex64)

    def _wait(self):
        deadline = time.monotonic() + LOCKSTEP_DEADLINE_S
        while not self.caught_up(self.produced):
            if time.monotonic() > deadline:
                self.timeouts += 1
                return
            time.sleep(0.0005)

    def work(self, input_items, output_items):
        if self.produced >= self.total and self._buf.size == 0:
            return -1
        if self._buf.size == 0:
            self._wait()
            n = min(self.chunk, self.total - self.produced)
            self._buf = self.render(self.produced, n)
            self.produced += n
        out = output_items[0]
        n = min(len(out), self._buf.size)
        out[:n] = self._buf[:n]
        self._buf = self._buf[n:]
        return n


def detect_with_feedback(render, total, samp_rate, center_freq, tag_freqs, rates,
                         feedback=True, chunk_s=0.2, **detector_kwargs):
    """Run pulse_detector (and the tag_state block on its pulses) over the
    rendered stream; with ``feedback`` the tag_state goes back into the
    detector. Returns dict(pulses, states, detector, characterizer block,
    timeouts, wall_s)."""
    tb = gr.top_block("gyrocopter_tag_feedback")
    det = pulse_detector(samp_rate, center_freq, list(tag_freqs), **detector_kwargs)
    blk = tag_state(list(tag_freqs), rates,
                    detector_kwargs.get("freq_tolerance", 2000.0))
    pulses, states = message_collector("pulses"), message_collector("states")

    def caught_up(produced):
        if det.nitems_read(0) < produced:
            return False
        if blk.n_pulses < det.pulses_detected():
            return False
        return not feedback or det.tracking_counts()["tag_states_received"] >= blk.n_states

    src = lockstep_source(render, total, int(chunk_s * samp_rate), caught_up)
    src.set_max_output_buffer(1 << 14)
    tb.connect(src, det)
    tb.msg_connect(det, "pulses", pulses, "in")
    tb.msg_connect(det, "pulses", blk, "pulses")
    tb.msg_connect(blk, "tag_state", states, "in")
    if feedback:
        tb.msg_connect(blk, "tag_state", det, "tag_state")
    t0 = time.perf_counter()
    tb.run()
    wall = time.perf_counter() - t0
    pulses.drain()
    states.drain()
    return {"pulses": pulses.items, "states": states.items, "detector": det, "block": blk,
            "timeouts": src.timeouts, "wall_s": wall}
