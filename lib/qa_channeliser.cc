/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the overlap-save channeliser: a tone in a tag's band comes
// out of its channel at the right frequency, amplitude and continuous phase;
// a tone in another tag's band does not.

#include "channeliser.h"
#include "math_constants.h"
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <complex>

using namespace gr::gyrocopter;

namespace {
const double FS = 250e3, HALF_BAND = 2000.0 + 2.0 / 0.018;

// the channel output of `offset` for a unit tone at `tone` Hz over `blocks` blocks
std::vector<gr_complex> channel_of_tone(double offset, double tone, int blocks)
{
    channeliser c(FS, HALF_BAND);
    const channel_slice s = c.slice(offset);
    std::vector<gr_complex> out;
    int64_t n = 0;
    for (int b = 0; b < blocks; b++) {
        while (!c.full()) {
            const size_t take = std::min<size_t>(c.room(), 1000); // uneven pieces
            gr_complex* x = c.input_slot();
            for (size_t i = 0; i < take; i++, n++)
                x[i] = std::polar(1.0f, float(2.0 * PI * tone * double(n) / FS));
            c.commit(take);
        }
        c.transform();
        std::vector<gr_complex> y(size_t(c.outputs_per_block()));
        c.extract(s, y.data());
        out.insert(out.end(), y.begin(), y.end());
        c.advance();
    }
    return out;
}
} // namespace

BOOST_AUTO_TEST_CASE(tone_in_band_keeps_amplitude_frequency_and_phase)
{
    const double offset = 40e3, dtone = 700.0;
    channeliser c(FS, HALF_BAND);
    const channeliser_plan& p = c.plan();
    const channel_slice s = c.slice(offset);
    const std::vector<gr_complex> y = channel_of_tone(offset, offset + dtone, 6);
    // after the prototype's delay, |y| = 1 and y[m+1] / y[m] = exp(j 2 pi f D / fs)
    // with f the tone's offset from the slice's centre bin, across block edges too
    const double f = offset + dtone - double(s.k0) * FS / p.N;
    const std::complex<double> step = std::polar(1.0, 2.0 * PI * f / p.fs_d);
    for (size_t m = size_t(p.P / p.decim + 2); m + 1 < y.size(); m++) {
        BOOST_CHECK_CLOSE(std::abs(y[m]), 1.0f, 0.2);
        const std::complex<double> r = std::complex<double>(y[m + 1]) / std::complex<double>(y[m]);
        BOOST_CHECK_SMALL(std::abs(r - step), 2e-3);
    }
}

BOOST_AUTO_TEST_CASE(tone_of_another_tag_is_stopped)
{
    // a tone 20 kHz off (another tag's carrier) is 60 dB down in this channel
    const std::vector<gr_complex> y = channel_of_tone(40e3, 60e3, 4);
    double peak = 0.0;
    for (size_t m = 20; m < y.size(); m++)
        peak = std::max(peak, double(std::abs(y[m])));
    BOOST_CHECK_LT(20.0 * std::log10(peak), -60.0);
}

BOOST_AUTO_TEST_CASE(input_indices_follow_the_blocks)
{
    channeliser c(FS, HALF_BAND);
    const channeliser_plan& p = c.plan();
    // the first block starts with V samples of (zero) history
    BOOST_CHECK_EQUAL(c.next_input_index(), 0);
    BOOST_CHECK_EQUAL(c.room(), size_t(p.L));
    c.commit(c.room());
    BOOST_CHECK(c.full());
    c.transform();
    c.advance();
    BOOST_CHECK_EQUAL(c.next_input_index(), int64_t(p.L));
    BOOST_CHECK_EQUAL(c.blocks(), 1);
}
