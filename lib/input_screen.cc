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
#include <immintrin.h>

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

namespace {

// what one pass over the samples counts (docs/detector.md "Bad input")
struct screen_counts {
    uint32_t nonfinite = 0, bad = 0, over = 0, clip = 0, zero = 0, max_bits = 0;
};

constexpr uint32_t INF_BITS = 0x7f800000u;

// |v| of a float orders as its IEEE bits with the sign cleared (NaN and Inf
// above every finite value), and the larger of |I| and |Q| classifies a
// sample: the samples [i0, n) one at a time, copied from `in` to `out`
void count_scalar(const float* in, float* out, size_t i0, size_t n, screen_counts& k)
{
    const uint32_t absurd_bits = float_bits(ABSURD_LEVEL);
    const uint32_t over_bits = float_bits(OVER_RANGE_LEVEL);
    const uint32_t clip_bits = float_bits(CLIP_LEVEL);
    for (size_t i = i0; i < n; i++) {
        uint32_t a, b;
        std::memcpy(&a, in + 2 * i, sizeof a);
        std::memcpy(&b, in + 2 * i + 1, sizeof b);
        if (out != in) {
            out[2 * i] = in[2 * i];
            out[2 * i + 1] = in[2 * i + 1];
        }
        a &= 0x7fffffffu;
        b &= 0x7fffffffu;
        const uint32_t m = std::max(a, b);
        k.nonfinite += m >= INF_BITS;
        k.bad += m > absurd_bits; // NaN, Inf or absurd: replaced by the caller
        k.over += m > over_bits;
        k.clip += m >= clip_bits;
        k.zero += m == 0;
        k.max_bits = std::max(k.max_bits, m & (0u - uint32_t(m < INF_BITS))); // largest finite
    }
}

// the sum of the eight lanes, halved (each sample is counted in two)
__attribute__((target("avx2"))) uint32_t lanes_sum(__m256i x)
{
    alignas(32) uint32_t t[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(t), x);
    uint32_t s = 0;
    for (uint32_t u : t)
        s += u;
    return s / 2;
}

// The same with AVX2, four samples (eight 32-bit lanes) at a time, copying
// as it goes: each lane holds |I| or |Q|, the pair's maximum is taken with
// its neighbour (so every sample is counted twice, halved at the end)
__attribute__((target("avx2"))) void count_avx2(const float* in, float* out, size_t n,
                                                  screen_counts& k)
{
    const __m256i abs_mask = _mm256_set1_epi32(0x7fffffff);
    const __m256i inf_m1 = _mm256_set1_epi32(int32_t(INF_BITS - 1));
    const __m256i absurd = _mm256_set1_epi32(int32_t(float_bits(ABSURD_LEVEL)));
    const __m256i over = _mm256_set1_epi32(int32_t(float_bits(OVER_RANGE_LEVEL)));
    const __m256i clip_m1 = _mm256_set1_epi32(int32_t(float_bits(CLIP_LEVEL) - 1));
    const __m256i zero = _mm256_setzero_si256();
    __m256i n_nonfinite = zero, n_bad = zero, n_over = zero, n_clip = zero, n_zero = zero,
            mx = zero;
    const size_t n4 = n & ~size_t(3);
    for (size_t i = 0; i < n4; i += 4) {
        const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(in + 2 * i));
        if (out != in)
            _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + 2 * i), v);
        const __m256i a = _mm256_and_si256(v, abs_mask);
        // (the values are below 2^31: signed compares order them)
        const __m256i m = _mm256_max_epu32(a, _mm256_shuffle_epi32(a, 0xB1));
        const __m256i nonfinite = _mm256_cmpgt_epi32(m, inf_m1);
        n_nonfinite = _mm256_sub_epi32(n_nonfinite, nonfinite);
        n_bad = _mm256_sub_epi32(n_bad, _mm256_cmpgt_epi32(m, absurd));
        n_over = _mm256_sub_epi32(n_over, _mm256_cmpgt_epi32(m, over));
        n_clip = _mm256_sub_epi32(n_clip, _mm256_cmpgt_epi32(m, clip_m1));
        n_zero = _mm256_sub_epi32(n_zero, _mm256_cmpeq_epi32(m, zero));
        mx = _mm256_max_epu32(mx, _mm256_andnot_si256(nonfinite, m));
    }
    k.nonfinite += lanes_sum(n_nonfinite);
    k.bad += lanes_sum(n_bad);
    k.over += lanes_sum(n_over);
    k.clip += lanes_sum(n_clip);
    k.zero += lanes_sum(n_zero);
    alignas(32) uint32_t t[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(t), mx);
    for (uint32_t u : t)
        k.max_bits = std::max(k.max_bits, u);
    count_scalar(in, out, n4, n, k);
}

bool have_avx2()
{
    static const bool v = (__builtin_cpu_init(), __builtin_cpu_supports("avx2"));
    return v;
}

} // namespace

void input_screen::screen(const gr_complex* in, gr_complex* x, size_t n, int64_t first)
{
    // one pass: copy and classify (AVX2 where the CPU has it)
    screen_counts k;
    const float* fi = reinterpret_cast<const float*>(in);
    float* fo = reinterpret_cast<float*>(x);
    if (have_avx2())
        count_avx2(fi, fo, n, k);
    else
        count_scalar(fi, fo, 0, n, k);
    const float* f = fo;
    const uint32_t n_nonfinite = k.nonfinite, n_bad = k.bad, n_over = k.over, n_clip = k.clip,
                   n_zero = k.zero, mx = k.max_bits;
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
