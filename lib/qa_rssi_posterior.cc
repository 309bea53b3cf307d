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
        // rises with z; its spread exceeds the Cramer-Rao bound of z - 1
        BOOST_CHECK_GT(r.rho_db, last);
        BOOST_CHECK_GE(r.rho_db, 0.0);
        BOOST_CHECK_GT(r.rho_sd_db, DB_PER_NEPER_AMPLITUDE / std::sqrt(2.0 * (z - 1.0)));
        BOOST_CHECK_CLOSE(r.noise_p, std::exp(-z), 1e-9);
        last = r.rho_db;
    }
}
