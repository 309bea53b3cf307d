/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "CW mask" (docs/detector.md, step 4): one tag channel's continuous
// carriers. Each cell keeps a running median of |Y|^2 (a sign-step tracker);
// cells whose median sits CW_MASK_DB over the noise median are masked, with
// a guard for their sidelobes. Below the mask each cell is tested over its
// own floor: the noise mean, or its slow running median / ln 2 where that is
// higher by more than CELL_FLOOR_MARGIN (normalise).

#ifndef INCLUDED_GYROCOPTER_CW_MASK_H
#define INCLUDED_GYROCOPTER_CW_MASK_H

#include "math_constants.h"
#include <cstdint>
#include <vector>

namespace gr {
namespace gyrocopter {

// A cell whose running median sits this far above the noise median is a
// continuous carrier and is masked
constexpr double CW_MASK_DB = 6.0;
// The cell medians climb 40 dB (a carrier switching on) in this time
constexpr double CW_MASK_CLIMB_S = 0.7;
// each cell's own floor (normalise): a running median that climbs 40 dB in
// this time, moved every CELL_FLOOR_EVERY hops, and counted only where it is
// above the noise mean by more than CELL_FLOOR_MARGIN (its own jitter,
// +-0.3 dB, would cost sensitivity)
constexpr double CELL_FLOOR_CLIMB_S = 20.0;
constexpr int CELL_FLOOR_EVERY = 4;
constexpr double CELL_FLOOR_MARGIN = 1.12;
// a masked cell L times the noise mean is guarded this x sqrt(L) cells
// either side (its sidelobes: 1 / pi bins per sqrt(L), 2 cells a bin)
constexpr double SIDELOBE_CELLS = 2.0 / PI;

class cw_mask
{
public:
    //! nc cells, hops_per_s hops per second
    cw_mask(int nc, double hops_per_s);

    //! detection starts: the cell medians start from the noise median
    void start(double noise_mean);
    //! each cell's power over its own floor, for hop `row` (into pn[0 .. nc))
    void normalise(const float* pw, double noise_mean, int64_t row, float* pn);
    //! move the medians with this hop's powers; the strongest cell of pn that
    //! is neither masked nor guarded (-1 if none)
    int update(const float* pw, const float* pn, double noise_mean);

    int cells() const { return d_nc; }
    //! any cell masked at the last update
    bool any_masked() const { return d_any_masked; }
    //! cell c masked or within a masked cell's sidelobes (valid when any_masked())
    bool guarded(int c) const { return d_guarded[size_t(c)] != 0; }
    const uint8_t* guarded_cells() const { return d_guarded.data(); }
    //! number of masked cells at the last update
    int masked_cells() const { return d_n_masked; }

private:
    int d_nc;
    double d_cell_step, d_mask_factor, d_floor_step;
    std::vector<float> d_cell_median;
    std::vector<uint8_t> d_masked, d_guarded;
    bool d_any_masked = false;
    int d_n_masked = 0;
    std::vector<float> d_slow_median; // running median (CELL_FLOOR_CLIMB_S)
    std::vector<float> d_inv_floor;   // 1 / the cell's floor
    bool d_slow_init = false;
};

} // namespace gyrocopter
} // namespace gr

#endif
