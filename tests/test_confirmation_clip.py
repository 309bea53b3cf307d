"""The confirmation clip in flight (docs/detector.md "Channel IQ", docs/web_map.md
"Confirmation clip", docs/field.md "The flight record"): the pulse detector's
channel_iq output heard as a receiver would (the tag's pulse a 1 kHz beep at
its time, the neighbour's channel silent), kept by analysis.channel_clips
(malformed chunks refused naming the key, a restarted stream starting the
history again), served to the page (/clip/<tag>.wav and .png, a Listen
button in headless chromium) and, for each tag's first detection, saved in
the flight record (clips/, clips.jsonl)."""
import io
import json
import os
import sys
import urllib.error
import urllib.request
import wave

import numpy as np
import pmt
import pytest

from gnuradio.gyrocopter.analysis.channel_clips import ChannelHistory, FirstDetectionClips, \
    check_channel_iq
from gnuradio.gyrocopter.analysis.clip import AUDIO_RATE
from gnuradio.gyrocopter.recordings.flight_record import FlightRecord, read_flight_record, \
    record_paths

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_web_map import _chrome, wait_for  # noqa: E402

FS, FC = 250e3, 150.05e6
TAGS = [150.02e6, 150.08e6]
PULSES = (1.20, 2.20, 3.20)          # tag 0's 18 ms pulses (receiver s)
NEIGHBOUR = (1.70,)                  # tag 1's, 60 kHz away
ORIGIN = (-35.0, 149.0, 600.0)


def listen_to(driver, tag, n_options):
    """Choose ``tag`` on the page's clip controls (``n_options`` tags listed), press
    Listen, wait for the spectrogram and the audio; the audio's duration (s)."""
    wait_for(driver, "return !document.getElementById('op-clip').hidden && "
             f"document.querySelectorAll('#op-clip-tag option').length === {int(n_options)}",
             what="the clip controls")
    driver.execute_script(f"document.getElementById('op-clip-tag').value = '{int(tag)}';")
    driver.find_element("id", "op-listen").click()
    wait_for(driver, "var i = document.getElementById('op-clip-img');"
             "return !i.hidden && i.complete && i.naturalWidth > 100",
             what="the spectrogram shown")
    wait_for(driver, "return document.getElementById('op-clip-audio').readyState >= 1",
             what="the audio loaded")
    return driver.execute_script("return document.getElementById('op-clip-audio').duration")


def synthetic_iq(seconds=4.5, seed=5):
    rng = np.random.default_rng(seed)
    n = int(seconds * FS)
    t = np.arange(n) / FS
    iq = ((rng.standard_normal(n) + 1j * rng.standard_normal(n)) * 0.003).astype(np.complex64)
    for tag, times, amp in ((0, PULSES, 0.02), (1, NEIGHBOUR, 0.05)):
        for t0 in times:
            on = (t >= t0) & (t < t0 + 0.018)
            iq[on] += amp * np.exp(2j * np.pi * (TAGS[tag] - FC + 150.0) * t[on])
    return iq


@pytest.fixture(scope="module")
def detector_output():
    """The C++ pulse detector on synthetic IQ: its pulses and channel_iq messages."""
    from gnuradio import blocks, gr
    from gnuradio import gyrocopter
    from gnuradio.gyrocopter.pmtdict import from_pmt
    det = gyrocopter.pulse_detector(FS, FC, TAGS)
    chunks, pulses = blocks.message_debug(), blocks.message_debug()
    tb = gr.top_block()
    tb.connect(blocks.vector_source_c(synthetic_iq().tolist(), False), det)
    tb.msg_connect(det, "channel_iq", chunks, "store")
    tb.msg_connect(det, "pulses", pulses, "store")
    tb.run()
    return ([from_pmt(chunks.get_message(i)) for i in range(chunks.num_messages())],
            [from_pmt(pulses.get_message(i)) for i in range(pulses.num_messages())],
            det.channel_rate())


def window_rms(audio, start_s, t0, t1):
    a = audio[int((t0 - start_s) * AUDIO_RATE):int((t1 - start_s) * AUDIO_RATE)].astype(float)
    return float(np.sqrt(np.mean(a ** 2)))


