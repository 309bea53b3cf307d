/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "pulse hold" (docs/detector.md "Held folds"): one tag channel's pulses
// in K-pulse mode. A fold emits pulses up to its reach old, older than pulses
// emitted before it (a strong pulse, the fold of a neighbouring antenna
// angle); per tag the pulses must leave in time order. So while a tag is
// heard through its folds every pulse is held until no fold can still emit
// one before it, then the held ones leave in time order: overlapping folds
// leave as their union. A tag its folds add nothing to (heard by single
// pulses alone, near the vehicle) gets its pulses at once: the hold's delay
// of the folds' reach (27 s folded one gyration apart) would hold back the
// tracker where it localizes. A weak single pulse (within HOLD_WEAK_SINGLE_DB
// of its threshold) holds them too: its tag is at the edge of single-pulse
// range, where the next fold may find pulses older than it (a tag leaving
// the vehicle lost up to K - 1 constituents a fold that way).

#ifndef INCLUDED_GYROCOPTER_PULSE_HOLD_H
#define INCLUDED_GYROCOPTER_PULSE_HOLD_H

#include "detector_types.h"
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace gr {
namespace gyrocopter {

// a single pulse whose snr_db is under the single-pulse threshold + this holds
// its tag's pulses for the folds' reach (pulse_hold::weak_single). Measured on
// the weak-tag flight (docs/detector.md "Held folds"): with 3 dB, 0.015 of the
// constituents dropped out of order (0.122 without) and the mission 777 s
// (802 s)
constexpr double HOLD_WEAK_SINGLE_DB = 3.0;

class pulse_hold
{
public:
    //! a fold found, at row `row`, a pulse that noise does not explain
    void fold_found(int64_t row) { d_fold_row = row; }
    //! a single pulse within HOLD_WEAK_SINGLE_DB of the single-pulse threshold
    //! left at row `row`: the tag's other pulses may need its folds (they
    //! hold too, as after fold_found)
    void weak_single(int64_t row) { d_fold_row = std::max(d_fold_row, row); }
    //! rows a pulse must wait at row `row` for a fold whose reach is `reach`
    //! rows: the reach while a fold found a pulse within it (the tag is heard
    //! through its folds: one may still emit a pulse older than any held),
    //! else none (a tag heard by single pulses alone gets them at once; a fold
    //! that finds one again may then lose the constituents older than the
    //! last pulse out, counted by the core)
    int64_t wait_rows(int64_t row, int64_t reach) const
    {
        return row - d_fold_row <= reach ? reach : 0;
    }
    //! a pulse joins the held ones
    void hold(const detection& det) { d_held.push_back(det); }
    //! the held pulses whose centres (input samples) are at or before `bound`
    //! (all of them when `all`) to `out` in time order (pulses of one centre
    //! in the order they were held); the number released
    size_t release(double bound, bool all, std::vector<detection>& out);
    //! a pulse left the channel (released, or emitted without a hold)
    void left(const detection& det);
    //! whether any pulse has left, and the latest centre that has (input samples)
    bool any_left() const { return d_any_left; }
    double last_left() const { return d_last_left; }
    size_t held() const { return d_held.size(); }

private:
    std::vector<detection> d_held;
    int64_t d_fold_row = std::numeric_limits<int64_t>::min() / 2;
    bool d_any_left = false;
    double d_last_left = 0.0;
};

} // namespace gyrocopter
} // namespace gr

#endif
