/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the pulse hold (docs/detector.md "Held folds"): held pulses
// leave in time order once their hold has run out, and two overlapping folds
// one gyration apart leave as their union with nothing out of order.

#include "fold_search.h"
#include "pulse_hold.h"
#include <boost/test/unit_test.hpp>
#include <algorithm>
#include <cmath>
#include <vector>

using namespace gr::gyrocopter;

namespace {
// the matched filter's grid at 250 kS/s in K-pulse mode (D = 16): N2 = 281,
// h2 = N2 / 8 = 35
const int N2 = 281, HOP2 = 35;
const double FS_D = 250e3 / 16, HOP_DT = HOP2 / FS_D, CELL = FS_D / 1024;
const int MAX_EVENT = int(std::ceil(3.0 * N2 / HOP2)) + 2;

detection at(double centre, int tag = 0)
{
    detection d{};
    d.tag = tag;
    d.center_sample = centre;
    return d;
}

// Two folds of K = 4 pulses one gyration (9 s) apart, the second (a
// neighbouring antenna angle) `lag_s` after the first: each fold's pulses are
// held when it closes (`delay` rows after its newest pulse's row, what
// fold_rows takes to decide; the fold found them, fold_found), pulses are
// released once they are wait_rows(row, hold_rows) old, and a pulse joins the
// output only if it comes at least half a pulse width after the last one out
// (the core's order rule). Rows stand in for sample times. Returns the pulses
// out in order; `dropped` counts those the order rule refused.
std::vector<double> two_folds(const fold_plan& p, int64_t hold_rows, double lag_s, int& dropped)
{
    const auto& off = p.offsets[p.offsets.size() / 2];
    const int64_t delay = p.lag + p.w + N2 / (2 * HOP2) + 1;
    const int64_t newest_a = off[3] + 100;
    const int64_t newest_b = newest_a + std::llround(lag_s / HOP_DT);
    const double half = 0.5 * N2 / HOP2; // half a pulse width, in rows
    pulse_hold hold;
    std::vector<double> out;
    dropped = 0;
    for (int64_t row = 0; row <= newest_b + delay + hold_rows + 1; row++) {
        for (int64_t newest : { newest_a, newest_b }) {
            if (row != newest + delay)
                continue;
            double last = hold.any_left() ? hold.last_left() : -1e300;
            for (int k = 3; k >= 0; k--) {
                const double c = double(newest - off[size_t(k)]);
                if (c < last + half) {
                    dropped++;
                    continue;
                }
                hold.hold(at(c));
                last = c;
            }
            hold.fold_found(row);
        }
        std::vector<detection> released;
        hold.release(double(row - hold.wait_rows(row, hold_rows)), false, released);
        for (const auto& d : released) {
            hold.left(d);
            out.push_back(d.center_sample);
        }
    }
    std::vector<detection> rest;
    hold.release(0.0, true, rest);
    for (const auto& d : rest)
        out.push_back(d.center_sample);
    return out;
}
} // namespace

BOOST_AUTO_TEST_CASE(held_pulses_leave_in_time_order_up_to_the_bound)
{
    pulse_hold h;
    BOOST_CHECK(!h.any_left());
    detection first = at(100.0), second = at(100.0);
    first.rssi_dbfs = -1.0;
    second.rssi_dbfs = -2.0;
    h.hold(at(500.0));
    h.hold(first);
    h.hold(at(300.0));
    h.hold(second);
    std::vector<detection> out;
    BOOST_CHECK_EQUAL(h.release(300.0, false, out), 3u);
    BOOST_REQUIRE_EQUAL(out.size(), 3u);
    BOOST_CHECK_EQUAL(out[0].rssi_dbfs, -1.0); // one centre: in the order held
    BOOST_CHECK_EQUAL(out[1].rssi_dbfs, -2.0);
    BOOST_CHECK_EQUAL(out[2].center_sample, 300.0);
    BOOST_CHECK_EQUAL(h.held(), 1u);
    for (const auto& d : out)
        h.left(d);
    BOOST_CHECK(h.any_left());
    BOOST_CHECK_EQUAL(h.last_left(), 300.0);
    // nothing more before the bound; everything at the end of the stream
    BOOST_CHECK_EQUAL(h.release(499.0, false, out), 0u);
    BOOST_CHECK_EQUAL(h.release(0.0, true, out), 1u);
    BOOST_CHECK_EQUAL(out.back().center_sample, 500.0);
    BOOST_CHECK_EQUAL(h.held(), 0u);
    // a pulse that left without a hold counts as well, and never moves it back
    h.left(at(700.0));
    h.left(at(650.0));
    BOOST_CHECK_EQUAL(h.last_left(), 700.0);
}

