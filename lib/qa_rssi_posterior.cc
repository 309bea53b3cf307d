/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the RSSI posterior (docs/detector.md, "RSSI at low SNR").

#include "rssi_posterior.h"
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <complex>
#include <random>

using namespace gr::gyrocopter;

BOOST_AUTO_TEST_CASE(high_snr_tends_to_power_subtraction_and_cramer_rao)
{
    for (double rho : { 300.0, 1000.0, 1e4 }) {
        const double z = rho + 1.0 + RSSI_SEARCH_GAIN; // E[z] with the search gain
        const rssi_estimate r = rssi_from_power(z);
        BOOST_CHECK_SMALL(r.rho_db - 10.0 * std::log10(rho), 0.02);
        const double crb = DB_PER_NEPER_AMPLITUDE / std::sqrt(2.0 * rho);
        BOOST_CHECK_CLOSE(r.rho_sd_db, crb, 5.0);
        BOOST_CHECK_CLOSE(r.snr_db, 10.0 * std::log10(z - 1.0), 1e-9);
    }
    // both branches (grid, closed form) meet at ze = 2000
    const rssi_estimate a = rssi_from_power(2000.0 + RSSI_SEARCH_GAIN - 1e-6);
    const rssi_estimate b = rssi_from_power(2000.0 + RSSI_SEARCH_GAIN + 1e-6);
    BOOST_CHECK_SMALL(a.rho_db - b.rho_db, 0.01);
    BOOST_CHECK_CLOSE(a.rho_sd_db, b.rho_sd_db, 2.0);
}

BOOST_AUTO_TEST_CASE(low_snr_is_pulled_down_and_wider)
{
    double last = -1e9;
    for (double z = 8.0; z <= 40.0; z += 2.0) {
        const rssi_estimate r = rssi_from_power(z);
        // under the log-uniform prior the estimate stays at or above 0 dB and
        // rises with z; the posterior's spread exceeds the Cramer-Rao bound
        // of z - 1; near the folds' threshold (z <= 12) the estimate's own
        // spread (a tag's pulses at one range, shrunk by the prior) is
        // narrower than that posterior spread over tags at any distance
        BOOST_CHECK_GT(r.rho_db, last);
        BOOST_CHECK_GE(r.rho_db, 0.0);
        BOOST_CHECK_GT(r.rho_posterior_sd_db, DB_PER_NEPER_AMPLITUDE / std::sqrt(2.0 * (z - 1.0)));
        if (z <= 12.0)
            BOOST_CHECK_LT(r.rho_sd_db, r.rho_posterior_sd_db);
        BOOST_CHECK_GT(r.rho_sd_db, 0.5);
        BOOST_CHECK_CLOSE(r.noise_p, std::exp(-z), 1e-9);
        last = r.rho_db;
    }
}

// The reported sigma is the estimate's spread over pulses of one E/N0
// (docs/detector.md "RSSI at low SNR"): drawn z of a fixed rho (the search
// gain plus a Rician), the standard deviation of rho_db is what
// rssi_spread_db says there, and what a pulse estimated at that rho reports.
// The posterior sd (over tags at any distance) is wider at 3-8 dB (1.5x,
// 1.26x, 1.12x): the over-report the benchmark measured at 8 dB.
BOOST_AUTO_TEST_CASE(reported_sigma_is_the_spread_at_one_snr)
{
    std::mt19937_64 rng(25);
    std::normal_distribution<double> g(0.0, std::sqrt(0.5));
    for (double rho_db : { 3.0, 6.0, 8.0, 10.0, 14.0, 20.0 }) {
        const double rho = std::pow(10.0, rho_db / 10.0);
        constexpr int n = 20000;
        double s1 = 0.0, s2 = 0.0, post2 = 0.0;
        for (int i = 0; i < n; i++) {
            const std::complex<double> y(std::sqrt(rho) + g(rng), g(rng));
            const rssi_estimate r = rssi_from_power(RSSI_SEARCH_GAIN + std::norm(y));
            s1 += r.rho_db - rho_db;
            s2 += (r.rho_db - rho_db) * (r.rho_db - rho_db);
            post2 += r.rho_posterior_sd_db * r.rho_posterior_sd_db;
        }
        const double sd = std::sqrt(s2 / n - (s1 / n) * (s1 / n));
        // (the sd of 20000 draws is within 1-2 % of its expectation)
        BOOST_CHECK_CLOSE(rssi_spread_db(rho_db), sd, 4.0);
        // an estimate at this rho reports it
        const double z_at = RSSI_SEARCH_GAIN + 1.0 + rho;
        const rssi_estimate at = rssi_from_power(z_at);
        BOOST_CHECK_CLOSE(at.rho_sd_db, rssi_spread_db(at.rho_db), 1e-9);
        BOOST_TEST_MESSAGE("rho " << rho_db << " dB: sd " << sd << ", posterior sd "
                                  << std::sqrt(post2 / n));
        if (rho_db <= 8.0)
            BOOST_CHECK_GT(std::sqrt(post2 / n), 1.08 * sd);
    }
}
