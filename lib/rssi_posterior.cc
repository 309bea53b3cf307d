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
#include <vector>

namespace gr {
namespace gyrocopter {

namespace {

// above this z - search gain the posterior is a narrow Gaussian: its moments
// in closed form
constexpr double CLOSED_FORM_ZE = 2000.0;
constexpr double DB_PER_NEPER = 4.342944819032518; // 10 / ln 10

// posterior mean and sd of 10 log10 rho given ze = z - search gain, on a grid
// in ln rho (the prior is flat there)
void posterior_db(double ze, double& mean_db, double& sd_db)
{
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
        const double db = DB_PER_NEPER * (l0 + (l1 - l0) * i / (N - 1));
        sw += w;
        s1 += w * db;
        s2 += w * db * db;
    }
    mean_db = s1 / sw;
    sd_db = std::sqrt(std::max(s2 / sw - mean_db * mean_db, 0.0));
}

// The posterior mean as a function of ze: tabulated once over ln ze (it is
// smooth there), the closed form above CLOSED_FORM_ZE
class mean_table
{
public:
    static constexpr int N = 1024;
    static constexpr double LN_LO = -6.907755278982137; // ln 1e-3, the floor of ze
    mean_table()
    {
        const double ln_hi = std::log(CLOSED_FORM_ZE);
        d_step = (ln_hi - LN_LO) / (N - 1);
        d_mean.resize(N);
        for (int i = 0; i < N; i++) {
            double sd;
            posterior_db(std::exp(LN_LO + d_step * i), d_mean[size_t(i)], sd);
        }
    }
    double at(double ze) const
    {
        if (ze > CLOSED_FORM_ZE)
            return 10.0 * std::log10(ze - 1.0);
        const double u = (std::log(std::max(ze, 1e-3)) - LN_LO) / d_step;
        const int i = std::clamp(int(u), 0, N - 2);
        const double f = std::clamp(u - i, 0.0, 1.0);
        return d_mean[size_t(i)] + f * (d_mean[size_t(i) + 1] - d_mean[size_t(i)]);
    }

private:
    double d_step;
    std::vector<double> d_mean;
};

const mean_table& posterior_means()
{
    static const mean_table table; // (built once, thread-safe)
    return table;
}

} // namespace

// z given rho = E/N0 is Rician: p(z | rho) = exp(-(z + rho)) I0(2 sqrt(z rho)),
// i.e. E[z] = 1 + rho (the noise bias that power subtraction removes) and
// var z = 1 + 2 rho. At high SNR the estimate tends to 10 log10(z - 1) and
// its error to the Cramer-Rao 8.69 / sqrt(2 rho); near the threshold the
// posterior mean corrects the upward bias of noise-lucky detections.
rssi_estimate rssi_from_power(double z)
{
    rssi_estimate r;
    r.snr_db = 10.0 * std::log10(std::max(z - 1.0, 1e-3));
    const double ze = std::max(z - RSSI_SEARCH_GAIN, 1e-3);
    double mean_db, sd_db;
    if (ze > CLOSED_FORM_ZE) {
        const double rho = ze - 1.0;
        mean_db = 10.0 * std::log10(rho);
        sd_db = DB_PER_NEPER_AMPLITUDE / std::sqrt(2.0 * rho) * std::sqrt(1.0 + 0.5 / rho);
        r.rho_posterior_sd_db = sd_db;
    } else {
        posterior_db(ze, mean_db, sd_db);
        r.rho_posterior_sd_db = sd_db;
        sd_db = rssi_spread_db(mean_db);
    }
    r.rho_db = mean_db;
    r.rho_sd_db = sd_db;
    r.noise_p = std::exp(-z);
    return r;
}

// The estimator's standard deviation at rho = 10^(rho_db / 10): the spread of
// the posterior mean m(ze') over ze' ~ Rician(rho) (z' less the search gain).
// (Not its rms error about rho: near the threshold the estimate's bias at one
// rho is the selection's, positive for the pulses a fold detected, negative
// over all pulses, which this model cannot know; docs/detector.md "RSSI at
// low SNR".)
double rssi_spread_db(double rho_db)
{
    const double rho = std::pow(10.0, rho_db / 10.0);
    if (rho + 1.0 > CLOSED_FORM_ZE)
        return DB_PER_NEPER_AMPLITUDE / std::sqrt(2.0 * rho) * std::sqrt(1.0 + 0.5 / rho);
    const mean_table& m = posterior_means();
    // the Rician's bulk: mean 1 + rho, sd sqrt(1 + 2 rho)
    constexpr int N = 256;
    const double mu = 1.0 + rho, s = std::sqrt(1.0 + 2.0 * rho);
    const double lo = std::max(0.0, mu - 9.0 * s), hi = mu + 12.0 * s;
    const double du = (hi - lo) / (N - 1);
    double lp[N], lmax = -1e300;
    for (int i = 0; i < N; i++) {
        const double u = lo + du * i;
        lp[i] = -(u + rho) + log_bessel_i0(2.0 * std::sqrt(u * rho));
        lmax = std::max(lmax, lp[i]);
    }
    double sw = 0.0, s1 = 0.0, s2 = 0.0;
    for (int i = 0; i < N; i++) {
        const double w = std::exp(lp[i] - lmax);
        const double e = m.at(lo + du * i) - rho_db; // (about rho_db: no cancellation)
        sw += w;
        s1 += w * e;
        s2 += w * e * e;
    }
    return std::sqrt(std::max(s2 / sw - (s1 / sw) * (s1 / sw), 0.0));
}

} // namespace gyrocopter
} // namespace gr
