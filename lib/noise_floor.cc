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

float median_of_every_other(const float* pw, size_t nc, float* scratch)
{
    size_t nm = 0;
    for (size_t c = 0; c < nc; c += 2)
        scratch[nm++] = pw[c];
    std::nth_element(scratch, scratch + nm / 2, scratch + nm);
    return scratch[nm / 2];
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
