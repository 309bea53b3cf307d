"""Confirmation clips (analysis/clip.py, `gyrocopter clip`): the tag's pulse is
heard as a 1 kHz beep at its time, another tag's channel is not, and the CLI
writes a WAV and a spectrogram per tag from a recording's first detections."""
import csv
import json
import wave

import numpy as np
import pytest

from gnuradio.gyrocopter.analysis.clip import AUDIO_RATE, channel_audio, channel_spectrogram
from gnuradio.gyrocopter.cli.main import main
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.sim.recording import generate_recording

FS, FC = 250e3, 150.1e6


def window_rms(audio, t0, t1):
    a = audio[int(t0 * AUDIO_RATE):int(t1 * AUDIO_RATE)].astype(float)
    return float(np.sqrt(np.mean(a ** 2)))


def test_the_tags_pulse_is_a_1khz_beep_and_the_neighbour_is_silent():
    rng = np.random.default_rng(3)
    n = int(1.0 * FS)
    t = np.arange(n) / FS
    iq = ((rng.standard_normal(n) + 1j * rng.standard_normal(n)) * 1e-3).astype(np.complex64)
    mine, other = 150.05e6, 150.08e6
    on = (t > 0.30) & (t < 0.32)                       # this tag's 20 ms pulse
    iq[on] += 0.01 * np.exp(2j * np.pi * (mine - FC) * t[on])
    on2 = (t > 0.60) & (t < 0.62)                      # the neighbour's, 30 kHz away
    iq[on2] += 0.05 * np.exp(2j * np.pi * (other - FC) * t[on2])
    audio = channel_audio(iq, FS, FC, mine)
    assert audio.dtype == np.int16 and audio.size == AUDIO_RATE
    noise = window_rms(audio, 0.0, 0.25)
    assert window_rms(audio, 0.302, 0.318) > 10 * noise          # heard
    assert window_rms(audio, 0.602, 0.618) < 2 * noise           # not heard
    seg = audio[int(0.302 * AUDIO_RATE):int(0.318 * AUDIO_RATE)].astype(float)
    peak_hz = np.argmax(np.abs(np.fft.rfft(seg * np.hanning(seg.size)))) * AUDIO_RATE / seg.size
    assert peak_hz == pytest.approx(1000.0, abs=AUDIO_RATE / seg.size)
    times, freqs, power = channel_spectrogram(iq, FS, FC, mine)
    k = np.argmax(power.max(axis=1))
    assert 0.29 < times[k] < 0.33 and abs(freqs[np.argmax(power[k])]) < 200.0
    with pytest.raises(ValueError, match="outside the recording's band"):
        channel_audio(iq, FS, FC, 150.5e6)


def test_cli_clips_each_tags_first_detection(tmp_path, capsys):
    rec = tmp_path / "rec"
    generate_recording(default_scenario(), str(rec), duration_s=4.0)
    pulses = rec / "pulses.csv"
    with open(pulses, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["detected"] == "True"]
    first = {}
    for r in rows:
        tag, t = int(r["tag"]), float(r["time"])
        first[tag] = min(first.get(tag, t), t)
    out = tmp_path / "clips"
    assert main(["clip", str(rec), "--pulses", str(pulses), "--duration", "2", "-o", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert sorted(c["tag"] for c in summary["clips"]) == sorted(first)
    for c in summary["clips"]:
        with wave.open(c["wav"]) as w:
            assert (w.getnchannels(), w.getsampwidth(), w.getframerate()) == (1, 2, AUDIO_RATE)
            audio = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
        # the loudest 20 ms of the clip is the first detected pulse (1 s in)
        frame = AUDIO_RATE // 50
        energy = [np.sum(audio[i:i + frame].astype(float) ** 2)
                  for i in range(0, audio.size - frame, frame // 2)]
        loudest = np.argmax(energy) * (frame // 2) / AUDIO_RATE + c["start_s"]
        heard = [float(r["time"]) for r in rows if int(r["tag"]) == c["tag"]]
        assert min(abs(loudest - h) for h in heard) < 0.03, (c["tag"], loudest)
        assert c["start_s"] == pytest.approx(max(0.0, first[c["tag"]] - 1.0), abs=1e-3)
    assert (out / "clips.json").exists()
    # nothing overwritten without --force; a clip past the end is one line, status 2
    assert main(["clip", str(rec), "--pulses", str(pulses), "-o", str(out)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    assert main(["clip", str(rec), "--tag", "0", "--at", "99", "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "past the recording's end" in err and len(err.splitlines()) == 1
