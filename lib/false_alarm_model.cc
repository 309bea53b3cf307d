/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "false_alarm_model.h"
#include <algorithm>
#include <cmath>

namespace gr {
namespace gyrocopter {

double single_pulse_threshold_db(double false_alarms_per_hour,
                                 double freq_tolerance,
                                 double pulse_width)
{
    // Under noise alone |Y|^2 / floor is exponential(1) in each cell. The
    // searched band has B = 2 tol + 1/T independent time-frequency cells
    // per second; the second stage (docs/detector.md step 5) maximises the
    // statistic over every arrival time and between cells, so exceedances
    // of gamma arrive at about c gamma B exp(-gamma) per second, the
    // up-crossing rate of a smooth field. c = 6 covers the rates measured
    // at the default threshold (docs/detector.md step 7: 5.3 at 250 kS/s,
    // 4.2 at 3 MS/s; the hop grid alone gave 1.44 and 1.0).
    const double c = FALSE_ALARM_FIELD_FACTOR;
    const double B = 2.0 * freq_tolerance + 1.0 / pulse_width;
    const double target_per_s = false_alarms_per_hour / 3600.0;
    double gamma = 10.0;
    for (int it = 0; it < 50; it++)
        gamma = std::log(c * gamma * B / target_per_s);
    return 10.0 * std::log10(std::max(gamma, 1.0));
}

double log_gamma_sf(int K, double g)
{
    double term = 1.0, sum = 1.0;
    for (int i = 1; i < K; i++) {
        term *= g / double(i);
        sum += term;
    }
    return -g + std::log(sum);
}

double fold_search_model::trials_per_second() const
{
    return B * periods * std::pow((1.0 + span_t) * (1.0 + span_f), K - 1);
}

// False folds per second on the dense search grid (docs/detector.md,
// "K-pulse mode"): c gamma B periods prod_k (1 + a span x)(...) P(Gamma(K) > gamma)
// with x = gamma / K, the level of one term when the sum reaches gamma; for
// K = 1 it is the single-pulse model c gamma B exp(-gamma)
double fold_search_model::log_rate(double g) const
{
    const double x = g / K;
    return std::log(FOLD_FIELD_FACTOR * g * B * periods) +
           (K - 1) * (std::log1p(FOLD_WINDOW_FACTOR * span_t * x) +
                      std::log1p(FOLD_WINDOW_FACTOR * span_f * x)) +
           log_gamma_sf(K, g);
}

// the K - 1 terms before a pulse emitted alone, its position and carrier
// known: only the period hypotheses and the windows are searched
double fold_search_model::log_p_anchor(double g) const
{
    const double x = g / (K - 1);
    return std::log(periods) +
           (K - 1) * (std::log1p(FOLD_WINDOW_FACTOR * span_t * x) +
                      std::log1p(FOLD_WINDOW_FACTOR * span_f * x)) +
           log_gamma_sf(K - 1, g);
}

double fold_search_model::threshold(double log_target) const
{
    double lo = double(K), hi = 500.0; // the rate falls with gamma above K
    for (int it = 0; it < 200; it++) {
        const double mid = 0.5 * (lo + hi);
        (log_rate(mid) > log_target ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
}

double fold_search_model::anchor_threshold(double p_false) const
{
    double lo = double(K - 1), hi = 500.0;
    for (int it = 0; it < 200; it++) {
        const double mid = 0.5 * (lo + hi);
        (log_p_anchor(mid) > std::log(p_false) ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
}

double fold_search_model::constituent_noise_p(double z) const
{
    return std::min(1.0, (1.0 + FOLD_WINDOW_FACTOR * span_t * z) *
                             (1.0 + FOLD_WINDOW_FACTOR * span_f * z) * std::exp(-z));
}

} // namespace gyrocopter
} // namespace gr
