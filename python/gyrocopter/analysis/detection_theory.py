"""The ideal noncoherent detector of a known-duration pulse (one pulse, or K
summed noncoherently: the K-pulse fold), as a yardstick.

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

from ..core import validate as check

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


# -- K-pulse fold (docs/detector.md, "K-pulse mode") ------------------------
#
# Summing the matched-filter outputs of K pulses noncoherently, each
# normalised by its noise mean: under noise the sum is Gamma(K, 1), with
# pulses of E/N0 each 2 x sum is noncentral chi-square with 2K degrees of
# freedom and noncentrality 2 K E/N0 (Marcum Q_K). The search tests more
# hypotheses than one pulse's time-frequency cells: the period hypotheses,
# and for each earlier pulse the arrival times in its jitter window and the
# carriers within the drift; fold_trials_per_second counts them as the
# detector does (its fold_trials_per_second() getter returns the same number).


def fold_period_grid(pulses, hop_s, period_tolerance_s):
    """(step, M) of the detector's period hypotheses P + m step, |m| <= M:
    the oldest pulse lies within a hop of one of them."""
    step = 2.0 * hop_s / (pulses - 1)
    return step, max(0, math.ceil(period_tolerance_s / step - 0.5))


def fold_trials_per_second(freq_tolerance_hz, pulse_width_s, pulses, hop_s, window_hops,
                           drift_cells, cell_hz, period_tolerance_s):
    """Independent hypotheses per second of the K-pulse search: B = 2 tol + 1/T
    cells of the newest pulse, times the period hypotheses (the span of the
    oldest pulse's position over them, in pulse widths), times, for each of
    the K - 1 earlier pulses, the arrival times in its window of +-w hops and
    the carriers in +-dc cells (spans in pulse widths and in 1/T)."""
    K, T = pulses, pulse_width_s
    step, M = fold_period_grid(K, hop_s, period_tolerance_s)
    periods = 1.0 + 2.0 * M * (K - 1) * step / T
    span_t = 2.0 * window_hops * hop_s / T
    span_f = 2.0 * drift_cells * cell_hz * T
    B = independent_cells_per_second(freq_tolerance_hz, T)
    return B * periods * ((1.0 + span_t) * (1.0 + span_f)) ** (K - 1)


def gyration_fold_period_s(period_s, yaw_rate_deg_s):
    """The fold period that meets the antenna at one angle (docs/detector.md
    "Folding one gyration apart"): the whole number of tag periods nearest the
    gyration period 360 / yaw rate (9 s: 9 pulses of 1 s at 40 deg/s).
    Consecutive pulses meet the turning antenna 40 deg apart, so a fold of K of
    them sums the pattern over (K - 1) x 40 deg; pulses one gyration apart share
    its gain. Returns (period, slip): slip is how far (deg) the antenna angle
    moves from one folded pulse to the next, 0 when the gyration is a whole
    number of tag periods."""
    period = check.positive("period_s", period_s)
    rate = check.positive("yaw_rate_deg_s", abs(float(yaw_rate_deg_s)))
    n = max(1, round(360.0 / rate / period))
    slip = (n * period * rate) % 360.0
    return n * period, (slip - 360.0 if slip > 180.0 else slip)


def k_pulse_threshold(false_alarms_per_hour, trials_per_second, pulses):
    """Threshold gamma (over one term's noise mean) of the ideal K-pulse
    detector: P(Gamma(K, 1) > gamma) = F / (3600 x trials per second)."""
    return float(stats.gamma(pulses).isf(false_alarms_per_hour / 3600.0 / trials_per_second))


def k_pulse_detection_probability(en0_db, gamma, pulses):
    """P_d of the ideal noncoherent sum of K pulses of E/N0 (dB) each, threshold gamma."""
    en0 = 10.0 ** (np.asarray(en0_db, dtype=float) / 10.0)
    return stats.ncx2.sf(2.0 * gamma, df=2 * pulses, nc=2.0 * pulses * en0)


def k_pulse_en0_db_for_pd(pd, gamma, pulses):
    """E/N0 per pulse (dB) at which the ideal K-pulse sum reaches P_d = pd."""
    return optimize.brentq(lambda x: k_pulse_detection_probability(x, gamma, pulses) - pd,
                           -15.0, 40.0)


def rssi_posterior_db(z, prior_min_snr=1.0, search_gain=1.0, n=256):
    """(mean, sd) of 10 log10 E/N0 given the matched filter's z = |S|^2 / noise
    mean, as the detector reports rssi_db - noise and rssi_sigma_db
    (docs/detector.md, "RSSI at low SNR"): Rician likelihood
    exp(-(z + rho)) I0(2 sqrt(z rho)), log-uniform prior on rho >= prior_min_snr,
    z lowered by the search's own gain first: 1, half a noise mean for each of
    the two parameters (arrival time, carrier) z is maximised over (Wilks)."""
    from scipy import special
    ze = max(float(z) - search_gain, 1e-3)
    lr = np.linspace(math.log(prior_min_snr), math.log(max(4.0 * ze + 40.0, 2.0 * prior_min_snr)), n)
    rho = np.exp(lr)
    x = 2.0 * np.sqrt(ze * rho)
    ll = -(ze + rho) + np.log(special.i0e(x)) + x
    w = np.exp(ll - ll.max())
    w /= w.sum()
    db = 10.0 * lr / math.log(10.0)
    mean = float(np.sum(w * db))
    return mean, float(math.sqrt(max(np.sum(w * (db - mean) ** 2), 0.0)))


# -- search lanes from the link budget (docs/planner.md "Search spacing") --
#
# A lawnmower covers the area when no tag lies more than a detection range R
# from a lane (lanes 2 R apart, planning/search.py). For the closed loop a tag
# is "heard" when the tracker gets windows of its pulses: m pulses in a row
# with at most one missed (estimation/windows.py), so over most of a
# gyration, not only at the antenna's boresight. R is therefore taken where a
# pulse through the antenna's median gain over the circle is windowed with
# probability 0.9: emitted (the single-pulse test, or a fold of K) and, for
# a fold's constituent, over the windower's noise_p level.

def constituent_power_for_noise_p(noise_p, span_t, span_f, window_factor=0.41):
    """Cell power z (x the noise mean) at which a fold constituent's noise_p
    (1 + a s_t z)(1 + a s_f z) e^-z (the detector's model, docs/detector.md
    "RSSI at low SNR") equals noise_p."""
    def f(z):
        return (math.log1p(window_factor * span_t * z) + math.log1p(window_factor * span_f * z)
                - z - math.log(noise_p))
    return optimize.brentq(f, 1e-6, 200.0)


def windowed_en0_db(pd, pulses, gamma, noise_p=None, span_t=0.0, span_f=0.0):
    """E/N0 per pulse (dB) at which a pulse is emitted with probability pd: the
    single-pulse test at gamma (pulses = 1) or the K-pulse sum at gamma; for
    K > 1 also at least the E/N0 at which one term reaches the power of the
    windower's noise_p level with probability pd (P(z >= x) = Q_1)."""
    if pulses == 1:
        return en0_db_for_pd(pd, gamma)
    need = k_pulse_en0_db_for_pd(pd, gamma, pulses)
    if noise_p is not None:
        x = constituent_power_for_noise_p(noise_p, span_t, span_f)
        need = max(need, en0_db_for_pd(pd, x))
    return need


def detection_range_m(en0_db, power_dbm, pathloss_n, ref_distance_m, sensitivity_dbm,
                      sensitivity_en0_db, gain_db):
    """Distance (m) at which a tag's pulse arrives with en0_db E/N0 through an
    antenna gain gain_db, on the log-distance model P - 10 n log10(d / d0)
    (docs/simulator.md) and a receiver whose sensitivity_dbm is the power of
    a pulse of sensitivity_en0_db E/N0."""
    margin = power_dbm + gain_db - (sensitivity_dbm + en0_db - sensitivity_en0_db)
    return float(ref_distance_m * 10.0 ** (margin / (10.0 * pathloss_n)))
