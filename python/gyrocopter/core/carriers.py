"""The carrier rule: which sets of tag carriers one pulse_detector can tell apart.

The pulse_detector searches each tag's carrier within +-``freq_tolerance``
(a collar's crystal offset and drift) and its pulse occupies a main lobe of
+-``2 / pulse_width`` beside that (the detector's channel half-band is
``freq_tolerance + 2 / pulse_width``, docs/detector.md). So, with
``margin = 2 / pulse_width``:

* two carriers must be at least ``2 x freq_tolerance + margin`` apart, or a
  pulse of one falls in the other's search band: both tags report it (two
  "animals" at one place), or a drifted tag's pulses all go to its
  neighbour. Duplicates (0 Hz apart) are the worst case of this;
* each carrier must lie inside the sampled band with its search band and
  lobe: ``|carrier - center_freq| + freq_tolerance + margin < samp_rate / 2``;
* a tag's real carrier (nominal + offset, plus the drift over the
  recording) must stay inside its own search band: ``|offset| + |drift| <=
  freq_tolerance`` (a scenario knows both; a real collar's must be measured).

``check_carriers`` states it once; the scenario validator, the CLI's
``--tags``, the recording reader (``gyrocopter:tag_freqs``) and the GRC
blocks call it, and the C++ pulse_detector's constructor applies the same
inequalities (lib/pulse_detector_core.cc, ``check_config``; a QA test
checks the two agree). Errors are one line naming the key and both
carriers.
"""
from __future__ import annotations

import math

DEFAULT_TOLERANCE_HZ = 2000.0      # the pulse_detector's default freq_tolerance
DEFAULT_PULSE_WIDTH_S = 0.018      # its default pulse_width


class CarrierError(ValueError):
    """A set of carriers the detector cannot tell apart: ``key`` names the
    setting (or carrier), ``text`` says why; str() is "key: text"."""

    def __init__(self, key, text):
        super().__init__(f"{key}: {text}")
        self.key = key
        self.text = text


def carrier_margin_hz(pulse_width_s=DEFAULT_PULSE_WIDTH_S):
    """The pulse's main lobe beside its search band (Hz): 2 / pulse_width."""
    return 2.0 / float(pulse_width_s)


def min_spacing_hz(tolerance_hz=DEFAULT_TOLERANCE_HZ, pulse_width_s=DEFAULT_PULSE_WIDTH_S):
    """Closest two carriers may be (Hz): 2 x tolerance + the margin."""
    return 2.0 * float(tolerance_hz) + carrier_margin_hz(pulse_width_s)


def _fmt(f):
    return f"{f:.0f} Hz" if abs(f - round(f)) < 0.05 else f"{f:.1f} Hz"


def check_carriers(freqs, center_freq=None, samp_rate=None, tolerance_hz=DEFAULT_TOLERANCE_HZ,
                   pulse_width_s=DEFAULT_PULSE_WIDTH_S, key="tag_freqs", offsets=None,
                   labels=None):
    """Check the carriers ``freqs`` (Hz) against the rule (module docstring).

    ``center_freq``/``samp_rate``: the receiver band (None: not checked).
    ``offsets``: each carrier's worst offset from nominal (Hz: crystal
    offset plus drift; None: unknown). ``key`` names the setting in errors;
    ``labels`` names each carrier (default ``key[i]``). Returns the carriers
    as floats; raises CarrierError.
    """
    freqs = [float(f) for f in freqs]
    labels = list(labels) if labels is not None else [f"{key}[{i}]" for i in range(len(freqs))]
    tol = float(tolerance_hz)
    margin = carrier_margin_hz(pulse_width_s)
    for i, f in enumerate(freqs):
        if not math.isfinite(f) or f <= 0.0:
            raise CarrierError(labels[i], f"a carrier must be a positive number of Hz, got {f!r}")
    if center_freq is not None and samp_rate is not None:
        half = 0.5 * float(samp_rate)
        for i, f in enumerate(freqs):
            if abs(f - float(center_freq)) + tol + margin >= half:
                raise CarrierError(
                    labels[i], f"carrier {_fmt(f)} with its search band (+-{_fmt(tol)} "
                    f"tolerance + {_fmt(margin)} pulse lobe) is outside the receiver band "
                    f"{_fmt(float(center_freq))} +- {_fmt(half)}")
    if offsets is not None:
        for i, off in enumerate(offsets):
            if abs(float(off)) > tol:
                raise CarrierError(
                    labels[i], f"carrier {_fmt(freqs[i])} is offset and drifts up to "
                    f"{_fmt(abs(float(off)))} from its nominal, beyond the detector's +-{_fmt(tol)} "
                    f"tolerance: its pulses would not be found")
    need = 2.0 * tol + margin
    order = sorted(range(len(freqs)), key=lambda i: freqs[i])
    for a, b in zip(order, order[1:]):
        gap = freqs[b] - freqs[a]
        if gap < need:
            what = "duplicate carriers" if gap == 0.0 else "carriers too close"
            raise CarrierError(
                key, f"{what}: {labels[a]} ({_fmt(freqs[a])}) and {labels[b]} "
                f"({_fmt(freqs[b])}) are {_fmt(gap)} apart; the detector needs 2 x "
                f"{_fmt(tol)} tolerance + {_fmt(margin)} = {_fmt(need)} between carriers, "
                f"or one tag's pulses are reported for the other")
    return freqs


# -- the pulse_detector's other bounds, where the numbers enter in Python ---------
# (the same as the C++ constructor's, lib/pulse_detector_core.cc and
# pulse_detector_impl.cc; docs/detector.md "Parameter bounds")
MAX_SAMP_RATE = 2e8            # samples/s: the fastest SDR targeted (USRP X310)
MAX_RSSI_OFFSET_DB = 300.0     # |rssi_offset_db|: a calibration, never more
MAX_MOUNT_OFFSET_DEG = 360.0   # |mount_offset_deg|: at most a turn


def min_tolerance_hz(pulse_width_s=DEFAULT_PULSE_WIDTH_S):
    """Narrowest freq_tolerance (Hz): 1 / (2 pulse_width), the matched filter's
    frequency resolution, so every carrier has a cell to search."""
    return 0.5 / float(pulse_width_s)
