"""Synthetic complex baseband with tag pulses, for tests and benchmarks.

Amplitude convention (shared with the detector and the simulator): a tone of
complex amplitude A has RSSI 20 log10 |A| dBFS; noise of variance sigma^2 per
complex sample has noise_db = 10 log10 sigma^2; E/N0 = |A|^2 T fs / sigma^2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TruePulse:
    tag: int
    center_time_s: float
    freq_offset_hz: float   # relative to the input's centre frequency
    amplitude: float
    phase_rad: float
    width_s: float

    @property
    def rssi_dbfs(self):
        return 20.0 * np.log10(self.amplitude)


def amplitude_for_en0(en0_db, width_s, samp_rate, noise_power=1.0):
    """Tone amplitude giving a pulse of E/N0 = en0_db."""
    return float(np.sqrt(10.0 ** (en0_db / 10.0) * noise_power / (width_s * samp_rate)))


def complex_noise(n, noise_power, rng):
    """Circular complex Gaussian noise, variance noise_power per sample (complex64)."""
    scale = np.float32(np.sqrt(noise_power / 2.0))
    out = np.empty(n, dtype=np.complex64)
    out.real = rng.standard_normal(n, dtype=np.float32) * scale
    out.imag = rng.standard_normal(n, dtype=np.float32) * scale
    return out


def add_pulse(buf, samp_rate, pulse: TruePulse, t0=0.0):
    """Add a rectangular tone pulse to buf (whose sample 0 is at time t0).

    The pulse covers [centre - width/2, centre + width/2); its phase is
    pulse.phase_rad at the pulse start.
    """
    start = (pulse.center_time_s - 0.5 * pulse.width_s - t0) * samp_rate
    i0 = int(np.ceil(start))
    i1 = int(np.ceil(start + pulse.width_s * samp_rate))
    lo, hi = max(i0, 0), min(i1, len(buf))
    if hi <= lo:
        return
    n = np.arange(lo, hi, dtype=np.float64)
    ph = pulse.phase_rad + 2.0 * np.pi * pulse.freq_offset_hz * (n - start) / samp_rate
    buf[lo:hi] += (pulse.amplitude * np.exp(1j * ph)).astype(np.complex64)


def pulse_train(samp_rate, duration_s, tag_offsets_hz, amplitudes, rng, width_s=0.018,
                period_s=1.0, drift_hz=0.0, noise_power=1.0, first_time_s=0.2,
                jitter_s=0.05, grid_jitter=False, carrier_walk_hz=None, skip=None):
    """Noise plus pulses of several tags; returns (samples, [TruePulse]).

    Each tag pulses every period_s (plus uniform jitter) starting near
    first_time_s, with a random carrier offset of up to +-drift_hz around its
    nominal offset and a random phase per pulse. ``amplitudes`` is one value
    per tag or a callable (tag, k) -> amplitude (None: pulse k of that tag is
    not sent).

    Jitter: by default each interval is period_s + U(-jitter_s, jitter_s) (a
    random walk); with ``grid_jitter`` pulse k is at t_0 + k period_s +
    U(-jitter_s, jitter_s), or at t_0 + k period_s + jitter_s(tag, k) when
    ``jitter_s`` is a callable (the simulator's period_jitter_s, the model of
    the K-pulse fold's fold_jitter_s). ``carrier_walk_hz``: a tag's carrier
    is drawn once (within +-drift_hz) and then moves by U(-c, c) per pulse
    (a slowly drifting oscillator), instead of a new draw per pulse.
    ``skip(tag, k)``: true for pulses not sent (a missing pulse).
    """
    n = int(round(duration_s * samp_rate))
    buf = complex_noise(n, noise_power, rng)
    truth = pulse_train_plan(duration_s, tag_offsets_hz, amplitudes, rng, width_s=width_s,
                             period_s=period_s, drift_hz=drift_hz, first_time_s=first_time_s,
                             jitter_s=jitter_s, grid_jitter=grid_jitter,
                             carrier_walk_hz=carrier_walk_hz, skip=skip)
    for p in truth:
        add_pulse(buf, samp_rate, p)
    return buf, truth


def pulse_train_plan(duration_s, tag_offsets_hz, amplitudes, rng, width_s=0.018, period_s=1.0,
                     drift_hz=0.0, first_time_s=0.2, jitter_s=0.05, grid_jitter=False,
                     carrier_walk_hz=None, skip=None):
    """The pulses of ``pulse_train`` without the samples ([TruePulse]), for
    streams too long to hold in memory (``render``)."""
    truth = []
    for tag, f0 in enumerate(tag_offsets_hz):
        t0 = first_time_s + rng.uniform(0.0, 0.3)
        t = t0
        k = 0
        # (the draws of the default path are those of earlier versions: fixed
        # seeds give the same trains)
        carrier = f0 + rng.uniform(-drift_hz, drift_hz) if carrier_walk_hz is not None else f0
        while t + width_s < duration_s - 0.05:
            amp = amplitudes(tag, k) if callable(amplitudes) else float(np.atleast_1d(amplitudes)[tag % np.size(amplitudes)])
            if carrier_walk_hz is None:
                f = f0 + rng.uniform(-drift_hz, drift_hz)
            else:
                f = carrier
                carrier += rng.uniform(-carrier_walk_hz, carrier_walk_hz)
            phase = rng.uniform(0, 2 * np.pi)
            if amp is not None and not (skip is not None and skip(tag, k)):
                truth.append(TruePulse(tag=tag, center_time_s=t, freq_offset_hz=f, amplitude=amp,
                                       phase_rad=phase, width_s=width_s))
            k += 1
            if grid_jitter:
                j = jitter_s(tag, k) if callable(jitter_s) else rng.uniform(-jitter_s, jitter_s)
                t = t0 + k * period_s + j
            else:
                t += period_s + rng.uniform(-jitter_s, jitter_s)
    return truth


def render(truth, samp_rate, start, n, rng, noise_power=1.0):
    """Samples [start, start + n) of noise plus the pulses ``truth`` (complex64)."""
    buf = complex_noise(n, noise_power, rng)
    t0, t1 = start / samp_rate, (start + n) / samp_rate
    for p in truth:
        if p.center_time_s + p.width_s > t0 and p.center_time_s - p.width_s < t1:
            add_pulse(buf, samp_rate, p, t0=t0)
    return buf


def match_detections(truth, detections, max_dt_s=0.01):
    """Pair each true pulse with the detection of the same tag closest in time.

    ``detections`` are pulse dicts (tag, time, ...). Returns (pairs, false)
    where pairs is a list of (TruePulse, dict or None) and false the
    detections matched to no true pulse.
    """
    by_tag = {}
    for d in detections:
        by_tag.setdefault(int(d["tag"]), []).append(d)
    used = set()
    pairs = []
    for p in truth:
        best, best_dt = None, max_dt_s
        for d in by_tag.get(p.tag, []):
            dt = abs(d["time"] - p.center_time_s)
            if dt <= best_dt and id(d) not in used:
                best, best_dt = d, dt
        if best is not None:
            used.add(id(best))
        pairs.append((p, best))
    false = [d for d in detections if id(d) not in used]
    return pairs, false
