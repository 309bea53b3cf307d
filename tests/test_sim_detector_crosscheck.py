"""Cross-check: the C++ pulse_detector finds the simulated pulses of a
generated recording at the truth times, carriers and RSSIs, and tags them
with the replayed tlog poses. Skipped when the C++ module is not built."""
import math
import os

import numpy as np
import pytest

from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim.recording import generate_recording
from gnuradio.gyrocopter.recordings.sigmf_io import read_sigmf_meta, read_sigmf_samples, sigmf_start_epoch
from gnuradio.gyrocopter.recordings.tlog_io import tlog_poses
from gnuradio.gyrocopter.recordings.truth import load_truth

DURATION = 8.0


def _detector():
    try:
        from gnuradio import gyrocopter
        return gyrocopter.pulse_detector
    except (ImportError, AttributeError):
        return None


pytestmark = pytest.mark.skipif(_detector() is None, reason="C++ pulse_detector not built")


@pytest.fixture(scope="module")
def detected(tmp_path_factory):
    import pmt
    from gnuradio import blocks, gr
    from gnuradio.gyrocopter.pmtdict import from_pmt, to_pmt

    out = str(tmp_path_factory.mktemp("xcheck"))
    sc = default_scenario()
    generate_recording(sc, out, duration_s=DURATION)
    truth = load_truth(out)
    base = os.path.join(out, "recording")
    meta = read_sigmf_meta(base)
    samples = read_sigmf_samples(base)
    origin = (truth["origin"]["lat_deg"], truth["origin"]["lon_deg"], truth["origin"]["alt_m"])
    poses = tlog_poses(os.path.join(out, "recording.tlog"), origin=origin,
                       start_time=sigmf_start_epoch(meta))

    tb = gr.top_block()
    src = blocks.vector_source_c(samples, False)
    det = _detector()(truth["samp_rate"], truth["center_freq"], truth["tag_freqs"],
                      rssi_offset_db=truth["rssi_offset_db"])
    sink = blocks.message_debug()
    tb.connect(src, det)
    tb.msg_connect(det, "pulses", sink, "store")
    for p in poses:
        det._post(pmt.intern("pose"), to_pmt(p))
    tb.run()
    found = [from_pmt(sink.get_message(i)) for i in range(sink.num_messages())]
    return truth, found, det.threshold_db()


def _match(truth_pulses, q, max_dt=0.005):
    best = None
    for p in truth_pulses:
        if p["tag"] == q["tag"] and abs(p["time"] - q["time"]) < max_dt:
            best = p
    return best


def test_every_strong_pulse_is_found_at_its_time_and_carrier(detected):
    truth, found, threshold_db = detected
    emitted = [p for p in truth["pulses"] if p["emitted"]]
    # well above the threshold (E/N0 6 dB over it) and clear of the start-up
    # of the detector's noise-floor estimate and of the end of the stream
    strong = [p for p in emitted if p["snr_db"] > threshold_db + 6.0
              and 1.0 < p["time"] < DURATION - 0.5]
    assert len(strong) >= 20
    for p in strong:
        hits = [q for q in found if q["tag"] == p["tag"] and abs(q["time"] - p["time"]) < 0.005]
        assert hits, f"pulse of tag {p['tag']} at {p['time']:.3f} s (E/N0 {p['snr_db']:.1f} dB) missed"
        q = hits[0]
        assert abs(q["time"] - p["time"]) < 0.002
        assert abs(q["freq_hz"] - p["carrier_hz"]) < 20.0


def test_detections_are_simulated_pulses_with_their_rssi(detected):
    truth, found, _ = detected
    assert found
    for q in found:
        p = _match(truth["pulses"], q)
        assert p is not None, f"detection of tag {q['tag']} at {q['time']:.3f} s is not a simulated pulse"
        # amplitude estimate from E/N0: sd ~ (10 / ln 10) / sqrt(2 E/N0) dB; 5 sd + 0.3 dB
        en0 = 10 ** (p["snr_db"] / 10)
        tolerance = 5 * (10 / math.log(10)) / math.sqrt(2 * en0) + 0.3
        assert abs(q["rssi_db"] - p["rssi_db"]) < tolerance
    diffs = [q["rssi_db"] - _match(truth["pulses"], q)["rssi_db"] for q in found
             if _match(truth["pulses"], q)["snr_db"] > 25]
    assert abs(np.mean(diffs)) < 0.3          # rssi_offset_db = full_scale_dbm calibrates dBm


def test_detections_carry_the_replayed_pose(detected):
    truth, found, _ = detected
    with_pose = [q for q in found if q["pose_valid"]]
    assert len(with_pose) >= 0.9 * len(found)
    for q in with_pose:
        p = _match(truth["pulses"], q)
        assert q["x"] == pytest.approx(p["x"], abs=0.5)
        assert q["y"] == pytest.approx(p["y"], abs=0.5)
        assert math.cos(q["yaw"] - p["yaw"]) > math.cos(math.radians(1.0))


def test_rf_simulator_source_feeds_the_detector_in_a_flowgraph():
    # scripted mode: the source's telemetry poses go to the detector's pose
    # port, its IQ to the detector; the detections are the truth pulses
    from gnuradio import blocks, gr, gyrocopter
    from gnuradio.gyrocopter.pmtdict import from_pmt

    sc = default_scenario()
    tb = gr.top_block()
    src = gyrocopter.rf_simulator_source(sc, mode="scripted", duration_s=6.0, seed=3)
    det = _detector()(sc.receiver.samp_rate, sc.receiver.center_freq, sc.tag_freqs,
                      rssi_offset_db=sc.receiver.full_scale_dbm)
    pulses, truth = blocks.message_debug(), blocks.message_debug()
    tb.connect(src, det)
    tb.msg_connect(src, "telemetry", det, "pose")
    tb.msg_connect(det, "pulses", pulses, "store")
    tb.msg_connect(src, "truth", truth, "store")
    tb.run()
    found = [from_pmt(pulses.get_message(i)) for i in range(pulses.num_messages())]
    sim = [from_pmt(truth.get_message(i)) for i in range(truth.num_messages())]
    expected = [p for p in sim if p["detected"] and 1.0 < p["time"] < 5.5
                and p["snr_db"] > det.threshold_db() + 6.0]
    assert len(expected) >= 10
    for p in expected:
        hit = [q for q in found if q["tag"] == p["tag"] and abs(q["time"] - p["time"]) < 0.002]
        assert hit and hit[0]["pose_valid"]
        assert math.cos(hit[0]["yaw"] - p["yaw"]) > math.cos(math.radians(1.0))
