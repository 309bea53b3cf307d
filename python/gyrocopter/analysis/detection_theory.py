"""The ideal noncoherent detector of a known-duration pulse, as a yardstick.

A tag pulse is a tone of amplitude A, unknown phase, duration T. With complex
white noise of variance sigma^2 per sample at rate fs, the matched filter
(coherent sum over the pulse at the right frequency) has output SNR
E/N0 = A^2 T fs / sigma^2. Normalised by the noise mean, |Y|^2 / N is
exponential(1) under noise alone and 2 |Y|^2 / N is noncentral chi-square
with 2 degrees of freedom and noncentrality 2 E/N0 with a pulse.

An unknown carrier within +-tol and an unknown arrival time give about
B = 2 tol + 1/T independent time-frequency cells per second (time-bandwidth
product), so a false-alarm budget of F per tag per hour needs
P_fa = F / (3600 B) per cell and threshold gamma = ln(1 / P_fa).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import optimize, stats

DB_PER_NEPER_AMPLITUDE = 20.0 / math.log(10.0)


def independent_cells_per_second(freq_tolerance_hz, pulse_width_s):
    """Time-bandwidth count of independent matched-filter cells per second."""
    return 2.0 * freq_tolerance_hz + 1.0 / pulse_width_s


def threshold_for_false_alarms(false_alarms_per_hour, freq_tolerance_hz, pulse_width_s):
    """Threshold gamma (linear, over the noise mean) of the ideal detector."""
    cells_per_hour = 3600.0 * independent_cells_per_second(freq_tolerance_hz, pulse_width_s)
    return math.log(cells_per_hour / false_alarms_per_hour)


def detection_probability(en0_db, gamma):
    """P_d of the ideal noncoherent detector at pulse E/N0 (dB), threshold gamma."""
    en0 = 10.0 ** (np.asarray(en0_db, dtype=float) / 10.0)
    return stats.ncx2.sf(2.0 * gamma, df=2, nc=2.0 * en0)


def en0_db_for_pd(pd, gamma):
    """E/N0 (dB) at which the ideal detector reaches P_d = pd."""
    return optimize.brentq(lambda x: detection_probability(x, gamma) - pd, -10.0, 40.0)


def rssi_std_bound_db(en0_db):
    """Cramer-Rao bound on the std of the pulse amplitude in dB (unknown phase).

    var(A_hat) >= sigma^2 / (2 N) for N samples, so the relative std is
    1 / sqrt(2 E/N0), i.e. 8.686 / sqrt(2 E/N0) dB.
    """
    en0 = 10.0 ** (np.asarray(en0_db, dtype=float) / 10.0)
    return DB_PER_NEPER_AMPLITUDE / np.sqrt(2.0 * en0)
