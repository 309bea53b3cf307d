/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "cw_mask.h"
#include "math_constants.h"
#include <volk/volk.h>
#include <algorithm>
#include <cmath>

namespace gr {
namespace gyrocopter {

namespace {

// the hot loops, in forms the compiler vectorises (AVX2 where the CPU has
// it; the same IEEE operations either way, so the same bits)

// cm[c] x up where pw[c] is above it, else x down; the cells over `level` counted
__attribute__((target_clones("avx2", "default"))) int
track_medians(float* cm, const float* pw, size_t nc, float up, float down, float level)
{
    int n = 0;
    for (size_t c = 0; c < nc; c++) {
        cm[c] *= (pw[c] > cm[c]) ? up : down;
        n += cm[c] > level;
    }
    return n;
}

// the cells' slow medians moved, and their floors' inverses
__attribute__((target_clones("avx2", "default"))) void move_cell_floors(float* sm,
                                                                         float* inv,
                                                                         const float* pw,
                                                                         int nc,
                                                                         float up,
                                                                         float down,
                                                                         float ln2,
                                                                         float margin,
                                                                         float floor_median)
{
    for (int c = 0; c < nc; c++) {
        sm[c] *= (pw[c] > sm[c]) ? up : down;
        inv[c] = ln2 / std::max(sm[c] * margin, floor_median);
    }
}

} // namespace

cw_mask::cw_mask(int nc, double hops_per_s)
    : d_nc(nc),
      // median tracker step: CW_MASK_CLIMB_S to climb 40 dB (a CW switching on)
      d_cell_step(std::log(1e4) / (CW_MASK_CLIMB_S * hops_per_s)),
      // a cell median this far above the noise median (ln 2 x the mean) is a carrier
      d_mask_factor(std::log(2.0) * std::pow(10.0, CW_MASK_DB / 10.0)),
      d_floor_step(std::log(1e4) / (CELL_FLOOR_CLIMB_S * hops_per_s)),
      d_cell_median(size_t(nc), 0.0f),
      d_masked(size_t(nc), 0),
      d_guarded(size_t(nc), 0),
      d_slow_median(size_t(nc), 0.0f),
      d_inv_floor(size_t(nc), 0.0f)
{
}

void cw_mask::start(double noise_mean)
{
    for (auto& m : d_cell_median)
        m = float(noise_mean * std::log(2.0));
}

// Weak persistent energy below the CW mask (a weak carrier, a strong one's
// sidelobes) then raises no detections, alone or summed over K periods; a
// pulse train at a few % duty does not move a median. The median moves
// CELL_FLOOR_EVERY hops at a time (it climbs 40 dB in CELL_FLOOR_CLIMB_S).
void cw_mask::normalise(const float* pw, double noise_mean, int64_t row, float* pn)
{
    const int nc = d_nc;
    float* sm = d_slow_median.data();
    float* inv = d_inv_floor.data();
    if (!d_slow_init || row % CELL_FLOOR_EVERY == 0) {
        const float floor_median = float(noise_mean * std::log(2.0));
        if (!d_slow_init) {
            std::fill(sm, sm + nc, floor_median);
            d_slow_init = true;
        }
        const float up = float(std::exp(CELL_FLOOR_EVERY * d_floor_step));
        const float down = 1.0f / up;
        const float ln2 = float(std::log(2.0));
        const float margin = float(1.0 / CELL_FLOOR_MARGIN);
        move_cell_floors(sm, inv, pw, nc, up, down, ln2, margin, floor_median);
    }
    volk_32f_x2_multiply_32f(pn, pw, inv, unsigned(nc));
}

int cw_mask::update(const float* pw, const float* pn, double noise_mean)
{
    const size_t nc = size_t(d_nc);
    const float up = float(std::exp(d_cell_step)), down = float(std::exp(-d_cell_step));
    const float mask_level = float(noise_mean * d_mask_factor);
    float* cm = d_cell_median.data();
    const int n_masked = track_medians(cm, pw, nc, up, down, mask_level);
    d_any_masked = n_masked > 0;
    d_n_masked = n_masked;
    if (n_masked == 0) {
        uint32_t idx = 0;
        volk_32f_index_max_32u(&idx, pn, uint32_t(nc));
        return int(idx);
    }
    // continuous carriers present: skip masked cells and their sidelobes: a
    // carrier L times the noise mean has sidelobes over the noise out to
    // about sqrt(L) / pi bins (2 cells a bin), at least 2 cells of guard
    double best = 0.0;
    int best_c = -1;
    for (size_t c = 0; c < nc; c++)
        d_masked[c] = cm[c] > mask_level;
    std::fill(d_guarded.begin(), d_guarded.end(), 0);
    const double inv_med = 1.0 / (noise_mean * std::log(2.0));
    for (int c = 0; c < int(nc); c++) {
        if (!d_masked[size_t(c)])
            continue;
        const int g = std::max(
            2, int(std::ceil(SIDELOBE_CELLS * std::sqrt(std::max(cm[c] * inv_med, 1.0)))));
        std::fill(d_guarded.begin() + std::max(0, c - g),
                  d_guarded.begin() + std::min(int(nc), c + g + 1), 1);
    }
    for (size_t c = 0; c < nc; c++) {
        const bool m = d_guarded[c];
        if (!m && pn[c] > best) {
            best = pn[c];
            best_c = int(c);
        }
    }
    return best_c;
}

} // namespace gyrocopter
} // namespace gr
