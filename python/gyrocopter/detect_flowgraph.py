"""Run pulse_detector over samples in memory or a file: the shared adapter
used by the `detect` and `demo` commands, the QA tests and the benchmark."""
from __future__ import annotations

import time

import numpy as np
import pmt
from gnuradio import blocks, gr

from . import pulse_detector
from .pmtdict import from_pmt


class _collector(gr.basic_block):
    """Message sink that keeps every message as a Python dict."""

    def __init__(self):
        gr.basic_block.__init__(self, name="gyrocopter_collector", in_sig=None, out_sig=None)
        self.items = []
        self.message_port_register_in(pmt.intern("in"))
        self.set_msg_handler(pmt.intern("in"), self.handle)

    def handle(self, msg):
        self.items.append(from_pmt(msg))


def detect_samples(samples, samp_rate, center_freq, tag_freqs, poses=None, tags=None,
                   **detector_kwargs):
    """Run the detector over ``samples`` (complex64 array); returns (pulses, detector, wall_s).

    ``poses``: list of pose dicts delivered to the `pose` port before the run.
    ``tags``: list of gr.tag_t put on the stream (e.g. rx_time).
    """
    tb = gr.top_block("gyrocopter_detect")
    src = blocks.vector_source_c(np.asarray(samples, dtype=np.complex64), False, 1, tags or [])
    det = pulse_detector(samp_rate, center_freq, list(tag_freqs), **detector_kwargs)
    sink = _collector()
    tb.connect(src, det)
    tb.msg_connect(det, "pulses", sink, "in")
    if poses:
        from .pmtdict import to_pmt
        for p in poses:
            det._post(pmt.intern("pose"), to_pmt(p))
    t0 = time.perf_counter()
    tb.run()
    wall = time.perf_counter() - t0
    return sink.items, det, wall


def sigmf_source(tb, path):
    """A GNU Radio source of a SigMF recording's complex samples.

    Returns (source_block, meta, n_samples). ci16_le is scaled to full scale
    1.0 (the convention of sim/iq_level.py); cf32_le is read as is. A data
    file whose size is not a whole number of samples is read up to its last
    whole sample, with a warning.
    """
    import os
    import warnings

    from .sim.sigmf_io import read_sigmf_meta, sigmf_paths

    meta = read_sigmf_meta(path)
    _, data_path = sigmf_paths(path)
    if not os.path.isfile(data_path):
        raise FileNotFoundError(f"SigMF data file not found: {data_path}")
    datatype = meta.get("global", {}).get("core:datatype")
    size = os.path.getsize(data_path)
    if datatype == "ci16_le":
        item = 4
        n = size // item
        src = blocks.file_source(gr.sizeof_short, data_path, False, 0, 2 * n)
        conv = blocks.interleaved_short_to_complex(False, False, 32768.0)
        tb.connect(src, conv)
        out = conv
    elif datatype == "cf32_le":
        item = 8
        n = size // item
        out = blocks.file_source(gr.sizeof_gr_complex, data_path, False, 0, n)
    else:
        raise ValueError(f"{path}: unsupported core:datatype {datatype!r} (ci16_le or cf32_le)")
    if size % item:
        warnings.warn(f"{data_path}: {size % item} trailing bytes (truncated sample) ignored")
    return out, meta, n