def beep_hz(audio, start_s, t0, t1):
    seg = audio[int((t0 - start_s) * AUDIO_RATE):int((t1 - start_s) * AUDIO_RATE)].astype(float)
    return np.argmax(np.abs(np.fft.rfft(seg * np.hanning(seg.size)))) * AUDIO_RATE / seg.size


def loudest_s(audio, start_s, frame_s=0.02):
    frame = int(frame_s * AUDIO_RATE)
    energy = [np.sum(audio[i:i + frame].astype(float) ** 2)
              for i in range(0, audio.size - frame, frame // 2)]
    return start_s + np.argmax(energy) * (frame // 2) / AUDIO_RATE + frame_s / 2


def test_the_detectors_channel_sounds_the_tags_pulses_and_not_the_neighbours(detector_output):
    chunks, pulses, rate = detector_output
    assert {c["tag"] for c in chunks} == {0, 1}
    assert all(c["rate"] == rate and c["iq"].dtype == np.complex64 for c in chunks)
    # half a second a chunk, each following the last
    mine = [c for c in chunks if c["tag"] == 0]
    assert all(abs(b["time"] - (a["time"] + a["iq"].size / rate)) < 1e-6
               for a, b in zip(mine, mine[1:]))
    assert np.median([c["iq"].size / rate for c in mine]) == pytest.approx(0.5, abs=0.06)
    history = ChannelHistory()
    for c in chunks:
        history.add(c)
    clip = history.clip(0, seconds=3.5, start=0.3)
    audio = clip.audio()
    assert audio.dtype == np.int16 and audio.size == pytest.approx(3.5 * AUDIO_RATE, abs=2)
    noise = window_rms(audio, clip.start_s, 0.4, 1.1)
    for t0 in PULSES:                                  # heard, at its time, as a 1 kHz beep
        assert window_rms(audio, clip.start_s, t0 + 0.003, t0 + 0.015) > 10 * noise
        # (+150 Hz off the nominal carrier: the receiver hears 1150 Hz)
        assert beep_hz(audio, clip.start_s, t0 - 0.01, t0 + 0.03) == pytest.approx(1150.0, abs=60)
    assert min(abs(loudest_s(audio, clip.start_s) - t - 0.009) for t in PULSES) < 0.015
    # the neighbour 60 kHz away is not in this channel, and is in its own
    assert window_rms(audio, clip.start_s, 1.703, 1.715) < 2 * noise
    other = history.clip(1, seconds=3.5, start=0.3)
    a1 = other.audio()
    assert window_rms(a1, other.start_s, 1.703, 1.715) > 10 * window_rms(a1, other.start_s,
                                                                         0.4, 1.1)
    # the detector heard the same pulses
    assert sorted(round(p["time"], 1) for p in pulses if p["tag"] == 0) == list(PULSES)
    times, freqs, power = clip.spectrogram()
    k = int(np.argmax(power.max(axis=1)))
    assert min(abs(times[k] - t - 0.009) for t in PULSES) < 0.02
    assert abs(freqs[np.argmax(power[k])] - 150.0) < 200.0


def chunk(tag=0, t=0.0, n=4000, rate=8000.0, offset=0.0, value=1.0):
    return {"tag": tag, "time": t, "rate": rate, "carrier_offset_hz": offset,
            "iq": np.full(n, value, dtype=np.complex64)}


@pytest.mark.parametrize("bad, says", [
    ({k: v for k, v in chunk().items() if k != "iq"}, "missing key 'iq'"),
    (dict(chunk(), tag=64), "key 'tag'"), (dict(chunk(), tag=True), "key 'tag'"),
    (dict(chunk(), time=float("nan")), "key 'time'"), (dict(chunk(), rate=0.0), "key 'rate'"),
    (dict(chunk(), carrier_offset_hz=5000.0), "key 'carrier_offset_hz'"),
    (dict(chunk(), iq=np.ones(10)), "key 'iq'"),
    (dict(chunk(), iq=np.zeros(0, dtype=np.complex64)), "key 'iq'"), ("iq", "expected a dict")])
def test_a_malformed_channel_chunk_is_refused_naming_the_key(bad, says):
    history = ChannelHistory()
    with pytest.raises(ValueError, match=says):
        history.add(bad)
    assert history.tags() == []


def test_the_history_keeps_the_last_seconds_fills_gaps_and_restarts_on_a_jump():
    h = ChannelHistory(seconds=2.0)
    for k in range(8):                                   # 4 s in half-second chunks
        h.add(chunk(t=0.5 * k, value=k + 1))
    assert h.span(0) == pytest.approx((1.5, 4.0))      # the last 2 s kept, in whole chunks
    clip = h.clip(0, seconds=1.0)
    assert clip.start_s == pytest.approx(3.0) and clip.iq.size == 8000
    assert set(np.unique(clip.iq.real)) == {7.0, 8.0}
    h.add(chunk(t=4.25, value=9))                        # a 0.25 s gap: zeros in a clip
    gap = h.clip(0, seconds=1.0, start=3.75)
    assert np.all(gap.iq[2000:4000] == 0) and np.all(gap.iq[4000:] == 9)
    h.add(chunk(t=100.0, value=5))                       # a jump: the stream restarted
    assert h.n_restarts == 1 and h.span(0) == pytest.approx((100.0, 100.5))
    h.add(chunk(t=100.5, rate=16000.0, n=8000))          # another rate: restarted too
    assert h.n_restarts == 2
    assert h.clip(1) is None and h.clip(0, seconds=0.1) is None


def test_a_first_detection_clip_waits_until_the_channel_covers_it():
    h = ChannelHistory(seconds=10.0)
    first = FirstDetectionClips(h, lead_s=1.0, duration_s=3.0)
    h.add(chunk(t=0.0, n=8000))                          # 0..1 s
    first.pulse(0, 2.5)
    first.pulse(0, 2.0)                                  # an earlier one (fold order): first
    assert first.ready() == []
    for k in range(1, 4):                                # up to 4 s: 1..4 covered
        h.add(chunk(t=float(k), n=8000))
    (clip, t), = first.ready()
    assert t == 2.0 and clip.start_s == pytest.approx(1.0) and clip.seconds == pytest.approx(3.0)
    first.pulse(0, 3.0)
    assert first.ready() == [] and first.flush() == []   # once per tag
    first.pulse(1, 3.9)                                  # the flight ends before it is covered
    h.add(chunk(tag=1, t=3.0, n=8000))
    (clip, _), = first.flush()
    assert clip.tag == 1 and clip.start_s == pytest.approx(3.0) and clip.seconds == 1.0
    with pytest.raises(ValueError, match="lead_s"):
        FirstDetectionClips(h, lead_s=4.0, duration_s=3.0)


def test_the_flight_record_block_saves_each_tags_first_detection(tmp_path, detector_output):
    from gnuradio.gyrocopter.flight_record_block import flight_record
    from gnuradio.gyrocopter.pmtdict import to_pmt
    chunks, pulses, _ = detector_output
    rec = flight_record(FS, FC, tag_freqs=TAGS, folder=str(tmp_path / "f"), record_iq=False,
                        tag_names=["possum", "quoll"])
    rec._on_channel_iq(to_pmt({"tag": 0, "time": 0.0}))            # malformed: dropped
    assert rec.n_bad_channel_iq == 1
    for p in sorted(pulses, key=lambda p: p["time"]):
        rec._on_pulses(to_pmt(p))
    for c in chunks:
        rec._on_channel_iq(to_pmt(c))
    rec.stop()
    meta, streams, issues = read_flight_record(tmp_path / "f")
    assert not issues and meta["counts"]["clips"] == 2
    by_tag = {c["tag"]: c for c in streams["clips"]}
    first = {k: min(p["time"] for p in pulses if p["tag"] == k) for k in (0, 1)}
    for tag, name in ((0, "possum"), (1, "quoll")):
        c = by_tag[tag]
        assert c["name"] == name and c["first_pulse_time"] == first[tag]
        assert c["start_time"] == pytest.approx(first[tag] - 1.0, abs=1e-3)
        with wave.open(os.path.join(tmp_path / "f", c["wav"])) as w:
            assert (w.getnchannels(), w.getsampwidth(), w.getframerate()) == (1, 2, AUDIO_RATE)
            audio = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
        # the clip's loudest 20 ms is a pulse of the tag (its first, 1 s in)
        heard = [p["time"] for p in pulses if p["tag"] == tag]
        assert min(abs(loudest_s(audio, c["start_time"]) - h - 0.009) for h in heard) < 0.02
        with open(os.path.join(tmp_path / "f", c["png"]), "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert sorted(os.listdir(record_paths(tmp_path / "f")["clip_dir"])) == sorted(
        os.path.basename(c[k]) for c in streams["clips"] for k in ("wav", "png"))
    log = open(record_paths(tmp_path / "f")["log"]).read()
    assert "clip of possum's first detection: clips/tag0_" in log


def test_a_record_without_the_clips_stream_ignores_the_channel(tmp_path, detector_output):
    from gnuradio.gyrocopter.flight_record_block import flight_record_messages
    from gnuradio.gyrocopter.pmtdict import to_pmt
    record = FlightRecord(tmp_path / "r", streams=("pulses",))
    rec = flight_record_messages(record)
    rec._on_channel_iq(to_pmt(detector_output[0][0]))
    assert rec.first_clips is None and rec.n_bad_channel_iq == 0
    history = ChannelHistory()
    history.add(detector_output[0][0])
    assert not record.write_clip(history.clip(0), "possum", 0.2)
    record.close()
    assert not os.path.exists(record_paths(tmp_path / "r")["clip_dir"])


# -- the page --------------------------------------------------------------------------------

def get(url):
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.headers.get("Content-Type"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type"), e.read()


@pytest.fixture
def page(detector_output):
    from gnuradio.gyrocopter.pmtdict import to_pmt
    from gnuradio.gyrocopter.web_map_block import web_map
    # a third tag the detector does not listen to: no channel audio
    wm = web_map(*ORIGIN, port=0, tag_names=["possum", "quoll", "wombat"],
                 tag_freqs=TAGS + [150.11e6])
    wm.start()
    try:
        yield wm, lambda: [wm._on_channel_iq(to_pmt(c)) for c in detector_output[0]]
    finally:
        wm.stop()
        wm.close()


def test_the_page_serves_the_last_seconds_of_a_tags_channel(page, detector_output):
    wm, feed_channels = page
    status, _, body = get(wm.url + "clip/0.wav")
    assert status == 404 and b"no channel audio of tag 0 yet" in body
    assert json.loads(get(wm.url + "status")[2])["clips_enabled"] is True
    feed_channels()
    wm._on_channel_iq(to_pmt_bad())
    assert wm.n_bad_channel_iq == 1
    status, ctype, body = get(wm.url + "clip/0.wav")
    assert status == 200 and ctype == "audio/wav"
    with wave.open(io.BytesIO(body)) as w:
        audio = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
    first, last = wm.clip_history.span(0)
    start = max(first, last - 5.0)                   # the last 5 s, or all there is
    assert audio.size == pytest.approx((last - start) * AUDIO_RATE, abs=2)
    noise = window_rms(audio, start, 0.4, 1.1)
    for t0 in PULSES:
        assert window_rms(audio, start, t0 + 0.003, t0 + 0.015) > 10 * noise
    status, ctype, png = get(wm.url + "clip/0.png")
    assert status == 200 and ctype == "image/png" and png[:4] == b"\x89PNG"
    assert get(wm.url + "clip/5.wav")[0] == 404 and get(wm.url + "clip/x.wav")[0] == 404


def to_pmt_bad():
    return pmt.to_pmt({"tag": 0})          # not a channel chunk


def test_listen_plays_the_clip_and_shows_its_spectrogram_in_headless_chromium(page):
    wm, feed_channels = page
    feed_channels()
    driver = _chrome()
    try:
        driver.get(wm.url)
        duration = listen_to(driver, tag=1, n_options=3)
        first, last = wm.clip_history.span(1)
        assert duration == pytest.approx(min(5.0, last - first), abs=0.01)    # the whole clip
        src = driver.execute_script("return document.getElementById('op-clip-audio').src")
        assert "/clip/1.wav" in src
        assert driver.find_element("id", "op-clip-text").text == \
            "quoll: the last seconds of its channel"
        # a tag without channel audio: said so, no picture
        driver.execute_script("document.getElementById('op-clip-tag').value = '2';")
        driver.find_element("id", "op-listen").click()
        wait_for(driver, "return document.getElementById('op-clip-text').textContent === "
                 "'wombat: no channel audio yet' && document.getElementById('op-clip-img').hidden",
                 what="no audio yet")
    finally:
        driver.quit()


# -- the remote page: `gyrocopter monitor --web` fed over ZMQ ---------------------------------

def test_pmtwire_decodes_a_channel_chunk_as_pmtdict_does(detector_output):
    from gnuradio.gyrocopter.pmtdict import to_pmt
    from gnuradio.gyrocopter.pmtwire import decode_dict
    chunk = detector_output[0][0]
    d = decode_dict(pmt.serialize_str(to_pmt(chunk)))
    assert d["iq"].dtype == np.complex64 and np.array_equal(d["iq"], chunk["iq"])
    assert {k: d[k] for k in ("tag", "time", "rate", "carrier_offset_hz")} == \
        {k: chunk[k] for k in ("tag", "time", "rate", "carrier_offset_hz")}
    assert check_channel_iq(d)[0] == chunk["tag"]


def free_port(kind):
    import socket
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_listen_works_on_the_monitor_page_fed_over_zmq(detector_output):
    """The detector's pulses and channel_iq as a flowgraph's zeromq.pub_msg_sink
    publishes them (serialized PMT frames), read by `gyrocopter monitor --web` in
    its own process: the page's Listen plays the tag's channel and shows it."""
    import socket
    import subprocess
    import time
    import zmq
    from gnuradio.gyrocopter.pmtdict import to_pmt
    chunks, pulses, _ = detector_output
    zmq_port, web_port = free_port(socket.SOCK_STREAM), free_port(socket.SOCK_STREAM)
    pub = zmq.Context.instance().socket(zmq.PUB)
    pub.bind(f"tcp://127.0.0.1:{zmq_port}")
    url = f"http://127.0.0.1:{web_port}/"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "monitor",
         f"tcp://127.0.0.1:{zmq_port}", "--web", "--port", str(web_port), "--quiet",
         "--origin=" + ",".join(str(v) for v in ORIGIN), "--duration", "120"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    driver = None
    try:
        # until the monitor is subscribed (ZMQ drops what a PUB sends before), the
        # pulses are sent again; then every channel chunk once, in order
        deadline = time.monotonic() + 60
        while True:
            for p in pulses:
                pub.send(pmt.serialize_str(to_pmt(p)))
            try:
                state = json.loads(get(url + "status")[2])
                if {r["tag"] for r in state["tags"]} >= {0, 1}:
                    break
            except (OSError, ValueError, KeyError):
                pass
            assert time.monotonic() < deadline, "the monitor never showed the tags"
            time.sleep(0.2)
        assert state["clips_enabled"] is True
        status, _, body = get(url + "clip/0.wav")
        assert status == 404 and b"no channel audio of tag 0 yet" in body
        for c in chunks:
            pub.send(pmt.serialize_str(to_pmt(c)))
        last = max(c["time"] + c["iq"].size / c["rate"] for c in chunks if c["tag"] == 0)
        first = min(c["time"] for c in chunks if c["tag"] == 0)
        start = max(first, last - 5.0)
        deadline = time.monotonic() + 30
        while True:                   # until the monitor has read the last chunk too
            status, ctype, body = get(url + "clip/0.wav")
            if status == 200:
                with wave.open(io.BytesIO(body)) as w:
                    audio = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
                if abs(audio.size - (last - start) * AUDIO_RATE) <= 2:
                    break
            assert time.monotonic() < deadline, "the ZMQ feed's channel never arrived whole"
            time.sleep(0.1)
        assert ctype == "audio/wav"
        noise = window_rms(audio, start, 0.4, 1.1)
        for t0 in PULSES:             # the tag's pulses, heard at their times
            assert window_rms(audio, start, t0 + 0.003, t0 + 0.015) > 10 * noise
        driver = _chrome()
        driver.get(url)
        duration = listen_to(driver, tag=0, n_options=2)
        assert duration == pytest.approx(last - start, abs=0.01)
    finally:
        if driver is not None:
            driver.quit()
        pub.close()
        proc.send_signal(2)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
