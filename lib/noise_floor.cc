/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "noise_floor.h"
#include <algorithm>
#include <cmath>

namespace gr {
namespace gyrocopter {

namespace {

// how many of x[0 .. n) are below v, and how many at or below it (vectorised)
__attribute__((target_clones("avx2", "default"))) void
rank_of(const float* x, size_t n, float v, int& below, int& at_or_below)
{
    int lt = 0, le = 0;
    for (size_t j = 0; j < n; j++) {
        lt += x[j] < v;
        le += x[j] <= v;
    }
    below = lt;
    at_or_below = le;
}

} // namespace

// The element of rank n / 2 (what std::nth_element puts there): the value v
// with fewer than n / 2 + 1 values below it and more than n / 2 at or below
// it. Counting ranks costs n^2 / 2 vectorised compares on average, without
// the branch mispredictions of a partition (the costliest step of the noise
// floor: docs/detector.md "Units"); the value is the same.
float median_of_every_other(const float* pw, size_t nc, float* scratch)
{
    size_t nm = 0;
    for (size_t c = 0; c < nc; c += 2)
        scratch[nm++] = pw[c];
    const int k = int(nm / 2);
    for (size_t i = 0; i < nm; i++) {
        int below, at_or_below;
        rank_of(scratch, nm, scratch[i], below, at_or_below);
        if (below <= k && k < at_or_below)
            return scratch[i];
    }
    // (NaN cells order with nothing: the partition's answer)
    std::nth_element(scratch, scratch + k, scratch + nm);
    return scratch[k];
}

noise_floor::noise_floor(double hops_per_s)
    : d_alpha(1.0 / std::max(1.0, NOISE_TIME_CONSTANT_S * hops_per_s)),
      d_warmup_hops(int64_t(std::ceil(NOISE_WARMUP_S * hops_per_s)))
{
}

// Median over every other cell (adjacent zero-padded cells are correlated);
// the median of an exponential is ln 2 x its mean.
void noise_floor::update(const float* pw, size_t nc, int64_t hops)
{
    // after the warm-up the floor is updated every NOISE_EVERY hops (it moves
    // on a 1 s time constant; the median is the costliest step of a hop)
    if (!(hops <= d_warmup_hops || hops % NOISE_EVERY == 0))
        return;
    d_scratch.resize(nc / 2 + 1);
    double med = std::max(double(median_of_every_other(pw, nc, d_scratch.data())), 1e-30);
    double ln_mean = std::log(med / std::log(2.0));
    if (!d_init) {
        d_ln_nf = ln_mean;
        d_init = true;
    } else if (hops <= d_warmup_hops) {
        d_ln_nf += (ln_mean - d_ln_nf) / double(hops); // running mean
    } else {
        // clamped step: a burst of strong pulses or a wideband click cannot
        // drag the floor, slow gain changes are followed within ~1 s
        double step = std::clamp(ln_mean - d_ln_nf, -NOISE_MAX_STEP, NOISE_MAX_STEP);
        d_ln_nf += NOISE_EVERY * d_alpha * step;
    }
    d_nf = std::exp(d_ln_nf);
}

} // namespace gyrocopter
} // namespace gr
