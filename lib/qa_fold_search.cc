/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the K-pulse fold's plan and rows (docs/detector.md, "K-pulse mode").

#include "fold_search.h"
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <vector>

using namespace gr::gyrocopter;

namespace {
// the matched filter's grid at 250 kS/s (D = 16): N2 = 281, h2 = 35
const int N2 = 281, HOP2 = 35;
const double FS_D = 250e3 / 16, HOP_DT = HOP2 / FS_D, CELL = FS_D / 1024;
const int MAX_EVENT = int(std::ceil(3.0 * N2 / HOP2)) + 2;

fold_plan plan(int K, double period = 1.0)
{
    detector_config cfg;
    cfg.fold_pulses = K;
    cfg.fold_period_s = period;
    return plan_fold(cfg, HOP_DT, CELL, N2, HOP2, MAX_EVENT);
}

struct row_mark {
    int64_t at, first, last; // applied before row `at` is written
    uint8_t mark;
};

// rows 0 .. newest + lag + w with `value` in `cell` at the rows of `pulses`
// (else 0), `marks` applied as the core does (when their first row comes);
// the hit of the test with `newest` as the newest row
fold_rows::hit run(const fold_plan& p, fold_rows& f, const std::vector<int64_t>& pulses,
                   int cell, float value, int64_t newest, const std::vector<row_mark>& marks = {})
{
    const int nc = 20;
    fold_rows::hit got;
    std::vector<float> row(nc);
    for (int64_t r = 0; r <= newest + p.lag + p.w; r++) {
        for (const auto& m : marks)
            if (m.at == r)
                f.mark(m.first, m.last, m.mark);
        std::fill(row.begin(), row.end(), 0.0f);
        for (int64_t q : pulses)
            if (q == r)
                row[size_t(cell)] = value;
        f.write(r, row.data(), nullptr);
        const int64_t t = f.advance(r);
        if (t >= 0) {
            const fold_rows::hit h = f.test(t);
            if (t == newest)
                got = h;
        }
    }
    return got;
}
} // namespace

BOOST_AUTO_TEST_CASE(plan_counts_the_hypotheses_as_documented)
{
    // docs/detector.md: 3 period hypotheses for K = 4, 1 for K = 2, 7 for K = 8
    BOOST_CHECK_EQUAL(plan(4).offsets.size(), 3u);
    BOOST_CHECK_EQUAL(plan(2).offsets.size(), 1u);
    BOOST_CHECK_EQUAL(plan(8).offsets.size(), 7u);
    const fold_plan p = plan(4);
    // the middle hypothesis is the nominal period, in hops
    for (int k = 0; k < 4; k++)
        BOOST_CHECK_EQUAL(p.offsets[1][size_t(k)], std::llround(k * 1.0 / HOP_DT));
    // thresholds rise with the search and K; the cap is a weak pulse's share
    BOOST_CHECK_GT(plan(8).threshold, p.threshold);
    BOOST_CHECK_CLOSE(p.cap, p.threshold / 4, 1e-9);
    BOOST_CHECK_SMALL(p.model.log_rate(p.threshold) - std::log(0.5 * 6.0 / 3600.0), 1e-6);
    // one gyration apart: more rows kept, the same hypotheses
    BOOST_CHECK_GT(plan(4, 9.0).rows, 8 * p.rows);
}

BOOST_AUTO_TEST_CASE(a_train_on_the_period_sums_its_pulses)
{
    const fold_plan p = plan(4);
    fold_rows f(p, 20);
    const int64_t newest = p.offsets[1][3] + 50;
    std::vector<int64_t> pulses;
    for (int k = 0; k < 4; k++)
        pulses.push_back(newest - p.offsets[1][size_t(k)] + (k == 2 ? 1 : 0)); // one jittered a hop
    const fold_rows::hit h = run(p, f, pulses, 7, 5.0f, newest);
    BOOST_CHECK_CLOSE(h.sum, 20.0, 1e-6);
    BOOST_CHECK_EQUAL(h.cell, 7);
}

