/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

#include "pose_interpolator.h"
#include "math_constants.h"
#include <algorithm>
#include <cmath>
#include <limits>

namespace gr {
namespace gyrocopter {

double wrap_pi(double a)
{
    double w = std::fmod(a + PI, 2.0 * PI);
    if (w < 0)
        w += 2.0 * PI;
    return w - PI;
}

void pose_interpolator::add(const pose_sample& p)
{
    if (d_poses.empty() || p.time > d_poses.back().time) {
        d_poses.push_back(p);
    } else {
        // out-of-order arrival: insert sorted, replace an exact duplicate
        auto it = std::lower_bound(d_poses.begin(), d_poses.end(), p.time,
                                   [](const pose_sample& a, double t) { return a.time < t; });
        if (it != d_poses.end() && it->time == p.time)
            *it = p;
        else
            d_poses.insert(it, p);
    }
    while (d_poses.size() > d_max_poses)
        d_poses.pop_front();
}

double pose_interpolator::latest_time() const
{
    return d_poses.empty() ? -std::numeric_limits<double>::infinity() : d_poses.back().time;
}

void pose_interpolator::prune_before(double t)
{
    while (d_poses.size() > 2 && d_poses[1].time < t)
        d_poses.pop_front();
}

bool pose_interpolator::at(double t, pose_sample& out) const
{
    if (d_poses.empty() || t < d_poses.front().time || t > d_poses.back().time)
        return false;
    auto hi = std::lower_bound(d_poses.begin(), d_poses.end(), t,
                               [](const pose_sample& a, double tt) { return a.time < tt; });
    if (hi->time == t) {
        out = *hi;
        return true;
    }
    auto lo = hi - 1;
    const double dt = hi->time - lo->time;
    if (dt > d_max_gap)
        return false;
    const double f = (t - lo->time) / dt;
    out.time = t;
    out.x = lo->x + f * (hi->x - lo->x);
    out.y = lo->y + f * (hi->y - lo->y);
    out.z = lo->z + f * (hi->z - lo->z);
    double delta = wrap_pi(hi->yaw - lo->yaw);
    if (lo->has_yaw_rate && hi->has_yaw_rate) {
        // choose the 2 pi branch closest to what the reported rate implies
        double expected = 0.5 * (lo->yaw_rate + hi->yaw_rate) * dt;
        delta += 2.0 * PI * std::round((expected - delta) / (2.0 * PI));
    }
    out.yaw = wrap_pi(lo->yaw + f * delta);
    out.yaw_rate = delta / dt;
    out.has_yaw_rate = true;
    return true;
}

} // namespace gyrocopter
} // namespace gr
