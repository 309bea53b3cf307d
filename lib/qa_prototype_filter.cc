/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the channeliser's geometry and Kaiser prototype.

#include "math_constants.h"
#include "prototype_filter.h"
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <complex>

using namespace gr::gyrocopter;

namespace {
// |H(f)| in dB of taps h at f (cycles per sample), by direct DTFT
double response_db(const std::vector<double>& h, double f)
{
    std::complex<double> acc(0, 0);
    for (size_t n = 0; n < h.size(); n++)
        acc += h[n] * std::polar(1.0, -2.0 * PI * f * double(n));
    return 20.0 * std::log10(std::abs(acc));
}
} // namespace

BOOST_AUTO_TEST_CASE(plan_sizes_are_consistent)
{
    const double half_band = 2000.0 + 2.0 / 0.018;
    for (double fs : { 250e3, 1e6, 3e6 }) {
        const channeliser_plan p = plan_channeliser(fs, half_band);
        // D a power of two, the largest keeping fs/D >= 4 x half_band
        BOOST_CHECK_EQUAL(p.decim & (p.decim - 1), 0);
        BOOST_CHECK_GE(p.fs_d, 4.0 * half_band);
        BOOST_CHECK_LT(p.fs_d / 2.0, 4.0 * half_band);
        BOOST_CHECK_EQUAL(p.P % 2, 1);
        BOOST_CHECK_EQUAL(p.N & (p.N - 1), 0);
        BOOST_CHECK_GE(p.N, 8 * p.P);
        BOOST_CHECK_EQUAL(p.L % p.decim, 0);
        BOOST_CHECK_EQUAL(p.L + p.V, p.N);
        BOOST_CHECK_GE(p.V, p.P - 1); // overlap-save needs P - 1 samples of history
        BOOST_CHECK_EQUAL(p.nsmall * p.decim, p.N);
    }
}

BOOST_AUTO_TEST_CASE(prototype_passes_the_tag_band_and_stops_the_alias_band)
{
    const double fs = 250e3, half_band = 2000.0 + 2.0 / 0.018;
    const channeliser_plan p = plan_channeliser(fs, half_band);
    const std::vector<double> h = kaiser_lowpass(p);
    BOOST_REQUIRE_EQUAL(int(h.size()), p.P);
    double sum = 0.0;
    for (size_t n = 0; n < h.size(); n++) {
        sum += h[n];
        BOOST_CHECK_CLOSE(h[n], h[h.size() - 1 - n], 1e-9); // linear phase
    }
    BOOST_CHECK_CLOSE(sum, 1.0, 1e-9);
    // flat over the tag's band (a pulse's RSSI does not depend on its carrier)
    for (double f = 0.0; f <= half_band; f += half_band / 8.0)
        BOOST_CHECK_SMALL(response_db(h, f / fs), 0.05);
    // what aliases into the channel (beyond fs_d - half_band) is 70 dB down
    for (double f = p.fs_d - half_band; f < fs / 2; f += 997.0)
        BOOST_CHECK_LT(response_db(h, f / fs), -PROTOTYPE_ATTENUATION_DB + 3.0);
}

BOOST_AUTO_TEST_CASE(bessel_functions)
{
    BOOST_CHECK_CLOSE(bessel_i0(0.0), 1.0, 1e-12);
    BOOST_CHECK_CLOSE(bessel_i0(1.0), 1.2660658777520082, 1e-9); // tabulated I0(1)
    // the asymptotic branch of ln I0 meets the series at x = 20
    BOOST_CHECK_CLOSE(log_bessel_i0(19.999999), log_bessel_i0(20.0), 1e-4);
    BOOST_CHECK_CLOSE(log_bessel_i0(5.0), std::log(bessel_i0(5.0)), 1e-12);
    BOOST_CHECK_EQUAL(next_pow2(1), 1);
    BOOST_CHECK_EQUAL(next_pow2(1025), 2048);
    BOOST_CHECK_EQUAL(next_pow2(1024), 1024);
    // 64-bit (an int overflowed and looped for ever past 2^30), capped at 2^62
    BOOST_CHECK_EQUAL(next_pow2((int64_t(1) << 40) + 1), int64_t(1) << 41);
    BOOST_CHECK_EQUAL(next_pow2(std::numeric_limits<int64_t>::max()), int64_t(1) << 62);
}

BOOST_AUTO_TEST_CASE(an_fft_beyond_the_bound_names_samp_rate)
{
    // 1e12 samples/s (it hung) and 2e8 with the narrowest tag band both need
    // more than MAX_FFT_POINTS; the bound itself is a plan
    for (double fs : { 1e12, 2e8 }) {
        try {
            plan_channeliser(fs, 2.5);
            BOOST_ERROR("no error for samp_rate " << fs);
        } catch (const std::invalid_argument& e) {
            BOOST_CHECK(std::string(e.what()).find("'samp_rate'") != std::string::npos);
        }
    }
    const channeliser_plan p = plan_channeliser(2e8, 2111.0);
    BOOST_CHECK_LE(int64_t(p.N), MAX_FFT_POINTS);
}
