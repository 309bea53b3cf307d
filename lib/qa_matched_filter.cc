/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the stage-2 matched filter.

#include "matched_filter.h"
#include "math_constants.h"
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <complex>
#include <stdexcept>
#include <string>
#include <vector>

using namespace gr::gyrocopter;

namespace {
const double FS_D = 250e3 / 16, T = 0.018, TOL = 2000.0;
}

BOOST_AUTO_TEST_CASE(cells_cover_the_tolerance_in_one_or_two_runs)
{
    matched_filter mf(FS_D, T);
    BOOST_CHECK_EQUAL(mf.window(), int(std::lround(T * FS_D)));
    BOOST_CHECK_GE(mf.transform(), 2 * mf.window());
    BOOST_CHECK_EQUAL(mf.hop(), mf.window() / 8);
    for (double delta_f : { 0.0, 37.0, -400.0 }) {
        const cell_set c = mf.cells(delta_f, TOL);
        BOOST_CHECK_GE(c.q.front() * mf.cell_hz(), delta_f - TOL);
        BOOST_CHECK_LT(c.q.front() * mf.cell_hz() - mf.cell_hz(), delta_f - TOL);
        BOOST_CHECK_LE(c.q.back() * mf.cell_hz(), delta_f + TOL);
        BOOST_CHECK_EQUAL(c.run1_len + c.run2_len, c.size());
        for (int i = 0; i < c.size(); i++)
            BOOST_CHECK_EQUAL(c.bins[size_t(i)], (c.q[size_t(i)] + mf.transform()) % mf.transform());
    }
}

BOOST_AUTO_TEST_CASE(a_tone_on_a_cell_peaks_there_with_the_coherent_gain)
{
    matched_filter mf(FS_D, T);
    const cell_set c = mf.cells(0.0, TOL);
    const int N2 = mf.window();
    const int target = c.size() / 3; // a negative frequency cell: the second run
    const double f = c.q[size_t(target)] * mf.cell_hz();
    const float A = 0.1f;
    std::vector<gr_complex> x(static_cast<size_t>(N2) + 0);
    for (int i = 0; i < N2; i++)
        x[size_t(i)] = std::polar(A, float(2.0 * PI * f * i / FS_D + 0.3));
    std::vector<float> pw(size_t(c.size()));
    mf.cell_powers(x.data(), c, pw.data());
    int best = 0;
    for (int i = 0; i < c.size(); i++)
        if (pw[size_t(i)] > pw[size_t(best)])
            best = i;
    BOOST_CHECK_EQUAL(best, target);
    const double coherent = double(A) * A * N2 * N2;
    BOOST_CHECK_CLOSE(double(pw[size_t(target)]), coherent, 0.01);
    // the direct sum agrees with the FFT at the cell, and falls off beside it
    gr_complex S;
    BOOST_CHECK_CLOSE(mf.window_power(x.data(), f, &S), coherent, 0.01);
    BOOST_CHECK_CLOSE(double(std::norm(S)), coherent, 0.01);
    BOOST_CHECK_LT(mf.window_power(x.data(), f + FS_D / N2, nullptr), 1e-6 * coherent);
}

BOOST_AUTO_TEST_CASE(too_short_a_pulse_names_the_parameter)
{
    BOOST_CHECK_THROW(matched_filter(FS_D, 2.0 / FS_D), std::invalid_argument);
    // a transform beyond MAX_FFT_POINTS is refused before it is planned
    try {
        matched_filter(1e7, 1.0);
        BOOST_ERROR("no error for a 2^25-point matched filter");
    } catch (const std::invalid_argument& e) {
        BOOST_CHECK(std::string(e.what()).find("'pulse_width'") != std::string::npos);
    }
}

