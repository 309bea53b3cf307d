/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the false-alarm model's thresholds.

#include "false_alarm_model.h"
#include <boost/test/unit_test.hpp>
#include <cmath>

using namespace gr::gyrocopter;

BOOST_AUTO_TEST_CASE(single_pulse_threshold_solves_the_model)
{
    for (double rate : { 1.0, 6.0, 60.0 }) {
        const double tol = 2000.0, T = 0.018;
        const double g = std::pow(10.0, single_pulse_threshold_db(rate, tol, T) / 10.0);
        const double B = 2.0 * tol + 1.0 / T;
        BOOST_CHECK_CLOSE(FALSE_ALARM_FIELD_FACTOR * g * B * std::exp(-g) * 3600.0, rate, 1e-6);
    }
    // more false alarms allowed: a lower threshold
    BOOST_CHECK_LT(single_pulse_threshold_db(60.0, 2000.0, 0.018),
                   single_pulse_threshold_db(6.0, 2000.0, 0.018));
}

BOOST_AUTO_TEST_CASE(gamma_tail)
{
    BOOST_CHECK_CLOSE(log_gamma_sf(1, 7.0), -7.0, 1e-12);
    BOOST_CHECK_CLOSE(log_gamma_sf(2, 7.0), -7.0 + std::log(8.0), 1e-12);
    BOOST_CHECK_CLOSE(log_gamma_sf(3, 2.0), -2.0 + std::log(1.0 + 2.0 + 2.0), 1e-12);
}

BOOST_AUTO_TEST_CASE(fold_thresholds_solve_their_models)
{
    fold_search_model m;
    m.K = 4;
    m.B = 2.0 * 2000.0 + 1.0 / 0.018;
    m.periods = 1.5;
    m.span_t = 0.8;
    m.span_f = 0.0;
    const double target = std::log(3.0 / 3600.0);
    const double g = m.threshold(target);
    BOOST_CHECK_SMALL(m.log_rate(g) - target, 1e-6);
    BOOST_CHECK_GT(g, double(m.K));
    // the anchored fold (K - 1 terms, no time-frequency search) needs less
    const double ga = m.anchor_threshold(1e-3);
    BOOST_CHECK_SMALL(m.log_p_anchor(ga) - std::log(1e-3), 1e-6);
    BOOST_CHECK_LT(ga, g);
    BOOST_CHECK_CLOSE(m.trials_per_second(), m.B * m.periods * std::pow(1.8, 3), 1e-9);
    // a constituent's noise chance: e^-z widened by its search, capped at 1
    BOOST_CHECK_CLOSE(m.constituent_noise_p(10.0),
                      (1.0 + FOLD_WINDOW_FACTOR * 0.8 * 10.0) * std::exp(-10.0), 1e-9);
    BOOST_CHECK_EQUAL(m.constituent_noise_p(0.0), 1.0);
}
