/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the per-channel noise floor.

#include "noise_floor.h"
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <random>
#include <vector>

using namespace gr::gyrocopter;

namespace {
const double HOPS_PER_S = 450.0;
const size_t NC = 175;

std::vector<float> exponential_cells(std::mt19937& rng, double mean)
{
    std::exponential_distribution<float> e(float(1.0 / mean));
    std::vector<float> pw(NC);
    for (auto& v : pw)
        v = e(rng);
    return pw;
}
} // namespace

BOOST_AUTO_TEST_CASE(median_over_every_other_cell)
{
    std::vector<float> pw = { 5, 100, 1, 100, 3, 100, 2, 100, 4 }, scratch(8);
    BOOST_CHECK_EQUAL(median_of_every_other(pw.data(), pw.size(), scratch.data()), 3.0f);
}

BOOST_AUTO_TEST_CASE(floor_estimates_the_noise_mean)
{
    std::mt19937 rng(1);
    noise_floor nf(HOPS_PER_S);
    BOOST_CHECK(!nf.ready());
    for (int64_t h = 1; h <= 2000; h++) {
        auto pw = exponential_cells(rng, 3.0);
        nf.update(pw.data(), pw.size(), h);
    }
    BOOST_CHECK(nf.ready());
    BOOST_CHECK_CLOSE(nf.mean(), 3.0, 5.0);
}

BOOST_AUTO_TEST_CASE(pulses_cannot_drag_the_floor_and_gain_changes_are_followed)
{
    std::mt19937 rng(2);
    noise_floor nf(HOPS_PER_S);
    int64_t h = 1;
    for (; h <= 1000; h++) {
        auto pw = exponential_cells(rng, 1.0);
        nf.update(pw.data(), pw.size(), h);
    }
    const double before = nf.mean();
    // a burst of 20 hops where every cell is 1000 x the noise
    for (int i = 0; i < 20; i++, h++) {
        std::vector<float> pw(NC, 1000.0f);
        nf.update(pw.data(), pw.size(), h);
    }
    // each update every NOISE_EVERY hops moves ln(floor) by at most
    // NOISE_EVERY x alpha x NOISE_MAX_STEP
    const double max_step = NOISE_MAX_STEP * NOISE_EVERY / (NOISE_TIME_CONSTANT_S * HOPS_PER_S);
    BOOST_CHECK_LE(std::log(nf.mean() / before), 5.0 * max_step + 1e-12);
    // a gain step of +3 dB is followed within a few seconds
    for (int i = 0; i < int(4 * HOPS_PER_S); i++, h++) {
        auto pw = exponential_cells(rng, 2.0);
        nf.update(pw.data(), pw.size(), h);
    }
    BOOST_CHECK_CLOSE(nf.mean(), 2.0, 6.0);
}
