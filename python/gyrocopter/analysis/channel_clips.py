"""Confirmation clips in flight, from the pulse detector's channel output.

The pulse detector's ``channel_iq`` port (docs/detector.md "Channel IQ")
hands out each tag's channel as the channeliser made it, half a second at a
time: ``{tag, time, rate, carrier_offset_hz, iq}`` (receiver time of iq[0],
channel samples/s, the tag's nominal carrier from the channel's centre).
``ChannelHistory`` keeps the last seconds of every channel; a ``Clip`` of it
sounds as a receiver in CW/SSB mode would (``analysis.clip.channel_audio``:
the carrier a 1 kHz beep) and draws its spectrogram
(``channel_spectrogram``), as WAV and PNG bytes for the operator's page
(docs/web_map.md "Confirmation clip"). ``FirstDetectionClips`` picks the
clip of each tag's first detection (from ``lead_s`` before the pulse, for
``duration_s``) once the channel has it, for the flight record
(docs/field.md "The flight record": ``clips/``, ``clips.jsonl``).

Pure numpy (no GNU Radio); thread-safe (the web server reads while the
flowgraph's handler adds).
"""
from __future__ import annotations

import collections
import dataclasses
import io
import math
import threading
import wave

import numpy as np

from .clip import AUDIO_RATE, channel_audio, channel_spectrogram

MAX_TAGS = 64
HISTORY_S = 10.0             # seconds of each channel kept
MAX_RATE = 1e6               # channel samples/s: a channel is a few kHz wide
MAX_CHUNK_S = 60.0
LEAD_S = 1.0                 # a first detection's clip starts this long before its pulse
DURATION_S = 5.0
MIN_CLIP_S = 0.2             # shorter is no clip (too few spectrogram frames to hear or see)


CHANNEL_IQ_KEYS = ("tag", "time", "rate", "carrier_offset_hz", "iq")


def is_channel_iq(msg):
    """A dict with a channel_iq message's keys (not a ``core.messages.classify`` kind:
    docs/architecture.md "Messages"); its values are checked by ``check_channel_iq``."""
    return isinstance(msg, dict) and all(k in msg for k in CHANNEL_IQ_KEYS)


def clip_bytes(history, tag, kind, name, seconds=DURATION_S):
    """The operator page's confirmation clip of ``tag``: the last ``seconds`` of its
    channel in ``history`` as WAV (``kind`` "wav") or spectrogram PNG bytes titled with
    ``name``; None before the channel holds MIN_CLIP_S. Shared by the web_map block
    and ``gyrocopter monitor --web`` (docs/web_map.md "Confirmation clip")."""
    clip = history.clip(tag, seconds)
    if clip is None:
        return None
    if kind == "wav":
        return clip.wav_bytes()
    return clip.png_bytes(f"{name}: the last {clip.seconds:.1f} s of its channel")


def check_channel_iq(msg):
    """One channel_iq message -> (tag, time, rate, carrier_offset_hz, complex64 iq);
    ValueError naming the key."""
    if not isinstance(msg, dict):
        raise ValueError(f"channel_iq: expected a dict, got {type(msg).__name__}")
    for key in ("tag", "time", "rate", "carrier_offset_hz", "iq"):
        if key not in msg:
            raise ValueError(f"channel_iq: missing key '{key}'")
    tag = msg["tag"]
    if isinstance(tag, bool) or not isinstance(tag, (int, np.integer)) or not 0 <= tag < MAX_TAGS:
        raise ValueError(f"channel_iq: key 'tag' must be a tag index 0..{MAX_TAGS - 1}, got {tag!r}")
    nums = {}
    for key in ("time", "rate", "carrier_offset_hz"):
        v = msg[key]
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not math.isfinite(v):
            raise ValueError(f"channel_iq: key '{key}' must be a finite number, got {v!r}")
        nums[key] = float(v)
    rate = nums["rate"]
    if not 0.0 < rate <= MAX_RATE:
        raise ValueError(f"channel_iq: key 'rate' must be in (0, {MAX_RATE:g}] samples/s, "
                         f"got {rate!r}")
    if abs(nums["carrier_offset_hz"]) > rate / 2:
        raise ValueError(f"channel_iq: key 'carrier_offset_hz' = {nums['carrier_offset_hz']!r} "
                         f"is outside the channel (+-{rate / 2:g} Hz)")
    iq = msg["iq"]
    if not isinstance(iq, np.ndarray) or not np.iscomplexobj(iq) or iq.ndim != 1 \
            or not 0 < iq.size <= MAX_CHUNK_S * rate:
        raise ValueError("channel_iq: key 'iq' must be a non-empty complex vector of at most "
                         f"{MAX_CHUNK_S:g} s")
    iq = np.nan_to_num(iq.astype(np.complex64), nan=0.0, posinf=0.0, neginf=0.0)
    return int(tag), nums["time"], rate, nums["carrier_offset_hz"], iq


