/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "input screen" (docs/detector.md, "Bad input"): every input sample is
// classified as it enters the channeliser. NaN/Inf and absurd magnitudes are
// replaced by zero; they and runs of exact zeros mark invalid spans, kept as
// the channel-sample ranges they touch (for a decimation D and a prototype
// of P taps); clipped and over-range samples are counted.

#ifndef INCLUDED_GYROCOPTER_INPUT_SCREEN_H
#define INCLUDED_GYROCOPTER_INPUT_SCREEN_H

#include <gnuradio/gr_complex.h>
#include <cstdint>
#include <deque>
#include <utility>

namespace gr {
namespace gyrocopter {

// full scale is 1.0 in every format (ci16 is read as value / 32767, cf32 as
// UHD writes it): |I| or |Q| at or above CLIP_LEVEL is at full scale (the
// receiver clips); above OVER_RANGE_LEVEL beyond any format's full scale (a
// scaling error); above ABSURD_LEVEL a finite sample is replaced like a NaN
// (the float FFTs would overflow to Inf a few stages later)
constexpr float CLIP_LEVEL = 0.99f;
constexpr float OVER_RANGE_LEVEL = 1.01f;
constexpr float ABSURD_LEVEL = 1e15f;
// this many exact zeros in a row are a dead span (noise never does it: even
// ci16 noise of 1 LSB rms gives 0 + 0j in ~10 % of samples, so 64 in a row
// has a probability under 1e-60)
constexpr int64_t ZERO_RUN_MIN = 64;

class input_screen
{
public:
    input_screen(int decim, int prototype_taps) : d_decim(decim), d_P(prototype_taps) {}

    //! Copy n samples from `in` to `out` (which may be `in`), screening them:
    //! input index of in[0] is `first`. Bad samples are zero in `out`.
    void screen(const gr_complex* in, gr_complex* out, size_t n, int64_t first);

    //! any invalid channel sample in [lo, hi]?
    bool touches_invalid(int64_t lo, int64_t hi) const;
    bool any_invalid() const { return !d_invalid.empty(); }
    //! forget the ranges that end before channel sample `oldest`
    void forget_before(int64_t oldest);
    //! input samples [begin, end) are invalid
    void mark_invalid_input(int64_t begin, int64_t end);

    uint64_t samples() const { return d_samples_in; }
    uint64_t nonfinite() const { return d_nonfinite; }
    uint64_t clipped() const { return d_clipped; }
    uint64_t over_range() const { return d_over_range; }
    //! samples in runs of >= ZERO_RUN_MIN exact zeros, and the runs (the open one too)
    uint64_t zero_samples() const;
    uint64_t zero_spans() const;
    //! largest finite |I| or |Q| seen
    float max_abs() const { return d_max_abs; }

private:
    void end_zero_run(int64_t end);

    int d_decim, d_P;
    uint64_t d_samples_in = 0, d_nonfinite = 0, d_clipped = 0, d_over_range = 0;
    uint64_t d_zero_samples = 0, d_zero_spans = 0; // closed runs
    int64_t d_zero_run = 0, d_zero_run_start = 0;  // the current run of zeros
    float d_max_abs = 0.0f;
    // invalid channel-sample ranges [first, last], sorted and disjoint
    std::deque<std::pair<int64_t, int64_t>> d_invalid;
};

} // namespace gyrocopter
} // namespace gr

#endif