BOOST_AUTO_TEST_CASE(a_band_narrower_than_a_cell_may_hold_none)
{
    // between two cells, a tolerance of a tenth of one: no cell, empty runs
    // (the caller refuses it naming freq_tolerance; this read bins.front())
    matched_filter mf(FS_D, T);
    const cell_set c = mf.cells(0.3 * mf.cell_hz(), 0.1 * mf.cell_hz());
    BOOST_CHECK_EQUAL(c.size(), 0);
    BOOST_CHECK_EQUAL(c.run1_len + c.run2_len, 0);
    // half a cell always holds one
    BOOST_CHECK_GE(mf.cells(0.3 * mf.cell_hz(), 0.5 * mf.cell_hz()).size(), 1);
}

BOOST_AUTO_TEST_CASE(phasor_table_gives_the_same_bits)
{
    matched_filter mf(FS_D, T);
    std::vector<gr_complex> x(static_cast<size_t>(mf.window()) + 0);
    for (size_t i = 0; i < x.size(); i++)
        x[i] = gr_complex(std::sin(0.37f * float(i)), std::cos(1.3f * float(i * i % 17)));
    for (double f : { 0.0, 13.7, -1234.5 }) {
        const auto w = mf.phasors(f);
        BOOST_CHECK_EQUAL(mf.window_power(x.data(), w.data()), mf.window_power(x.data(), f, nullptr));
    }
}

BOOST_AUTO_TEST_CASE(the_hop_and_its_grid_loss)
{
    // a tone half a cell off the grid, the window half a hop off the pulse:
    // the grid's worst point, which grid_loss_db bounds from above (the two
    // losses taken apart; over the shorter overlap the sinc is a little wider)
    for (int hops : { 8, 4 }) {
        matched_filter mf(FS_D, T, hops);
        const int N2 = mf.window(), h = mf.hop();
        BOOST_CHECK_EQUAL(h, N2 / hops);
        BOOST_CHECK_CLOSE(mf.hops_per_s(), FS_D / h, 1e-9);
        const double f = 0.5 * mf.cell_hz();
        std::vector<gr_complex> x(size_t(2 * N2), gr_complex(0, 0));
        for (int n = 0; n < N2; n++)
            x[size_t(n)] = std::polar(1.0f, float(2.0 * PI * f * n / FS_D));
        // the window ending h / 2 after the pulse's last sample, at cell 0
        const double p = mf.window_power(x.data() + h / 2, 0.0, nullptr);
        const double loss_db = -10.0 * std::log10(p / (double(N2) * N2));
        BOOST_CHECK_LE(loss_db, mf.grid_loss_db() + 1e-9);
        BOOST_CHECK_GT(loss_db, mf.grid_loss_db() - 0.15);
    }
    // a coarser hop loses more
    BOOST_CHECK_GT(matched_filter(FS_D, T, 4).grid_loss_db(),
                   matched_filter(FS_D, T, 8).grid_loss_db() + 0.4);
    BOOST_CHECK_THROW(matched_filter(FS_D, T, 0), std::invalid_argument);
}

BOOST_AUTO_TEST_CASE(sliding_window_powers_match_the_direct_sums)
{
    matched_filter mf(FS_D, T);
    const int N2 = mf.window();
    const int n = 300; // past several restarts of the sliding sum
    std::vector<gr_complex> x(size_t(n + N2));
    uint32_t s = 12345;
    auto u = [&s]() { // (a fixed LCG: the same samples on every platform)
        s = s * 1664525u + 1013904223u;
        return float(s >> 8) / float(1u << 24) - 0.5f;
    };
    for (size_t i = 0; i < x.size(); i++)
        x[i] = gr_complex(u(), u()) + std::polar(0.3f, float(2.0 * PI * 123.0 * double(i) / FS_D));
    for (double f : { 0.0, 123.0, -777.7 }) {
        const auto w = mf.phasors(f);
        std::vector<double> p(static_cast<size_t>(n));
        mf.window_powers(x.data(), n, w.data(), p.data());
        for (int k = 0; k < n; k++)
            BOOST_CHECK_CLOSE(p[size_t(k)], mf.window_power(x.data() + k, w.data()), 1e-8);
    }
}
