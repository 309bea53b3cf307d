/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "rssi_posterior.h"
#include "prototype_filter.h"
#include <algorithm>
#include <cmath>

namespace gr {
namespace gyrocopter {

// z given rho = E/N0 is Rician: p(z | rho) = exp(-(z + rho)) I0(2 sqrt(z rho)),
// i.e. E[z] = 1 + rho (the noise bias that power subtraction removes) and
// var z = 1 + 2 rho. At high SNR the estimate tends to 10 log10(z - 1) and
// the Cramer-Rao 8.69 / sqrt(2 rho); near the threshold it corrects the
// upward bias of noise-lucky detections and reports their spread.
rssi_estimate rssi_from_power(double z)
{
    rssi_estimate r;
    r.snr_db = 10.0 * std::log10(std::max(z - 1.0, 1e-3));
    const double ze = std::max(z - RSSI_SEARCH_GAIN, 1e-3);
    double mean_db, sd_db;
    if (ze > 2000.0) {
        // (the posterior is a narrow Gaussian: its moments in closed form)
        const double rho = ze - 1.0;
        mean_db = 10.0 * std::log10(rho);
        sd_db = DB_PER_NEPER_AMPLITUDE / std::sqrt(2.0 * rho) * std::sqrt(1.0 + 0.5 / rho);
    } else {
        // posterior on a grid in ln rho (the prior is flat there)
        constexpr int N = 256;
        const double l0 = std::log(RSSI_PRIOR_MIN_SNR);
        const double l1 = std::log(std::max(4.0 * ze + 40.0, 2.0 * RSSI_PRIOR_MIN_SNR));
        double wmax = -1e300;
        double ll[N];
        for (int i = 0; i < N; i++) {
            const double rho = std::exp(l0 + (l1 - l0) * i / (N - 1));
            ll[i] = -(ze + rho) + log_bessel_i0(2.0 * std::sqrt(ze * rho));
            wmax = std::max(wmax, ll[i]);
        }
        double sw = 0.0, s1 = 0.0, s2 = 0.0;
        for (int i = 0; i < N; i++) {
            const double w = std::exp(ll[i] - wmax);
            const double db = 10.0 / std::log(10.0) * (l0 + (l1 - l0) * i / (N - 1));
            sw += w;
            s1 += w * db;
            s2 += w * db * db;
        }
        mean_db = s1 / sw;
        sd_db = std::sqrt(std::max(s2 / sw - mean_db * mean_db, 0.0));
    }
    r.rho_db = mean_db;
    r.rho_sd_db = sd_db;
    r.noise_p = std::exp(-z);
    return r;
}

} // namespace gyrocopter
} // namespace gr
