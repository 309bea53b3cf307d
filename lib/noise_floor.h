/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "noise floor" (docs/detector.md, step 3): one tag channel's noise mean
// of |Y|^2, from the median over every other in-band cell / ln 2: a running
// mean over the warm-up, then a log-domain EMA with a clamped step, updated
// every NOISE_EVERY hops.

#ifndef INCLUDED_GYROCOPTER_NOISE_FLOOR_H
#define INCLUDED_GYROCOPTER_NOISE_FLOOR_H

#include <cstddef>
#include <cstdint>
#include <vector>

namespace gr {
namespace gyrocopter {

// Time constant of the noise floor's log-domain EMA (docs/detector.md, step 3)
constexpr double NOISE_TIME_CONSTANT_S = 1.0;
// Largest step of the noise floor's EMA input per update (neper)
constexpr double NOISE_MAX_STEP = 0.3;
// The floor is a running mean over this first span of each channel
constexpr double NOISE_WARMUP_S = 0.25;
// After the warm-up the noise median is taken every NOISE_EVERY hops
constexpr int NOISE_EVERY = 4;

//! the median of every other value of pw[0 .. nc) (scratch: nc / 2 + 1 floats)
float median_of_every_other(const float* pw, size_t nc, float* scratch);

class noise_floor
{
public:
    //! hops_per_s: the matched filter's hops per second
    explicit noise_floor(double hops_per_s);

    //! hop number `hops` (1, 2, ...) with cell powers pw[0 .. nc)
    void update(const float* pw, size_t nc, int64_t hops);
    //! the noise mean of |Y|^2 (valid once ready())
    double mean() const { return d_nf; }
    bool ready() const { return d_init; }
    int64_t warmup_hops() const { return d_warmup_hops; }

private:
    double d_alpha;
    int64_t d_warmup_hops;
    double d_ln_nf = 0.0, d_nf = 0.0;
    bool d_init = false;
    std::vector<float> d_scratch;
};

} // namespace gyrocopter
} // namespace gr

#endif
