"""Run pulse_detector over samples in memory: the shared adapter used by the
QA tests and the benchmark (files go through the sigmf_source block)."""
from __future__ import annotations

import time

import numpy as np
import pmt
from gnuradio import blocks, gr

from .. import pulse_detector
from ..message_collector import message_collector


def detect_samples(samples, samp_rate, center_freq, tag_freqs, poses=None, tags=None,
                   **detector_kwargs):
    """Run the detector over ``samples`` (complex64 array); returns (pulses, detector, wall_s).

    ``poses``: list of pose dicts delivered to the `pose` port before the run.
    ``tags``: list of gr.tag_t put on the stream (e.g. rx_time).
    """
    tb = gr.top_block("gyrocopter_detect")
    src = blocks.vector_source_c(np.asarray(samples, dtype=np.complex64), False, 1, tags or [])
    det = pulse_detector(samp_rate, center_freq, list(tag_freqs), **detector_kwargs)
    sink = message_collector()
    tb.connect(src, det)
    tb.msg_connect(det, "pulses", sink, "in")
    if poses:
        from ..pmtdict import to_pmt
        for p in poses:
            det._post(pmt.intern("pose"), to_pmt(p))
    t0 = time.perf_counter()
    tb.run()
    wall = time.perf_counter() - t0
    sink.drain()  # what the detector published at stop (held folds)
    return sink.items, det, wall

