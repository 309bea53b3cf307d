/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the CW mask and the cells' own floors.

#include "cw_mask.h"
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <random>
#include <vector>

using namespace gr::gyrocopter;

namespace {
const double HOPS_PER_S = 450.0;
const int NC = 100;
}

BOOST_AUTO_TEST_CASE(a_carrier_is_masked_with_its_sidelobes_a_pulse_is_not)
{
    std::mt19937 rng(3);
    std::exponential_distribution<float> e(1.0f);
    cw_mask m(NC, HOPS_PER_S);
    m.start(1.0);
    std::vector<float> pw(NC), pn(NC);
    const int carrier = 40, pulse_cell = 80;
    int best = -1;
    // 1 s of a carrier 30 dB over the noise in one cell
    for (int h = 0; h < int(HOPS_PER_S); h++) {
        for (auto& v : pw)
            v = e(rng);
        pw[carrier] = 1000.0f;
        m.normalise(pw.data(), 1.0, h, pn.data());
        best = m.update(pw.data(), pn.data(), 1.0);
    }
    BOOST_CHECK(m.any_masked());
    BOOST_CHECK_EQUAL(m.masked_cells(), 1);
    // guard: at least 2 cells, and 2/pi sqrt(L) for a carrier L x the noise mean
    const int g = int(std::ceil(SIDELOBE_CELLS * std::sqrt(1000.0 / std::log(2.0))));
    for (int c = carrier - 2; c <= carrier + 2; c++)
        BOOST_CHECK(m.guarded(c));
    BOOST_CHECK(!m.guarded(carrier + g + 3));
    BOOST_CHECK(best != carrier && (best < carrier - 2 || best > carrier + 2));
    // a pulse in another cell for one hop is the strongest unmasked cell
    for (auto& v : pw)
        v = e(rng);
    pw[carrier] = 1000.0f;
    pw[pulse_cell] = 200.0f;
    m.normalise(pw.data(), 1.0, 1000, pn.data());
    BOOST_CHECK_EQUAL(m.update(pw.data(), pn.data(), 1.0), pulse_cell);
}

BOOST_AUTO_TEST_CASE(a_weak_carrier_raises_its_cells_floor_not_the_others)
{
    std::mt19937 rng(4);
    std::exponential_distribution<float> e(1.0f);
    cw_mask m(NC, HOPS_PER_S);
    m.start(1.0);
    std::vector<float> pw(NC), pn(NC);
    // 60 s of a carrier 3 dB over the noise mean (under the mask) in cell 10
    for (int h = 0; h < int(60 * HOPS_PER_S); h++) {
        for (auto& v : pw)
            v = e(rng);
        pw[10] += 2.0f;
        m.normalise(pw.data(), 1.0, h, pn.data());
        m.update(pw.data(), pn.data(), 1.0);
    }
    BOOST_CHECK(!m.any_masked());
    // a unit power reads about 1 in a noise cell, about 1/3 in the carrier's
    std::vector<float> ones(NC, 1.0f);
    m.normalise(ones.data(), 1.0, 4 * 100000 + 1, pn.data()); // (not a floor-moving hop)
    BOOST_CHECK_CLOSE(pn[50], 1.0f, 1.0);
    BOOST_CHECK_LT(pn[10], 0.5f);
    BOOST_CHECK_GT(pn[10], 0.25f);
}
