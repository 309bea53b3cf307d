"""One flight record (docs/field.md "The flight record"): one folder per flight,
valid at every instant, written by one core (recordings/flight_record.py) for
the live flowgraph's block, the IQ-level mission and the replay; an IQ-level
mission's record replays with `gyrocopter replay` like a flight."""
import json
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pmt
import pytest
from gnuradio import blocks, gr

from gnuradio.gyrocopter.core.jsonlines import read_json_lines
from gnuradio.gyrocopter.flight_record_block import flight_record
from gnuradio.gyrocopter.pmtdict import to_pmt
from gnuradio.gyrocopter.recordings.flight_record import FlightRecord, new_flight_dir, \
    read_flight_record, record_paths

CLI = [sys.executable, "-m", "gnuradio.gyrocopter.cli.main"]


def test_a_record_is_valid_while_open_and_says_when_it_closed(tmp_path):
    rec = FlightRecord(str(tmp_path / "f"), config={"speed": 10.0, "area": (0, 1, 2, 3)})
    meta, streams, issues = read_flight_record(rec.directory)
    assert meta["complete"] is False and meta["config"]["area"] == [0, 1, 2, 3]
    assert meta["version"] and meta["started_utc"].endswith("Z")
    assert any("incomplete" in i for i in issues)
    for k in range(5):
        rec.write("pulses", {"tag": k % 2, "time": float(k), "rssi_db": -90.0 + k})
    rec.write("commander", {"state": "engaged", "mode": "GUIDED"})
    # what is written is on disk at once, before the record is closed
    assert [p["time"] for p in read_json_lines(rec.paths["pulses"])] == [0, 1, 2, 3, 4]
    rec.close()
    meta, streams, issues = read_flight_record(rec.directory)
    assert meta["complete"] is True and meta["ended_utc"] and not issues
    assert meta["counts"]["pulses"] == 5 and meta["counts"]["commander"] == 1
    assert streams["commander"] == [{"state": "engaged", "mode": "GUIDED"}]
    assert "flight record closed (complete)" in open(rec.paths["log"]).read()
    with pytest.raises(FileExistsError, match="flight.json"):
        FlightRecord(rec.directory)


def test_the_live_folder_is_new_per_flight_under_an_absolute_base(tmp_path):
    a = new_flight_dir(str(tmp_path), epoch=1797318946.0)
    b = new_flight_dir(str(tmp_path), epoch=1797318946.0)
    assert a == str(tmp_path / "flights" / "20261215T071546Z")
    assert b == a + "-2" and os.path.isdir(b)
    with pytest.raises(ValueError, match="base_dir"):
        new_flight_dir("relative/place")


WRITE_ERROR_CHILD = textwrap.dedent("""
    import resource, sys
    from gnuradio.gyrocopter.recordings.flight_record import FlightRecord
    resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
    rec = FlightRecord(sys.argv[1], config={"x": 1})
    n = sum(rec.write("pulses", {"i": i, "pad": "x" * 100}) for i in range(2000))
    rec.write("estimates", {"tag": 0})
    rec.close()
    print(n)
""")


