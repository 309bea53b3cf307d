"""The confirmation clip: a tag's channel as a receiver would sound, and its spectrogram.

Biologists trust their ears (docs/field.md, "When the tracker is wrong"): a
VHF tracking receiver in CW/SSB mode beats the carrier with its BFO, so a
collar's pulse is heard as a short beep at the tone offset. ``channel_audio``
does the same to IQ (an upper-sideband receiver: the carrier lands at
``tone_hz``, ``bandwidth_hz`` around it are kept, at ``audio_rate``) and
scales it to 16-bit PCM with a fixed gain referred to the channel's noise, so a weak tag is quiet and a strong
one loud, as on a receiver with its gain set. ``write_wav`` writes it (a
temporary name, then renamed); ``channel_spectrogram`` / ``plot_clip`` draw
the channel's spectrogram around the carrier (matplotlib, Agg).

Pure numpy (no GNU Radio): the IQ comes from a recording (SigMF) or any
complex baseband at ``samp_rate`` centred on ``center_freq``.
"""
from __future__ import annotations

import math
import os
import wave

import numpy as np

AUDIO_RATE = 8000
TONE_HZ = 1000.0
BANDWIDTH_HZ = 3000.0
NOISE_HEADROOM_DB = 30.0     # the channel's noise sits this far below full scale


def channel_audio(iq, samp_rate, center_freq, carrier_hz, tone_hz=TONE_HZ,
                  bandwidth_hz=BANDWIDTH_HZ, audio_rate=AUDIO_RATE):
    """int16 audio (``audio_rate`` S/s) of the channel at ``carrier_hz`` (module docstring).

    An upper-sideband receiver with its BFO ``tone_hz`` below the carrier:
    the spectrum (one FFT of the clip) from ``tone_hz - bandwidth_hz / 2``
    (at least 50 Hz) to ``tone_hz + bandwidth_hz / 2`` above the BFO is kept
    and brought back to ``audio_rate`` samples (an ideal band-pass and
    resampler in one), and its real part is the audio.
    """
    for name, value in (("samp_rate", samp_rate), ("audio_rate", audio_rate),
                        ("bandwidth_hz", bandwidth_hz), ("tone_hz", tone_hz)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"clip: {name} must be > 0, got {value!r}")
    hi = tone_hz + bandwidth_hz / 2
    if hi >= audio_rate / 2:
        raise ValueError(f"clip: tone_hz + bandwidth_hz / 2 = {hi:g} Hz must be below half "
                         f"the audio rate ({audio_rate / 2:g} Hz)")
    bfo = float(carrier_hz) - float(center_freq) - tone_hz
    if abs(bfo) + hi > samp_rate / 2:
        raise ValueError(f"clip: carrier {carrier_hz / 1e6:.4f} MHz is outside the recording's "
                         f"band ({center_freq / 1e6:.4f} MHz +- {samp_rate / 2e3:.0f} kHz)")
    iq = np.asarray(iq, dtype=np.complex64)
    if iq.size < 16:
        raise ValueError(f"clip: {iq.size} samples are too few")
    spec = np.fft.fft(iq)
    freqs = np.fft.fftfreq(iq.size, 1.0 / samp_rate) - bfo       # relative to the BFO
    band = (freqs >= max(50.0, tone_hz - bandwidth_hz / 2)) & (freqs <= hi)
    n_out = max(2, int(round(iq.size * audio_rate / samp_rate)))
    out = np.zeros(n_out, dtype=np.complex128)
    bins = np.round(freqs[band] * n_out / audio_rate).astype(int) % n_out
    np.add.at(out, bins, spec[band])
    audio = np.fft.ifft(out).real * (n_out / iq.size)
    noise = float(np.median(np.abs(audio))) / 0.6745               # robust sigma
    gain = 10.0 ** (-NOISE_HEADROOM_DB / 20.0) * 32767.0 / max(noise, 1e-12)
    return np.clip(np.round(audio * gain), -32767, 32767).astype(np.int16)


def write_wav(path, audio, audio_rate=AUDIO_RATE):
    """Mono 16-bit WAV, written under a temporary name and renamed."""
    tmp = path + ".tmp"
    with wave.open(tmp, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(audio_rate))
        w.writeframes(np.asarray(audio, dtype="<i2").tobytes())
    os.replace(tmp, path)
    return path


def channel_spectrogram(iq, samp_rate, center_freq, carrier_hz, span_hz=6000.0, fft_size=None):
    """(times_s, freqs_hz relative to the carrier, power_db[time, freq]) around the carrier."""
    fft_size = fft_size or int(2 ** round(math.log2(max(64.0, samp_rate * 0.01))))  # ~10 ms
    iq = np.asarray(iq, dtype=np.complex64)
    frames = iq.size // fft_size
    if frames < 2:
        raise ValueError(f"clip: {iq.size} samples are too few for a spectrogram")
    x = iq[:frames * fft_size].reshape(frames, fft_size) * np.hanning(fft_size)
    spec = np.fft.fftshift(np.fft.fft(x, axis=1), axes=1)
    freqs = (np.arange(fft_size) - fft_size // 2) * samp_rate / fft_size + center_freq - carrier_hz
    keep = np.abs(freqs) <= span_hz / 2
    power = 10.0 * np.log10(np.maximum(np.abs(spec[:, keep]) ** 2, 1e-30))
    times = (np.arange(frames) + 0.5) * fft_size / samp_rate
    return times, freqs[keep], power


def plot_clip(times, freqs, power, path, title):
    """PNG of the spectrogram (time across, offset from the carrier up), renamed into place."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 3.2))
    floor = float(np.median(power))
    mesh = ax.pcolormesh(times, freqs / 1e3, power.T, shading="nearest", cmap="viridis",
                         vmin=floor - 5.0, vmax=floor + 35.0)
    fig.colorbar(mesh, ax=ax, label="dB")
    ax.set_xlabel("time in the clip (s)")
    ax.set_ylabel("offset from the carrier (kHz)")
    ax.set_title(title)
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)
    return path
