/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "input_screen.h"
#include <algorithm>
#include <cmath>
#include <cstring>

namespace gr {
namespace gyrocopter {

namespace {

uint32_t float_bits(float v)
{
    uint32_t u;
    std::memcpy(&u, &v, sizeof u);
    return u;
}

float bits_float(uint32_t u)
{
    float v;
    std::memcpy(&v, &u, sizeof v);
    return v;
}

} // namespace

void input_screen::screen(const gr_complex* in, gr_complex* x, size_t n, int64_t first)
{
    if (x != in)
        std::memcpy(x, in, n * sizeof(gr_complex));
    const float* f = reinterpret_cast<const float*>(x);
    // one branch-free pass, vectorised by the compiler: |v| of a float orders
    // as its IEEE bits with the sign cleared (NaN and Inf above every finite
    // value), and the larger of |I| and |Q| classifies a sample
    constexpr uint32_t INF_BITS = 0x7f800000u;
    const uint32_t absurd_bits = float_bits(ABSURD_LEVEL);
    const uint32_t over_bits = float_bits(OVER_RANGE_LEVEL);
    const uint32_t clip_bits = float_bits(CLIP_LEVEL);
    uint32_t n_nonfinite = 0, n_bad = 0, n_over = 0, n_clip = 0, n_zero = 0, mx = 0;
    for (size_t i = 0; i < n; i++) {
        uint32_t a, b;
        std::memcpy(&a, f + 2 * i, sizeof a);
        std::memcpy(&b, f + 2 * i + 1, sizeof b);
        a &= 0x7fffffffu;
        b &= 0x7fffffffu;
        const uint32_t m = std::max(a, b);
        n_nonfinite += m >= INF_BITS;
        n_bad += m > absurd_bits; // NaN, Inf or absurd: replaced below
        n_over += m > over_bits;
        n_clip += m >= clip_bits;
        n_zero += m == 0;
        mx = std::max(mx, m & (0u - uint32_t(m < INF_BITS))); // largest finite
    }
    d_samples_in += n;
    d_nonfinite += n_nonfinite;
    d_over_range += n_over - n_nonfinite;
    d_clipped += n_clip - n_over;
    d_max_abs = std::max(d_max_abs, bits_float(mx));
    if (n_bad == 0 && n_zero == 0) {
        if (d_zero_run)
            end_zero_run(first);
        return;
    }
    if (n_bad == 0 && n_zero == n) {
        if (d_zero_run == 0)
            d_zero_run_start = first;
        d_zero_run += int64_t(n);
    } else {
        for (size_t i = 0; i < n; i++) {
            const float ar = std::fabs(f[2 * i]), ai = std::fabs(f[2 * i + 1]);
            const int64_t g = first + int64_t(i);
            if (!(ar <= ABSURD_LEVEL && ai <= ABSURD_LEVEL)) { // NaN, Inf or absurd
                x[i] = gr_complex(0.0f, 0.0f);
                if (d_zero_run)
                    end_zero_run(g);
                mark_invalid_input(g, g + 1);
            } else if (ar == 0.0f && ai == 0.0f) {
                if (d_zero_run++ == 0)
                    d_zero_run_start = g;
            } else if (d_zero_run) {
                end_zero_run(g);
            }
        }
    }
    // a run still open: what it covers so far is invalid (the block runs next)
    if (d_zero_run >= ZERO_RUN_MIN)
        mark_invalid_input(d_zero_run_start, first + int64_t(n));
}

// The current run of zeros ended before input index `end`.
void input_screen::end_zero_run(int64_t end)
{
    if (d_zero_run >= ZERO_RUN_MIN) {
        d_zero_samples += uint64_t(d_zero_run);
        d_zero_spans++;
        mark_invalid_input(d_zero_run_start, end);
    }
    d_zero_run = 0;
}

// Input samples [begin, end) are invalid: channel sample g is the prototype's
// output at input g D, made of inputs g D - P + 1 .. g D, so the channel
// samples ceil(begin / D) .. (end - 1 + P - 1) / D are affected.
void input_screen::mark_invalid_input(int64_t begin, int64_t end)
{
    const int64_t g0 = (std::max<int64_t>(begin, 0) + d_decim - 1) / d_decim;
    const int64_t g1 = (end - 1 + d_P - 1) / d_decim;
    if (!d_invalid.empty() && g0 <= d_invalid.back().second + 1)
        d_invalid.back().second = std::max(d_invalid.back().second, g1);
    else
        d_invalid.emplace_back(g0, g1);
}

bool input_screen::touches_invalid(int64_t lo, int64_t hi) const
{
    // ranges are sorted and disjoint: the last one starting at or before hi decides
    for (auto r = d_invalid.rbegin(); r != d_invalid.rend(); ++r) {
        if (r->first <= hi)
            return r->second >= lo;
    }
    return false;
}

void input_screen::forget_before(int64_t oldest)
{
    while (!d_invalid.empty() && d_invalid.front().second < oldest)
        d_invalid.pop_front();
}

uint64_t input_screen::zero_samples() const
{
    return d_zero_samples + (d_zero_run >= ZERO_RUN_MIN ? uint64_t(d_zero_run) : 0);
}

uint64_t input_screen::zero_spans() const
{
    return d_zero_spans + (d_zero_run >= ZERO_RUN_MIN ? 1 : 0);
}

} // namespace gyrocopter
} // namespace gr
