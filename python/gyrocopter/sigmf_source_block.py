"""GNU Radio block: the complex samples of a SigMF recording (ci16_le or cf32_le).

A hierarchical block over blocks.file_source (+ interleaved_short_to_complex
for ci16_le, scaled so 32767 is full scale 1.0, the convention of
sim/iq_level.py and the pulse_detector's dBFS). The recording is checked by
``recordings.recording.open_recording`` when the block is made: a missing or
unusable file raises an error naming it; defects that still leave usable
samples (a data file ending inside a sample, metadata describing more
samples than the data holds) are logged as warnings and exactly the whole
samples present are played. Sample 0 is receiver time 0.
"""
from __future__ import annotations

from gnuradio import blocks, gr

from .recordings.recording import Recording, open_recording
from .recordings.sigmf_io import FULL_SCALE_CI16


class sigmf_source(gr.hier_block2):
    """Complex64 samples of a SigMF recording.

    Parameters
    ----------
    recording : SigMF base path, .sigmf-meta or .sigmf-data (or a directory
        holding one recording), or a recordings.recording.Recording.
    repeat : loop the file (for demos; a replay plays it once).
    buffer_items : minimum output buffer in items (0: GNU Radio's default).
    """

    def __init__(self, recording, repeat=False, buffer_items=0):
        gr.hier_block2.__init__(self, "sigmf_source", gr.io_signature(0, 0, 0),
                                gr.io_signature(1, 1, gr.sizeof_gr_complex))
        if isinstance(recording, Recording):
            rec = recording       # already opened (and its defects reported) by the caller
        else:
            rec = open_recording(recording)
            log = gr.logger("sigmf_source")
            for issue in rec.issues:
                log.warn(issue)
        self.recording = rec
        if rec.datatype == "ci16_le":
            src = blocks.file_source(gr.sizeof_short, rec.data_path, bool(repeat), 0,
                                     2 * rec.n_samples)
            conv = blocks.interleaved_short_to_complex(False, False, FULL_SCALE_CI16)
            if buffer_items:
                src.set_min_output_buffer(2 * int(buffer_items))
                conv.set_min_output_buffer(int(buffer_items))
            self.connect(src, conv, self)
        else:
            src = blocks.file_source(gr.sizeof_gr_complex, rec.data_path, bool(repeat), 0,
                                     rec.n_samples)
            if buffer_items:
                src.set_min_output_buffer(int(buffer_items))
            self.connect(src, self)

    @property
    def samp_rate(self):
        return self.recording.samp_rate

    @property
    def center_freq(self):
        return self.recording.center_freq
