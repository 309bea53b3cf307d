/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Wall time spent in each unit of the pulse detector (docs/detector.md
// "Units"), for the benchmark's ns_per_sample_<unit>. Off by default: then a
// scope costs one predictable branch.

#ifndef INCLUDED_GYROCOPTER_UNIT_CLOCK_H
#define INCLUDED_GYROCOPTER_UNIT_CLOCK_H

#include <chrono>
#include <map>
#include <string>

namespace gr {
namespace gyrocopter {

class unit_clock
{
public:
    enum unit {
        SCREEN,
        CHANNELISER,
        MATCHED_FILTER,
        NOISE_FLOOR,
        CW_MASK,
        EVENTS,
        FOLD,
        N_UNITS
    };

    void enable(bool on) { d_on = on; }
    bool enabled() const { return d_on; }
    //! seconds per unit by name
    std::map<std::string, double> seconds() const
    {
        static const char* names[N_UNITS] = { "screen",  "channeliser", "matched_filter",
                                              "noise_floor", "cw_mask", "events", "fold" };
        std::map<std::string, double> out;
        for (int u = 0; u < N_UNITS; u++)
            out[names[u]] = d_seconds[u];
        return out;
    }

    //! times its own lifetime into `u` when the clock is enabled
    class scope
    {
    public:
        scope(unit_clock& c, unit u) : d_c(c.d_on ? &c : nullptr), d_u(u)
        {
            if (d_c)
                d_t0 = std::chrono::steady_clock::now();
        }
        ~scope()
        {
            if (d_c)
                d_c->d_seconds[d_u] +=
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - d_t0)
                        .count();
        }
        scope(const scope&) = delete;
        scope& operator=(const scope&) = delete;

    private:
        unit_clock* d_c;
        unit d_u;
        std::chrono::steady_clock::time_point d_t0;
    };

private:
    bool d_on = false;
    double d_seconds[N_UNITS] = {};
};

} // namespace gyrocopter
} // namespace gr

#endif
