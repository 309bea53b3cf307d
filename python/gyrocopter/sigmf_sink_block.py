"""GNU Radio block: record the IQ of a flight as SigMF, ready for `gyrocopter replay`.

A sink beside the pulse_detector on the UHD source. It writes
``<base>.sigmf-data`` as it goes (``ci16_le`` by default: half the disk of
cf32, and a B200mini's ADC has 12 bits) and ``<base>.sigmf-meta`` when the
flowgraph stops, through ``recordings.sigmf_io.SigMFWriter`` (the simulator's
writer, so real and simulated recordings look the same): ``core:sample_rate``,
the capture's ``core:frequency`` and ``core:datetime`` (UTC of the first
sample), ``gyrocopter:tag_freqs`` and ``gyrocopter:rssi_offset_db``.

The datetime comes from the first ``rx_time`` tag (UHD's clock; with Sync =
PC Clock that is UNIX time), else from the host clock when the first samples
arrive. Later ``rx_time`` tags that disagree with the sample count (UHD
restarts the clock tag after an overflow, i.e. samples were dropped) are
logged and listed in ``gyrocopter:time_jumps`` ([sample, seconds], seconds
> 0 = samples lost), which the replay reports. Nothing existing is
overwritten unless ``force``; an interrupted run leaves a ``.partial`` data
file, never a half recording under the real name.
"""
from __future__ import annotations

import os
import time

import numpy as np
import pmt
from gnuradio import gr

from .core.validate import positive
from .recordings.sigmf_io import SigMFWriter

RX_TIME = pmt.intern("rx_time")


def _tag_time(value):
    """rx_time tag value (uint64 secs, double frac) -> seconds, or None."""
    if pmt.is_tuple(value) and pmt.length(value) == 2:
        s, f = pmt.tuple_ref(value, 0), pmt.tuple_ref(value, 1)
        if pmt.is_number(s) and pmt.is_number(f):
            secs = pmt.to_uint64(s) if pmt.is_uint64(s) else pmt.to_double(s)
            return float(secs) + pmt.to_double(f)
    return None


class sigmf_sink(gr.sync_block):
    """Write the complex stream to a SigMF recording (see module docstring).

    Parameters
    ----------
    base : output path without extension (``flight`` -> flight.sigmf-meta/-data).
    samp_rate : Hz. center_freq : Hz (the capture's core:frequency).
    tag_freqs : tag carriers (Hz), stored for the replay.
    datatype : 'ci16_le' (32767 = full scale, clipped) or 'cf32_le'.
    rssi_offset_db : the detector's calibration, stored for the replay.
    enable : False = record nothing (the block only consumes samples).
    force : overwrite an existing recording.
    description : free text for core:description.
    """

    def __init__(self, base, samp_rate, center_freq, tag_freqs=(), datatype="ci16_le",
                 rssi_offset_db=0.0, enable=True, force=False, description=""):
        gr.sync_block.__init__(self, name="sigmf_sink", in_sig=[np.complex64], out_sig=None)
        self.samp_rate = positive("samp_rate (Hz)", samp_rate)
        self.enable = bool(enable)
        self.writer = None
        if self.enable:
            if not base:
                raise ValueError("base: give the recording's path (without extension)")
            os.makedirs(os.path.dirname(os.path.abspath(str(base))), exist_ok=True)
            self.writer = SigMFWriter(
                base, samp_rate, center_freq, time.time(), datatype=datatype, force=force,
                allow="the Overwrite parameter",
                description=description or "gr-gyrocopter flight recording",
                hw="USRP B200mini, 2-element H antenna",
                extra_global={"gyrocopter:tag_freqs": [float(f) for f in tag_freqs],
                              "gyrocopter:rssi_offset_db": float(rssi_offset_db)})
        self.meta_path = self.writer.meta_path if self.writer else None
        self.data_path = self.writer.data_path if self.writer else None
        self.samples = 0
        self.start_epoch = None
        self.time_jumps = []

    def work(self, input_items, output_items):
        x = input_items[0]
        n = len(x)
        n0 = self.nitems_read(0)
        for tag in self.get_tags_in_window(0, 0, n, RX_TIME):
            t = _tag_time(tag.value)
            if t is None:
                continue
            t0 = t - tag.offset / self.samp_rate      # what this tag says sample 0 was
            if self.start_epoch is None:
                self.start_epoch = t0
            elif abs(t0 - self.start_epoch) * self.samp_rate > 1.0:
                jump = t0 - self.start_epoch - sum(j for _, j in self.time_jumps)
                if abs(jump) * self.samp_rate > 1.0:
                    self.time_jumps.append((int(tag.offset), float(jump)))
                    self.logger.warn(f"rx_time jumps by {jump:+.6f} s at sample {tag.offset} "
                                     f"(overflow: samples lost); recorded in gyrocopter:time_jumps")
        if self.start_epoch is None and n0 == 0 and n:
            self.start_epoch = time.time()        # no rx_time: the host clock, now
        if self.writer is not None:
            self.writer.write(x)
        self.samples += n
        return n

    def stop(self):
        if self.writer is not None:
            if self.start_epoch is not None:
                self.writer.start_epoch = self.start_epoch
            if self.time_jumps:
                self.writer.extra_global["gyrocopter:time_jumps"] = [list(j) for j in self.time_jumps]
            self.writer.close()
            self.writer = None
        return True
