"""A short scan of the tags' channels before take-off: noise floor and interference.

A CW carrier on a tag's channel is the first cause of false alarms in the
field (docs/field.md, "When the tracker is wrong"), and a raised noise floor
costs range. From a few seconds of IQ (the radio, a simulation or a SigMF
file) this computes, per tag channel (carrier +- the detector's tolerance):

* ``floor_db``: the channel's noise floor, the median power per FFT bin
  (dBFS per bin) over every frame: a tag's pulses (2 % duty) do not move it;
* ``floor_rise_db``: how far that floor is above the band's (the median over
  every bin of the capture): broadband interference near the channel;
* ``cw_db`` / ``cw_hz``: the strongest *persistent* narrowband line, the
  bin whose power is above 10 dB over the channel floor in the most frames
  (a pulse is there in a few frames, a carrier in all of them), as its
  median power over the floor, and its frequency;
* ``status``: fail with a persistent line (> 50 % of frames) at least
  ``cw_fail_db`` over the floor, warn with a floor rise above
  ``rise_warn_db``, else pass.

Pure numpy (no GNU Radio); ``plot_scan`` draws the averaged spectrum with
the channels marked (matplotlib, Agg).
"""
from __future__ import annotations

import math

import numpy as np

LINE_OVER_FLOOR_DB = 10.0     # a bin "lit" in a frame: this far above the channel floor
PERSISTENT_FRACTION = 0.5     # lit in more frames than this: a carrier, not pulses


def frame_powers(iq, fft_size=1024):
    """|FFT|^2 per frame (Hann window, normalised so a full-scale tone is 0 dB),
    frames x bins, fft-shifted (bin 0 = -samp_rate / 2)."""
    iq = np.asarray(iq, dtype=np.complex64)
    frames = len(iq) // fft_size
    if frames < 8:
        raise ValueError(f"scan: {len(iq)} samples are fewer than 8 frames of {fft_size}")
    window = np.hanning(fft_size).astype(np.float32)
    x = iq[:frames * fft_size].reshape(frames, fft_size) * window
    spec = np.fft.fftshift(np.fft.fft(x, axis=1), axes=1)
    return (np.abs(spec) ** 2 / float(np.sum(window)) ** 2).astype(np.float64)


def bin_frequencies(samp_rate, center_freq, fft_size):
    return center_freq + (np.arange(fft_size) - fft_size // 2) * samp_rate / fft_size


def _db(p):
    return 10.0 * math.log10(max(float(p), 1e-30))


def scan_channels(iq, samp_rate, center_freq, tag_freqs, tag_names=None, tolerance_hz=2000.0,
                  fft_size=1024, cw_fail_db=10.0, rise_warn_db=6.0):
    """Per-channel noise floor and interference of ``iq`` (module docstring).

    Returns {"band_floor_db", "frames", "seconds", "channels": [...]} with
    one dict per tag: name, freq_hz, floor_db, floor_rise_db, cw_db, cw_hz,
    cw_fraction, status, detail.
    """
    if not (math.isfinite(samp_rate) and samp_rate > 0):
        raise ValueError(f"scan: samp_rate must be > 0, got {samp_rate!r}")
    powers = frame_powers(iq, fft_size)
    freqs = bin_frequencies(samp_rate, center_freq, fft_size)
    band_floor = float(np.median(powers))
    names = list(tag_names) if tag_names else [f"tag{i}" for i in range(len(tag_freqs))]
    channels = []
    for name, f0 in zip(names, tag_freqs):
        sel = np.abs(freqs - f0) <= tolerance_hz
        if not np.any(sel):
            channels.append({"name": name, "freq_hz": float(f0), "status": "fail",
                             "detail": "outside the captured band"})
            continue
        p = powers[:, sel]
        floor = float(np.median(p))
        lit = (p > floor * 10.0 ** (LINE_OVER_FLOOR_DB / 10.0)).mean(axis=0)
        k = int(np.argmax(lit))
        line_db = _db(np.median(p[:, k])) - _db(floor)
        rise = _db(floor) - _db(band_floor)
        ch = {"name": name, "freq_hz": float(f0), "floor_db": round(_db(floor), 2),
              "floor_rise_db": round(rise, 2), "cw_db": round(line_db, 2),
              "cw_hz": float(freqs[sel][k]), "cw_fraction": round(float(lit[k]), 3)}
        if lit[k] > PERSISTENT_FRACTION and line_db >= cw_fail_db:
            ch["status"] = "fail"
            ch["detail"] = (f"CW carrier at {ch['cw_hz'] / 1e6:.4f} MHz, {line_db:.1f} dB over "
                            f"the channel floor in {100 * lit[k]:.0f} % of frames")
        elif rise > rise_warn_db:
            ch["status"] = "warn"
            ch["detail"] = f"noise floor {rise:.1f} dB above the band's"
        else:
            ch["status"] = "pass"
            ch["detail"] = f"floor {_db(floor):.1f} dBFS/bin ({rise:+.1f} dB on the band)"
        channels.append(ch)
    return {"band_floor_db": round(_db(band_floor), 2), "frames": int(powers.shape[0]),
            "seconds": powers.shape[0] * fft_size / samp_rate, "fft_size": fft_size,
            "channels": channels, "spectrum_db": (10.0 * np.log10(
                np.maximum(powers.mean(axis=0), 1e-30))).tolist(),
            "freqs_hz": freqs.tolist()}


def plot_scan(scan, path, title="pre-flight scan"):
    """PNG of the averaged spectrum with each tag channel shaded by its status."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colors = {"pass": "tab:green", "warn": "tab:orange", "fail": "tab:red"}
    freqs = np.asarray(scan["freqs_hz"]) / 1e6
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(freqs, scan["spectrum_db"], lw=0.7, color="k")
    ax.axhline(scan["band_floor_db"], ls=":", color="grey", label="band floor (median)")
    for ch in scan["channels"]:
        f = ch["freq_hz"] / 1e6
        ax.axvspan(f - 0.002, f + 0.002, color=colors.get(ch["status"], "grey"), alpha=0.3)
        ax.annotate(f"{ch['name']} {ch['status']}", (f, max(scan["spectrum_db"])),
                    rotation=90, fontsize=7, va="top", ha="right")
    ax.set_xlabel("frequency (MHz)")
    ax.set_ylabel("mean power (dBFS per bin)")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