def test_a_write_error_is_noted_the_flight_goes_on_and_the_record_stays_readable(tmp_path):
    out = str(tmp_path / "f")
    proc = subprocess.run([sys.executable, "-c", WRITE_ERROR_CHILD, out], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    written = int(proc.stdout.strip())
    assert 0 < written < 2000                    # the pulses stream stopped at the limit
    meta, streams, issues = read_flight_record(out)
    assert meta["complete"] is False
    assert any("pulses.jsonl" in e and "File too large" in e for e in meta["errors"])
    assert len(streams["pulses"]) == written     # every line before the error is whole
    assert streams["estimates"] == [{"tag": 0}]  # the other streams went on


def test_the_block_records_messages_and_iq_in_a_new_flight_folder(tmp_path):
    fs = 100e3
    tb = gr.top_block()
    src = blocks.vector_source_c(np.ones(1000, np.complex64).tolist(), True)   # endless
    rec = flight_record(fs, 150e6, tag_freqs=[150.01e6], base_dir=str(tmp_path),
                        config={"speed": 8.0}, origin=(47.0, 8.0, 500.0), write_tlog=True,
                        start_epoch=1797318946.0, datatype="cf32_le")
    tb.connect(src, rec)
    tb.start()
    rec.to_basic_block()._post(pmt.intern("pulses"), to_pmt({"tag": 0, "time": 0.5}))
    rec.to_basic_block()._post(pmt.intern("pulses"), pmt.intern("not a dict"))
    rec.to_basic_block()._post(pmt.intern("setpoints"), to_pmt({"time": 0.5, "vx": 1.0}))
    for k in range(20):
        rec.to_basic_block()._post(pmt.intern("pose"), to_pmt(
            {"time": 0.05 * k, "x": 1.0 * k, "y": 0.0, "z": 30.0, "yaw": 0.0, "vx": 10.0}))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (
            rec.record.n_poses == 20 and rec.record.counts["setpoints"] == 1
            and rec.n_dropped == 1 and rec.writer is not None and rec.writer.n_written > fs):
        time.sleep(0.02)
    tb.stop()
    tb.wait()
    folder = rec.directory
    assert os.path.dirname(folder) == str(tmp_path / "flights")
    meta, streams, _ = read_flight_record(folder)
    assert meta["complete"] is True and meta["iq"] is True
    assert meta["config"]["speed"] == 8.0 and meta["config"]["flight_record"]["samp_rate"] == fs
    assert streams["pulses"] == [{"tag": 0, "time": 0.5}] and rec.n_dropped == 1
    assert streams["setpoints"] == [{"time": 0.5, "vx": 1.0}]
    from gnuradio.gyrocopter.recordings.recording import open_recording
    r = open_recording(folder)
    assert r.n_samples > fs and r.tlog_path == record_paths(folder)["tlog"]
    assert not any("cut short" in i for i in r.issues)
    from gnuradio.gyrocopter.recordings.tlog_io import tlog_poses
    poses = tlog_poses(r.tlog_path, origin=(47.0, 8.0, 500.0), start_time=1797318946.0)
    assert len(poses) == 20
    assert [p["x"] for p in poses] == pytest.approx(list(range(20)), abs=0.02)
    assert poses[-1]["time"] == pytest.approx(0.95, abs=1e-3)


@pytest.fixture(scope="module")
def mission_record(tmp_path_factory):
    out = tmp_path_factory.mktemp("mission") / "m"
    proc = subprocess.run([*CLI, "mission", "--fidelity", "iq", "--max-time", "40",
                           "--particles", "2000", "-o", str(out), "--no-map", "--quiet"],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return out


def test_an_iq_mission_writes_its_flight_record(mission_record):
    meta, streams, issues = read_flight_record(str(mission_record))
    assert meta["complete"] is True and not issues
    assert meta["config"]["mission"]["engine"] == "iq"
    assert meta["config"]["mission"]["scenario"]["tags"]
    assert meta["notes"]["summary"]["mission_time_s"] == pytest.approx(40.0, abs=1.0)
    assert len(streams["pulses"]) > 20 and streams["estimates"] and streams["setpoints"]
    # each tag's characterization (docs/detector.md "Tags characterized in flight")
    from gnuradio.gyrocopter.core.messages import classify, validate_tag_state
    states = streams["tag_states"]
    assert len(states) > 10 and all(classify(s) == "tag_state" for s in states)
    for s in states:
        validate_tag_state(s)
    assert {s["tag"] for s in states} <= {p["tag"] for p in streams["pulses"]}
    assert any(s["locked"] and abs(s["period_s"] - 1.0) < 0.01 for s in states)
    names = set(os.listdir(mission_record))
    assert {"flight.json", "flight.log", "recording.sigmf-meta", "recording.sigmf-data",
            "recording.tlog", "pulses.jsonl", "estimates.jsonl", "setpoints.jsonl",
            "tag_states.jsonl", "mission.json"} <= names
    with open(mission_record / "recording.sigmf-meta") as f:
        assert json.load(f)["global"]["gyrocopter:recording_complete"] is True


def test_an_iq_mission_record_holds_each_tags_first_detection_clip(mission_record):
    """The clip of each tag's first detection (docs/field.md "The flight record"),
    cut from the detector's channel output: from 1 s before the tag's first pulse
    (or the channel's start), 5 s; its loudest 20 ms is a pulse of that tag."""
    import wave
    from gnuradio.gyrocopter.analysis.clip import AUDIO_RATE
    meta, streams, _ = read_flight_record(str(mission_record))
    pulses = streams["pulses"]
    heard = sorted({p["tag"] for p in pulses})
    clips = {c["tag"]: c for c in streams["clips"]}
    assert sorted(clips) == heard and meta["counts"]["clips"] == len(heard) >= 3
    for tag, c in clips.items():
        times = sorted(p["time"] for p in pulses if p["tag"] == tag)
        assert c["first_pulse_time"] == times[0]
        assert c["start_time"] == pytest.approx(max(0.0, times[0] - 1.0), abs=0.01)
        assert c["seconds"] == pytest.approx(5.0 - max(0.0, 1.0 - times[0]), abs=0.01)
        with wave.open(str(mission_record / c["wav"])) as w:
            audio = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").astype(float)
        frame = AUDIO_RATE // 50
        energy = [np.sum(audio[i:i + frame] ** 2) for i in range(0, audio.size - frame, frame // 2)]
        loudest = c["start_time"] + np.argmax(energy) * (frame // 2) / AUDIO_RATE + 0.01
        assert min(abs(loudest - t) for t in times) < 0.03, (tag, loudest, times[:6])
        assert (mission_record / c["png"]).stat().st_size > 1000


def test_an_iq_mission_record_replays_like_a_flight(mission_record, tmp_path):
    out = tmp_path / "replay"
    proc = subprocess.run([*CLI, "replay", str(mission_record), "-o", str(out), "--quiet",
                           "--no-map", "--json"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["complete"] is True and summary["telemetry"]["poses"] > 300
    assert summary["pulses_with_pose"] == summary["pulses"]
    _, mission, _ = read_flight_record(str(mission_record))
    _, replayed, _ = read_flight_record(str(out))      # the replay's folder: the same writer
    # the same pulses from the recorded IQ: ci16 quantization moves a pulse's
    # interpolated time by a microsecond or so, never by a pulse
    a = sorted((p["time"], p["tag"]) for p in mission["pulses"])
    b = sorted((p["time"], p["tag"]) for p in replayed["pulses"])
    assert len(a) == len(b) > 20
    assert [t for _, t in a] == [t for _, t in b]
    assert np.abs(np.array([t for t, _ in a]) - [t for t, _ in b]).max() < 1e-4
    # the same pulses give the same tag states (docs/detector.md "Tags
    # characterized in flight"): as many, and each tag's last one alike
    assert len(replayed["tag_states"]) == len(mission["tag_states"]) > 10

    def last(states):
        return {s["tag"]: s for s in states}
    for tag, s in last(mission["tag_states"]).items():
        r = last(replayed["tag_states"])[tag]
        assert r["pulses"] == s["pulses"] and r["rate_period_s"] == s["rate_period_s"]
        assert abs(r["period_s"] - s["period_s"]) < 1e-4
        assert abs(r["carrier_hz"] - s["carrier_hz"]) < 5.0
    # the replay's record keeps each tag's first-detection clip as the flight's did:
    # the same tags, first pulses and windows, and the clip sounds the same channel
    # (ci16 quantization aside: the two WAVs correlate above 0.99)
    import wave
    flown = {c["tag"]: c for c in mission["clips"]}
    again = {c["tag"]: c for c in replayed["clips"]}
    assert sorted(again) == sorted(flown) and len(again) >= 3
    for tag, c in flown.items():
        r = again[tag]
        assert r["first_pulse_time"] == pytest.approx(c["first_pulse_time"], abs=1e-4)
        assert r["start_time"] == pytest.approx(c["start_time"], abs=1e-3)
        assert r["seconds"] == pytest.approx(c["seconds"], abs=1e-3)
        audio = []
        for folder, clip in ((mission_record, c), (out, r)):
            with wave.open(str(folder / clip["wav"])) as w:
                audio.append(np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
                             .astype(float))
        n = min(a.size for a in audio)
        assert abs(audio[0].size - audio[1].size) <= 2
        assert np.corrcoef(audio[0][:n], audio[1][:n])[0, 1] > 0.99, tag
        assert (out / r["png"]).stat().st_size > 1000
