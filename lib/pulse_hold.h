/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit "pulse hold" (docs/detector.md "Held folds"): one tag channel's pulses
// in K-pulse mode. A fold emits pulses up to its reach old, older than pulses
// emitted before it (a strong pulse, the fold of a neighbouring antenna
// angle); per tag the pulses must leave in time order. So every pulse is held
// until no fold can still emit one before it, then the held ones leave in
// time order: overlapping folds leave as their union, nothing dropped.

#ifndef INCLUDED_GYROCOPTER_PULSE_HOLD_H
#define INCLUDED_GYROCOPTER_PULSE_HOLD_H

#include "detector_types.h"
#include <cstddef>
#include <vector>

namespace gr {
namespace gyrocopter {

class pulse_hold
{
public:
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
    bool d_any_left = false;
    double d_last_left = 0.0;
};

} // namespace gyrocopter
} // namespace gr

#endif
