"""IQ-level synthesis: complex baseband with each tag's OOK pulses.

The amplitude convention is the pulse_detector's (docs/architecture.md):

* a tone of complex amplitude A (full-scale units, |A| = 1 is 0 dBFS) has
  RSSI 20 log10 |A| dBFS;
* noise of power sigma_n^2 per complex sample has noise_db = 10 log10 sigma_n^2;
* a pulse's E/N0 is |A|^2 * width * samp_rate / sigma_n^2;
* the receiver maps ``receiver.full_scale_dbm`` at the antenna port to
  0 dBFS, so a pulse of P dBm has |A| = 10^((P - full_scale_dbm) / 20) and
  the detector with ``rssi_offset_db = full_scale_dbm`` reports P again.

Each pulse's amplitude is the pulse-level model's measured RSSI (path loss,
antenna gain, terrain, the 2 dB noise w; sim/pulse_level.py), at the tag's
carrier (nominal + offset + drift * t) with a random phase. Pulses lost at
pulse level because they are weak are still synthesised (the detector
decides); pulses the tag skipped are not. Thermal noise is complex Gaussian.
Impairments (scenario ``impairments``): a CW interferer, impulsive noise
(short bursts at Poisson times), and for ci16 ADC clipping at full scale.

Samples are produced in chunks (``render``), so memory stays bounded and
only the pulses' own samples cost more than the vectorised noise.
"""
from __future__ import annotations

import numpy as np

from ..core.scenario import check_cost



class IQSynthesizer:
    """Render complex baseband sample blocks for a scenario.

    Parameters
    ----------
    scenario : core.scenario.Scenario
    rng : seed or numpy Generator for noise, phases and impulses.
    noise : False to render pulses only (for tests).
    """

    def __init__(self, scenario, rng=None, noise=True):
        check_cost(scenario, iq=True)      # the IQ chunk's memory, before allocating it
        rx = scenario.receiver
        self.samp_rate = float(rx.samp_rate)
        self.center_freq = float(rx.center_freq)
        self.full_scale_dbm = float(rx.full_scale_dbm)
        self.noise_dbfs = rx.noise_dbm() - self.full_scale_dbm
        self.noise_sigma = float(np.sqrt(10.0 ** (self.noise_dbfs / 10.0) / 2.0)) if noise else 0.0
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        imp = scenario.impairments
        self.cw = None
        if imp.cw_interferer is not None:
            self.cw = (imp.cw_interferer.freq_hz - self.center_freq,
                       10.0 ** ((imp.cw_interferer.power_dbm - self.full_scale_dbm) / 20.0),
                       self.rng.uniform(0, 2 * np.pi))
        self.impulsive = None
        if imp.impulsive is not None and imp.impulsive.rate_hz > 0:
            self.impulsive = (imp.impulsive.rate_hz,
                              10.0 ** ((imp.impulsive.power_dbm - self.full_scale_dbm) / 20.0),
                              max(1, int(round(imp.impulsive.width_s * self.samp_rate))))
        # pending pulses: start sample, stop sample (exclusive), centre sample,
        # amplitude, baseband frequency (Hz), phase
        self._pulses = np.empty((0, 6))

    # -- pulses ----------------------------------------------------------
    def add_pulses(self, time_s, rssi_dbm, width_s, carrier_hz):
        """Queue pulses (centre time s, amplitude as dBm at the antenna port,
        width s, absolute carrier Hz); arrays of equal length."""
        t = np.atleast_1d(np.asarray(time_s, dtype=float))
        if t.size == 0:
            return
        amp = 10.0 ** ((np.atleast_1d(rssi_dbm) - self.full_scale_dbm) / 20.0)
        w = np.broadcast_to(np.asarray(width_s, dtype=float), t.shape)
        centre = t * self.samp_rate
        half = 0.5 * w * self.samp_rate
        start = np.ceil(centre - half)
        stop = np.floor(centre + half) + 1.0
        f = np.broadcast_to(np.asarray(carrier_hz, dtype=float), t.shape) - self.center_freq
        phase = self.rng.uniform(0.0, 2 * np.pi, t.size)
        new = np.column_stack([start, stop, centre, amp, f, phase])
        allp = np.vstack([self._pulses, new])
        self._pulses = allp[np.argsort(allp[:, 0], kind="stable")]

    def add_batch(self, batch, sim):
        """Queue the emitted pulses of a PulseLevelSimulator batch (dict of arrays)."""
        sent = batch["emitted"]
        tag = batch["tag"][sent]
        t = batch["time"][sent]
        self.add_pulses(t, batch["rssi_db"][sent], batch["width_s"][sent], sim.carrier_hz(tag, t))

    @property
    def pending(self):
        return self._pulses.shape[0]

    # -- rendering -------------------------------------------------------
    def render(self, n0, n):
        """Samples [n0, n0 + n) as complex64 (full-scale units)."""
        if self.noise_sigma > 0:
            buf = self.rng.standard_normal(2 * n, dtype=np.float32).view(np.complex64)
            buf *= np.float32(self.noise_sigma)
        else:
            buf = np.zeros(n, dtype=np.complex64)
        n1 = n0 + n
        p = self._pulses
        k = np.searchsorted(p[:, 0], n1, side="left")  # pulses starting before the block end
        for start, stop, centre, amp, f, phase in p[:k]:
            a, b = int(max(start, n0)), int(min(stop, n1))
            if b <= a:
                continue
            idx = np.arange(a, b, dtype=np.float64)
            arg = phase + 2 * np.pi * f * (idx - centre) / self.samp_rate
            buf[a - n0:b - n0] += (amp * np.exp(1j * arg)).astype(np.complex64)
        # drop pulses that ended inside this block
        if k:
            done = p[:k, 1] <= n1
            self._pulses = np.vstack([p[:k][~done], p[k:]])
        if self.cw is not None:
            f, amp, phase = self.cw
            idx = np.arange(n0, n1, dtype=np.float64)
            buf += (amp * np.exp(1j * (phase + 2 * np.pi * f * idx / self.samp_rate))).astype(np.complex64)
        if self.impulsive is not None:
            rate, amp, width = self.impulsive
            count = self.rng.poisson(rate * n / self.samp_rate)
            for s in self.rng.integers(0, n, count):
                e = min(n, s + width)
                burst = self.rng.standard_normal(2 * (e - s)).view(np.complex128) * (amp / np.sqrt(2))
                buf[s:e] += burst.astype(np.complex64)
        return buf