@dataclasses.dataclass
class Clip:
    """A stretch of one tag's channel: ``iq`` from receiver time ``start_s`` at
    ``rate``, the nominal carrier ``carrier_offset_hz`` from its centre."""
    tag: int
    start_s: float
    rate: float
    carrier_offset_hz: float
    iq: np.ndarray

    @property
    def seconds(self):
        return self.iq.size / self.rate

    def audio(self):
        """int16 audio at AUDIO_RATE (analysis.clip.channel_audio: the carrier a 1 kHz beep)."""
        return channel_audio(self.iq, self.rate, 0.0, self.carrier_offset_hz)

    def spectrogram(self):
        """(receiver times s, Hz from the carrier, dB[time, freq]) (analysis.clip)."""
        times, freqs, power = channel_spectrogram(self.iq, self.rate, 0.0,
                                                  self.carrier_offset_hz)
        return times + self.start_s, freqs, power

    def wav_bytes(self):
        buf = io.BytesIO()
        with wave.open(buf, "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(AUDIO_RATE)
            w.writeframes(np.asarray(self.audio(), dtype="<i2").tobytes())
        return buf.getvalue()

    def png_bytes(self, title):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        times, freqs, power = self.spectrogram()
        fig, ax = plt.subplots(figsize=(6, 2.6))
        floor = float(np.median(power))
        mesh = ax.pcolormesh(times - self.start_s, freqs / 1e3, power.T, shading="nearest",
                             cmap="viridis", vmin=floor - 5.0, vmax=floor + 35.0)
        fig.colorbar(mesh, ax=ax, label="dB")
        ax.set_xlabel(f"s from {self.start_s:.1f} s (receiver time)")
        ax.set_ylabel("kHz from the carrier")
        ax.set_title(title, fontsize=10)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
        plt.close(fig)
        return buf.getvalue()


class ChannelHistory:
    """The last ``seconds`` of each tag's channel (module docstring).

    ``add`` takes one channel_iq message (``check_channel_iq``; ValueError for a
    malformed one, nothing kept). A chunk that does not follow the previous one
    (another rate, or a time jump: a restarted stream) starts the tag's history
    again; gaps shorter than that are filled with zeros when a clip is cut."""

    def __init__(self, seconds=HISTORY_S):
        if not (isinstance(seconds, (int, float)) and math.isfinite(seconds)
                and MIN_CLIP_S <= seconds <= 600.0):
            raise ValueError(f"clip history: seconds must be in [{MIN_CLIP_S}, 600], "
                             f"got {seconds!r}")
        self.seconds = float(seconds)
        self._lock = threading.Lock()
        self._chunks = {}            # tag -> deque of (time, rate, offset, iq)
        self.n_restarts = 0

    def add(self, msg):
        tag, t, rate, offset, iq = check_channel_iq(msg)
        with self._lock:
            chunks = self._chunks.setdefault(tag, collections.deque())
            if chunks:
                t_last, r_last, _, iq_last = chunks[-1]
                end = t_last + iq_last.size / r_last
                if rate != r_last or not -1.0 < t - end < 1.0:
                    chunks.clear()
                    self.n_restarts += 1
            chunks.append((t, rate, offset, iq))
            newest = t + iq.size / rate
            while chunks and chunks[0][0] + chunks[0][3].size / chunks[0][1] \
                    < newest - self.seconds:
                chunks.popleft()
        return tag

    def tags(self):
        with self._lock:
            return sorted(k for k, v in self._chunks.items() if v)

    def span(self, tag):
        """(first, last) receiver time the tag's channel covers, or None."""
        with self._lock:
            chunks = self._chunks.get(tag)
            if not chunks:
                return None
            t_last, r_last, _, iq_last = chunks[-1]
            return chunks[0][0], t_last + iq_last.size / r_last

    def clip(self, tag, seconds=DURATION_S, start=None):
        """The tag's channel from receiver time ``start`` to ``start + seconds``
        (default: the last ``seconds``), cut to what the history holds; None when
        it holds less than MIN_CLIP_S of it."""
        with self._lock:
            chunks = list(self._chunks.get(tag) or ())
        if not chunks:
            return None
        rate, offset = chunks[-1][1], chunks[-1][2]
        t0 = chunks[0][0]
        t_end = chunks[-1][0] + chunks[-1][3].size / rate
        if start is None:
            lo, hi = max(t0, t_end - seconds), t_end
        else:                        # the window asked for, cut to what is kept
            lo, hi = max(t0, start), min(t_end, start + seconds)
        n = int(round((hi - lo) * rate))
        if n < MIN_CLIP_S * rate:
            return None
        out = np.zeros(n, dtype=np.complex64)
        for t, _, _, iq in chunks:
            i0 = int(round((t - lo) * rate))
            a, b = max(0, i0), min(n, i0 + iq.size)
            if a < b:
                out[a:b] = iq[a - i0:b - i0]
        return Clip(tag, lo, rate, offset, out)


class FirstDetectionClips:
    """The clip of each tag's first detection (``lead_s`` before its first pulse,
    ``duration_s`` long) from a ChannelHistory: ``pulse`` notes pulses, ``ready``
    returns the clips the channel now covers (each once), ``flush`` the rest
    cut to what there is (the flight's end)."""

    def __init__(self, history, lead_s=LEAD_S, duration_s=DURATION_S):
        if not 0.0 <= lead_s < duration_s <= history.seconds:
            raise ValueError(f"first-detection clips: need 0 <= lead_s ({lead_s!r}) < duration_s "
                             f"({duration_s!r}) <= the history's {history.seconds:g} s")
        self.history = history
        self.lead_s = float(lead_s)
        self.duration_s = float(duration_s)
        self.first = {}              # tag -> receiver time of its first pulse
        self.done = set()

    def pulse(self, tag, time):
        tag, time = int(tag), float(time)
        if tag not in self.first or (tag not in self.done and time < self.first[tag]):
            self.first[tag] = time

    def _cut(self, tag, final):
        start = self.first[tag] - self.lead_s
        span = self.history.span(tag)
        if span is None or (not final and span[1] < start + self.duration_s):
            return None
        return self.history.clip(tag, self.duration_s, start=start)

    def ready(self, final=False):
        out = []
        for tag in sorted(self.first):
            if tag in self.done:
                continue
            clip = self._cut(tag, final)
            if clip is not None or final:
                self.done.add(tag)
            if clip is not None:
                out.append((clip, self.first[tag]))
        return out

    def flush(self):
        return self.ready(final=True)
