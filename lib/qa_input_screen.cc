/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the bad-input screen (docs/detector.md, "Bad input").

#include "input_screen.h"
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <limits>
#include <vector>

using namespace gr::gyrocopter;

namespace {
std::vector<gr_complex> noise(size_t n)
{
    std::vector<gr_complex> x(n);
    for (size_t i = 0; i < n; i++)
        x[i] = gr_complex(0.01f * float((i * 7919) % 101) - 0.5f, 0.3f);
    return x;
}
} // namespace

BOOST_AUTO_TEST_CASE(clean_input_is_copied_and_counted_only)
{
    input_screen s(16, 33);
    std::vector<gr_complex> x = noise(1000), y(1000);
    s.screen(x.data(), y.data(), x.size(), 0);
    BOOST_CHECK(x == y);
    BOOST_CHECK_EQUAL(s.samples(), 1000u);
    BOOST_CHECK_EQUAL(s.nonfinite() + s.clipped() + s.over_range() + s.zero_samples(), 0u);
    BOOST_CHECK(!s.any_invalid());
    BOOST_CHECK_CLOSE(s.max_abs(), 0.5f, 1e-4);
}

BOOST_AUTO_TEST_CASE(nan_is_replaced_and_marks_the_channel_samples_it_touches)
{
    const int D = 16, P = 33;
    input_screen s(D, P);
    std::vector<gr_complex> x = noise(1000);
    x[500] = gr_complex(std::numeric_limits<float>::quiet_NaN(), 0.0f);
    x[600] = gr_complex(0.0f, 1e20f); // absurd: replaced like a NaN
    s.screen(x.data(), x.data(), x.size(), 1000);
    BOOST_CHECK_EQUAL(x[500], gr_complex(0, 0));
    BOOST_CHECK_EQUAL(x[600], gr_complex(0, 0));
    BOOST_CHECK_EQUAL(s.nonfinite(), 1u);
    BOOST_CHECK_EQUAL(s.over_range(), 1u); // the absurd one is finite and beyond full scale
    // input 1500 feeds channel samples ceil(1500 / D) .. (1500 + P - 1) / D
    BOOST_CHECK(s.touches_invalid(94, 94));
    BOOST_CHECK(s.touches_invalid((1500 + P - 1) / D, (1500 + P - 1) / D));
    BOOST_CHECK(!s.touches_invalid(0, 93));
    BOOST_CHECK(!s.touches_invalid((1600 + P - 1) / D + 1, 1000));
    s.forget_before(100000);
    BOOST_CHECK(!s.any_invalid());
}

BOOST_AUTO_TEST_CASE(zero_runs_across_calls_and_the_short_ones)
{
    input_screen s(1, 1);
    std::vector<gr_complex> x = noise(300);
    for (int i = 100; i < 163; i++) // 63 zeros, one short of ZERO_RUN_MIN: not a dead span
        x[size_t(i)] = 0;
    s.screen(x.data(), x.data(), x.size(), 0);
    BOOST_CHECK_EQUAL(s.zero_samples(), 0u);
    BOOST_CHECK(!s.any_invalid());
    // a run of 100 zeros split over three calls
    std::vector<gr_complex> a = noise(50), z(40, gr_complex(0, 0)), b = noise(50);
    for (int i = 30; i < 50; i++)
        a[size_t(i)] = 0;
    for (int i = 0; i < 40; i++)
        b[size_t(i)] = 0;
    s.screen(a.data(), a.data(), a.size(), 300);
    s.screen(z.data(), z.data(), z.size(), 350);
    s.screen(b.data(), b.data(), b.size(), 390);
    BOOST_CHECK_EQUAL(s.zero_samples(), 100u);
    BOOST_CHECK_EQUAL(s.zero_spans(), 1u);
    BOOST_CHECK(s.touches_invalid(330, 330));
    BOOST_CHECK(s.touches_invalid(429, 429));
    BOOST_CHECK(!s.touches_invalid(430, 10000));
    BOOST_CHECK(!s.touches_invalid(0, 329));
}

BOOST_AUTO_TEST_CASE(clipped_and_over_range_are_told_apart)
{
    input_screen s(1, 1);
    std::vector<gr_complex> x = { { 0.995f, 0.0f }, { 0.0f, -1.0f }, { 1.005f, 0.2f },
                                  { -1.5f, 0.0f },  { 0.5f, 0.5f } };
    s.screen(x.data(), x.data(), x.size(), 0);
    BOOST_CHECK_EQUAL(s.clipped(), 3u);
    BOOST_CHECK_EQUAL(s.over_range(), 1u);
    BOOST_CHECK_EQUAL(s.nonfinite(), 0u);
    BOOST_CHECK_CLOSE(s.max_abs(), 1.5f, 1e-5);
}

BOOST_AUTO_TEST_CASE(counts_agree_with_the_rules_sample_by_sample)
{
    // every class mixed at random positions, screened in uneven pieces, against
    // the rules of docs/detector.md "Bad input" applied one sample at a time
    std::vector<gr_complex> x(5003);
    uint32_t state = 12345;
    auto next = [&state]() { return (state = state * 1664525u + 1013904223u) >> 8; };
    const float levels[] = { 0.3f, 0.995f, 1.0f, 1.005f, 2.0f, 1e16f, 0.0f };
    for (auto& v : x) {
        const uint32_t r = next();
        float re = levels[r % 7] * ((r & 64) ? -1.0f : 1.0f), im = 0.1f;
        if (r % 97 == 0)
            re = std::numeric_limits<float>::infinity();
        if (r % 89 == 0)
            im = std::numeric_limits<float>::quiet_NaN();
        if (r % 7 == 6)
            im = 0.0f;
        v = gr_complex(re, im);
    }
    uint64_t nonfinite = 0, over = 0, clip = 0;
    for (const auto& v : x) {
        const float a = std::fabs(v.real()), b = std::fabs(v.imag());
        if (!std::isfinite(a) || !std::isfinite(b))
            nonfinite++;
        else if (std::max(a, b) > OVER_RANGE_LEVEL)
            over++;
        else if (std::max(a, b) >= CLIP_LEVEL)
            clip++;
    }
    input_screen s(4, 9);
    std::vector<gr_complex> y(x.size());
    for (size_t i = 0, step = 1; i < x.size(); i += step, step = step * 3 % 1001 + 1) {
        const size_t n = std::min(step, x.size() - i);
        s.screen(x.data() + i, y.data() + i, n, int64_t(i));
    }
    BOOST_CHECK_EQUAL(s.nonfinite(), nonfinite);
    BOOST_CHECK_EQUAL(s.over_range(), over);
    BOOST_CHECK_EQUAL(s.clipped(), clip);
    BOOST_CHECK_CLOSE(s.max_abs(), 1e16f, 1e-4);
    // the copy: every sample as it was, but the non-finite and absurd ones zero
    for (size_t i = 0; i < x.size(); i++) {
        const float a = std::fabs(x[i].real()), b = std::fabs(x[i].imag());
        if (a <= ABSURD_LEVEL && b <= ABSURD_LEVEL)
            BOOST_CHECK(y[i] == x[i]);
        else
            BOOST_CHECK(y[i] == gr_complex(0, 0));
    }
}
