/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "RSSI" (docs/detector.md, "RSSI at low SNR"): from z = |S|^2 / noise
// mean at a pulse's refined point, the posterior mean and standard deviation
// of 10 log10 rho (rho = E/N0) under a log-uniform prior on rho >= 1, z first
// lowered by the search's own gain.

#ifndef INCLUDED_GYROCOPTER_RSSI_POSTERIOR_H
#define INCLUDED_GYROCOPTER_RSSI_POSTERIOR_H

namespace gr {
namespace gyrocopter {

// the prior's lower end (E/N0 = 0 dB: no pulse below it is detected) and the
// gain of the time/frequency search on |S|^2 (x the noise mean): z is
// maximised over the arrival time and the carrier, two parameters beyond the
// complex amplitude, and by Wilks' theorem each adds 1/2 to E[z] (2 z is the
// likelihood-ratio statistic; measured 0.97 at 16-20 dB, single pulses)
constexpr double RSSI_PRIOR_MIN_SNR = 1.0;
constexpr double RSSI_SEARCH_GAIN = 1.0;
// dB per neper of amplitude (20 / ln 10): a relative amplitude error e is e x this in dB
constexpr double DB_PER_NEPER_AMPLITUDE = 8.685889638065035;

struct rssi_estimate {
    double snr_db;     // raw 10 log10(z - 1)
    double rho_db;     // posterior mean of 10 log10 rho
    double rho_sd_db;  // its posterior standard deviation
    double noise_p;    // e^-z: noise alone reaching z at a single pulse's position
};

//! the estimate from z = |S|^2 / (noise mean of |S|^2)
rssi_estimate rssi_from_power(double z);

} // namespace gyrocopter
} // namespace gr

#endif