BOOST_AUTO_TEST_CASE(capped_and_excluded_rows)
{
    const fold_plan p = plan(4);
    const int64_t newest = p.offsets[1][3] + 50;
    std::vector<int64_t> pulses;
    for (int k = 0; k < 4; k++)
        pulses.push_back(newest - p.offsets[1][size_t(k)]);
    // an earlier pulse emitted alone counts at most the cap; an excluded one not at all
    fold_rows capped(p, 20);
    const float strong = float(2.0 * p.cap);
    BOOST_CHECK_CLOSE(run(p, capped, pulses, 3, strong, newest,
                          { { pulses[1] - 1, pulses[1] - 1, pulses[1] + 1, fold_rows::CAPPED } }).sum,
                      3.0 * strong + p.cap, 1e-4);
    fold_rows excluded(p, 20);
    BOOST_CHECK_CLOSE(run(p, excluded, pulses, 3, 4.0f, newest,
                          { { pulses[2] - 1, pulses[2] - 1, pulses[2] + 1, fold_rows::EXCLUDED } }).sum,
                      12.0, 1e-4);
    // an excluded newest row is not tested (marked after it was written, as
    // a rejected event's rows are)
    fold_rows newest_excluded(p, 20);
    BOOST_CHECK_EQUAL(run(p, newest_excluded, pulses, 3, 4.0f, newest,
                          { { newest + 2, newest - 1, newest + 1, fold_rows::EXCLUDED } })
                          .sum,
                      0.0);
}

BOOST_AUTO_TEST_CASE(a_broadband_row_is_excluded)
{
    const fold_plan p = plan(4);
    fold_rows f(p, 20);
    std::vector<float> row(20, 3.0f); // every cell over BROADBAND_CELL_LEVEL
    BOOST_CHECK(f.write(0, row.data(), nullptr));
    BOOST_CHECK_EQUAL(f.mark_of(0), fold_rows::EXCLUDED);
    std::fill(row.begin(), row.end(), 0.5f);
    row[4] = 30.0f;
    BOOST_CHECK(!f.write(1, row.data(), nullptr));
    BOOST_CHECK_EQUAL(f.mark_of(1), fold_rows::FREE);
}

BOOST_AUTO_TEST_CASE(fold_event_closes_after_quiet_with_its_peak)
{
    const fold_plan p = plan(4);
    fold_rows f(p, 20);
    fold_rows::hit peak;
    int64_t peak_row = -1;
    bool long_event = false;
    const double thr = p.threshold;
    const double sums[] = { thr * 1.1, thr * 1.5, thr * 1.2, 0, 0, 0, 0, 0 };
    int closed_at = -1;
    for (int i = 0; i < 8; i++) {
        fold_rows::hit h;
        h.sum = sums[i];
        h.cell = i;
        if (f.event(h, 100 + i, 3, MAX_EVENT, peak, peak_row, long_event)) {
            closed_at = i;
            break;
        }
    }
    BOOST_CHECK_EQUAL(closed_at, 6); // the 4th quiet row
    BOOST_CHECK_EQUAL(peak_row, 101);
    BOOST_CHECK_EQUAL(peak.cell, 1);
    BOOST_CHECK(!long_event);
}

BOOST_AUTO_TEST_CASE(the_hold_covers_a_folds_reach)
{
    // a train on the longest period hypothesis, its oldest pulse at the far
    // edge of its window, each pulse over as many rows as a pulse spans: the
    // fold closes at row `closed`; a pulse held hold_rows rows is released
    // at most up to row closed - hold_rows, which must leave the oldest
    // constituent half a pulse width (the core's order rule) and the hop its
    // measurement may move it, later
    for (double period : { 1.0, 9.0 }) {
        const fold_plan p = plan(4, period);
        fold_rows f(p, 20);
        const auto& off = p.offsets.back();
        const int64_t newest = off[3] + p.w + 50;
        std::vector<int64_t> starts;
        for (int k = 0; k < 4; k++)
            starts.push_back(newest - off[size_t(k)] - (k == 3 ? p.w : 0));
        std::vector<float> row(20);
        fold_rows::hit peak;
        int64_t peak_row = -1, closed = -1;
        bool long_event = false;
        for (int64_t r = 0; r <= newest + p.lag + p.w + 4 * p.x + MAX_EVENT && closed < 0; r++) {
            std::fill(row.begin(), row.end(), 0.0f);
            for (int64_t q : starts)
                if (r >= q && r < q + p.x)
                    row[5] = float(p.threshold / 3.0);
            f.write(r, row.data(), nullptr);
            const int64_t t = f.advance(r);
            if (t < 0)
                continue;
            if (f.event(f.test(t), t, N2 / (2 * HOP2), MAX_EVENT, peak, peak_row, long_event))
                closed = r;
        }
        BOOST_REQUIRE_GE(closed, 0);
        BOOST_CHECK(!long_event);
        const int64_t oldest = starts[3];
        BOOST_CHECK_GE(oldest - (closed - p.hold_rows), N2 / (2 * HOP2) + 1);
    }
}
