"""Recording a flight for replay: sigmf_sink writes what sigmf_source and
`gyrocopter replay` read back (same samples, clock from rx_time, tag list),
and reports rx_time jumps (overflows) so the replay can warn about them."""
import json

import numpy as np
import pmt
import pytest
from gnuradio import blocks, gr

from gnuradio.gyrocopter.recordings.recording import open_recording
from gnuradio.gyrocopter.replay.session import replay
from gnuradio.gyrocopter.sigmf_sink_block import sigmf_sink
from gnuradio.gyrocopter.sigmf_source_block import sigmf_source
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim.recording import generate_recording
from gnuradio.gyrocopter.recordings.sigmf_io import read_sigmf_samples

FS = 250e3


def rx_time(offset, t):
    tag = gr.tag_t()
    tag.offset = offset
    tag.key = pmt.intern("rx_time")
    secs = int(t)
    tag.value = pmt.make_tuple(pmt.from_uint64(secs), pmt.from_double(t - secs))
    return tag


def test_sink_records_samples_clock_and_time_jumps(tmp_path):
    rng = np.random.default_rng(1)
    x = (0.1 * (rng.standard_normal(50000) + 1j * rng.standard_normal(50000))).astype(np.complex64)
    t0 = 1772402400.25
    # sample 30000 arrives 0.01 s later than the count says: 2500 samples lost
    tags = [rx_time(0, t0), rx_time(30000, t0 + 30000 / FS + 0.01)]
    base = str(tmp_path / "sub" / "flight")
    tb = gr.top_block()
    src = blocks.vector_source_c(x.tolist(), False, 1, tags)
    sink = sigmf_sink(base, FS, 150.1e6, tag_freqs=[150.05e6, 150.08e6], rssi_offset_db=-20.0)
    tb.connect(src, sink)
    tb.run()
    rec = open_recording(base)
    assert rec.n_samples == x.size and rec.samp_rate == FS and rec.center_freq == 150.1e6
    assert rec.start_epoch == pytest.approx(t0, abs=1e-6)
    assert rec.tag_freqs == [150.05e6, 150.08e6] and rec.rssi_offset_db == -20.0
    assert any("clock jumps 1 time" in i and "sample 30000" in i for i in rec.issues)
    y = read_sigmf_samples(base)
    np.testing.assert_allclose(y, x, atol=1.0 / 32767)     # ci16 quantisation
    with pytest.raises(FileExistsError):
        sigmf_sink(base, FS, 150.1e6)


def test_a_rerecorded_simulation_replays_the_same(tmp_path):
    rec_dir = str(tmp_path / "sim")
    generate_recording(default_scenario(), rec_dir, duration_s=5.0)
    orig = open_recording(rec_dir)
    copy_dir = tmp_path / "copy"
    base = str(copy_dir / "recording")
    tb = gr.top_block()
    src = sigmf_source(rec_dir)
    sink = sigmf_sink(base, orig.samp_rate, orig.center_freq, tag_freqs=orig.tag_freqs,
                      rssi_offset_db=orig.rssi_offset_db)
    tb.connect(src, sink)
    tb.run()
    # no rx_time in a file replay: the copy takes its clock from the host;
    # give it the original's datetime and tlog, as a field copy would have
    meta_path = base + ".sigmf-meta"
    meta = json.load(open(meta_path))
    meta["captures"][0]["core:datetime"] = json.load(open(orig.meta_path))["captures"][0]["core:datetime"]
    json.dump(meta, open(meta_path, "w"))
    assert open(orig.data_path, "rb").read() == open(base + ".sigmf-data", "rb").read()
    a = replay(rec_dir, particles=500)
    b = replay(base, tlog=orig.tlog_path, particles=500, area=orig.area)
    assert [(p["tag"], round(p["time"], 9), p["pose_valid"]) for p in a.pulses] == \
           [(p["tag"], round(p["time"], 9), p["pose_valid"]) for p in b.pulses]
    assert all(p["pose_valid"] for p in b.pulses)
