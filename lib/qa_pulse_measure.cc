/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the pulse measurement on a buffered channel.

#include "math_constants.h"
#include "pulse_measure.h"
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <random>
#include <vector>

using namespace gr::gyrocopter;

namespace {
const double FS_D = 250e3 / 16, T = 0.018;

// a channel of weak noise with a rectangular tone pulse of `len` samples
// starting at channel sample `start` (global index = buffer index + base)
std::vector<gr_complex> channel(int64_t start, int len, double f, float A)
{
    std::mt19937 rng(5);
    std::normal_distribution<float> g(0.0f, 0.01f);
    std::vector<gr_complex> x(4000);
    for (auto& v : x)
        v = gr_complex(g(rng), g(rng));
    for (int i = 0; i < len; i++)
        x[size_t(start + i)] += std::polar(A, float(2.0 * PI * f * i / FS_D + 1.0));
    return x;
}
} // namespace

BOOST_AUTO_TEST_CASE(time_carrier_amplitude_and_width_of_a_clean_pulse)
{
    matched_filter mf(FS_D, T);
    const int N2 = mf.window();
    const int64_t start = 1500;
    const double f = 103.0; // between cells
    const float A = 0.2f;
    const auto x = channel(start, N2, f, A);
    const channel_view ch{ x.data(), 0, int64_t(x.size()) };
    input_screen screen(1, 1);
    const double f0 = std::round(f / mf.cell_hz()) * mf.cell_hz();
    // the coarse peak a few hops off
    const pulse_measurement m = measure_pulse(mf, ch, screen, start + N2 - 1 + 3 * mf.hop(), f0,
                                              N2 / 2, true, T, 0.5, 2.0);
    BOOST_REQUIRE_EQUAL(int(m.status), int(pulse_measurement::OK));
    BOOST_CHECK_SMALL(m.centre - (double(start) + 0.5 * (N2 - 1)), 1.0);
    BOOST_CHECK_SMALL(m.freq - f, 0.3 * mf.cell_hz());
    BOOST_CHECK_CLOSE(m.power, double(A) * A * N2 * N2, 3.0);
    BOOST_CHECK_CLOSE(m.width_s, T, 10.0);
}

BOOST_AUTO_TEST_CASE(width_limits_differ_for_single_pulses_and_constituents)
{
    matched_filter mf(FS_D, T);
    const int N2 = mf.window();
    const int64_t start = 1200;
    const int len = int(2.5 * N2); // 2.5 T: too long alone, not for a fold
    const auto x = channel(start, len, 0.0, 0.2f);
    const channel_view ch{ x.data(), 0, int64_t(x.size()) };
    input_screen screen(1, 1);
    const int64_t peak = start + len / 2 + N2 / 2;
    const pulse_measurement single =
        measure_pulse(mf, ch, screen, peak, 0.0, N2 / 2, true, T, 0.5, 2.0);
    BOOST_CHECK_EQUAL(int(single.status), int(pulse_measurement::WIDTH_SINGLE));
    BOOST_CHECK_CLOSE(single.width_s, 2.5 * T, 10.0);
    const pulse_measurement folded =
        measure_pulse(mf, ch, screen, peak, 0.0, mf.hop(), false, T, 0.5, 2.0);
    BOOST_CHECK_EQUAL(int(folded.status), int(pulse_measurement::OK));
}

BOOST_AUTO_TEST_CASE(a_pulse_touching_invalid_input_is_dropped)
{
    matched_filter mf(FS_D, T);
    const int N2 = mf.window();
    const int64_t start = 1500;
    const auto x = channel(start, N2, 0.0, 0.2f);
    const channel_view ch{ x.data(), 0, int64_t(x.size()) };
    input_screen screen(1, 1);
    screen.mark_invalid_input(start + N2 + mf.hop() / 2, start + N2 + mf.hop() / 2 + 1);
    const pulse_measurement m =
        measure_pulse(mf, ch, screen, start + N2 - 1, 0.0, N2 / 2, true, T, 0.5, 2.0);
    BOOST_CHECK_EQUAL(int(m.status), int(pulse_measurement::INVALID_INPUT));
    // far from it the same pulse is measured
    input_screen far(1, 1);
    far.mark_invalid_input(start + 3 * N2, start + 3 * N2 + 1);
    BOOST_CHECK_EQUAL(int(measure_pulse(mf, ch, far, start + N2 - 1, 0.0, N2 / 2, true, T, 0.5,
                                        2.0).status),
                      int(pulse_measurement::OK));
}

BOOST_AUTO_TEST_CASE(refined_power_recovers_the_grid_straddle_loss)
{
    matched_filter mf(FS_D, T);
    const int N2 = mf.window();
    const int half = mf.hop() / 2;
    const int64_t start = 1500;
    // half a cell off the grid in frequency, half a hop in time: the grid
    // point sees (1 - h / (2 N2))^2 sinc^2(cell / 2 T) = 0.83 of the energy
    const double f0 = 7.0 * mf.cell_hz();
    const double f = f0 + 0.5 * mf.cell_hz();
    const float A = 0.2f;
    const auto x = channel(start, N2, f, A);
    const channel_view ch{ x.data(), 0, int64_t(x.size()) };
    const double ideal = double(A) * A * N2 * N2;
    const int64_t grid_end = start + N2 - 1 + half;
    const double grid = mf.window_power(ch.at(grid_end - N2 + 1), f0, nullptr);
    BOOST_CHECK_LT(grid, 0.87 * ideal);
    const double refined = refined_power(mf, ch, grid_end, f0, half);
    // (the noise moves it by ~1 %)
    BOOST_CHECK_CLOSE(refined, ideal, 2.5);
    // and never below the grid point's own power
    BOOST_CHECK_GE(refined, grid);
    // a span not buffered: nothing
    BOOST_CHECK_EQUAL(refined_power(mf, ch, int64_t(x.size()) + N2, f0, half), 0.0);
}
