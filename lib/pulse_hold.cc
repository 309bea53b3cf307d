/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "pulse_hold.h"
#include <algorithm>

namespace gr {
namespace gyrocopter {

size_t pulse_hold::release(double bound, bool all, std::vector<detection>& out)
{
    if (d_held.empty())
        return 0;
    std::stable_sort(d_held.begin(), d_held.end(), [](const detection& a, const detection& b) {
        return a.center_sample < b.center_sample;
    });
    size_t n = 0;
    while (n < d_held.size() && (all || d_held[n].center_sample <= bound))
        out.push_back(d_held[n++]);
    d_held.erase(d_held.begin(), d_held.begin() + long(n));
    return n;
}

void pulse_hold::left(const detection& det)
{
    d_last_left = d_any_left ? std::max(d_last_left, det.center_sample) : det.center_sample;
    d_any_left = true;
}

} // namespace gyrocopter
} // namespace gr