BOOST_AUTO_TEST_CASE(overlapping_gyration_folds_leave_as_their_union)
{
    detector_config cfg;
    cfg.fold_pulses = 4;
    cfg.fold_period_s = 9.0;
    const fold_plan p = plan_fold(cfg, HOP_DT, CELL, N2, HOP2, MAX_EVENT);
    for (double lag_s : { 1.0, 1.5, 2.0, 8.0 }) {
        int dropped = -1;
        const std::vector<double> out = two_folds(p, p.hold_rows, lag_s, dropped);
        BOOST_CHECK_EQUAL(dropped, 0);
        BOOST_CHECK_EQUAL(out.size(), 8u);
        BOOST_CHECK(std::is_sorted(out.begin(), out.end()));
        // without the hold the second fold's older pulses are out of order
        // (3 of its 4 come before the first fold's newest)
        int dropped_unheld = -1;
        two_folds(p, 0, lag_s, dropped_unheld);
        BOOST_CHECK_EQUAL(dropped_unheld, 3);
    }
}

BOOST_AUTO_TEST_CASE(pulses_wait_only_while_folds_find_them)
{
    const int64_t reach = 1000;
    pulse_hold h;
    // a tag heard by single pulses alone: no wait
    BOOST_CHECK_EQUAL(h.wait_rows(0, reach), 0);
    BOOST_CHECK_EQUAL(h.wait_rows(50000, reach), 0);
    h.hold(at(49990.0));
    std::vector<detection> out;
    BOOST_CHECK_EQUAL(h.release(double(50000 - h.wait_rows(50000, reach)), false, out), 1u);
    // once a fold found a pulse, the reach, for the reach
    h.fold_found(60000);
    BOOST_CHECK_EQUAL(h.wait_rows(60000, reach), reach);
    BOOST_CHECK_EQUAL(h.wait_rows(60000 + reach, reach), reach);
    BOOST_CHECK_EQUAL(h.wait_rows(60001 + reach, reach), 0);
    h.hold(at(60500.0));
    BOOST_CHECK_EQUAL(h.release(double(60600 - h.wait_rows(60600, reach)), false, out), 0u);
    BOOST_CHECK_EQUAL(h.release(double(61500 - h.wait_rows(61500, reach)), false, out), 1u);
}

// A weak single pulse holds the tag's pulses for the reach, as a fold that
// found one does; a later one extends it, an earlier one cannot shorten it
BOOST_AUTO_TEST_CASE(a_weak_single_pulse_holds_like_a_fold)
{
    const int64_t reach = 1000;
    pulse_hold h;
    BOOST_CHECK_EQUAL(h.wait_rows(20000, reach), 0);
    h.weak_single(20000);
    BOOST_CHECK_EQUAL(h.wait_rows(20500, reach), reach);
    h.fold_found(20800);
    h.weak_single(20100); // (older than the fold's row: the hold runs from the fold's)
    BOOST_CHECK_EQUAL(h.wait_rows(21700, reach), reach);
    BOOST_CHECK_EQUAL(h.wait_rows(21801, reach), 0);
    h.hold(at(21500.0));
    std::vector<detection> out;
    BOOST_CHECK_EQUAL(h.release(double(21600 - h.wait_rows(21600, reach)), false, out), 0u);
    BOOST_CHECK_EQUAL(h.release(double(21900 - h.wait_rows(21900, reach)), false, out), 1u);
}
