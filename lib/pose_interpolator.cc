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
    out.has_attitude = lo->has_attitude && hi->has_attitude;
    out.roll = out.has_attitude ? lo->roll + f * (hi->roll - lo->roll) : 0.0;
    out.pitch = out.has_attitude ? lo->pitch + f * (hi->pitch - lo->pitch) : 0.0;
    return true;
}

attitude antenna_attitude(double yaw, double roll, double pitch, double mount_offset)
{
    // the airframe's nose, right and up axes in ENU (east, north, up): the columns
    // of Rz(yaw) Ry(pitch) Rx(roll) in north-east-down (core/frames.py body_axes)
    const double sh = std::sin(yaw), ch = std::cos(yaw);
    const double sr = std::sin(roll), cr = std::cos(roll);
    const double sp = std::sin(pitch), cp = std::cos(pitch);
    const double n[3] = { sh * cp, ch * cp, sp };
    const double r[3] = { sh * sp * sr + ch * cr, ch * sp * sr - sh * cr, -cp * sr };
    const double u[3] = { r[1] * n[2] - r[2] * n[1], r[2] * n[0] - r[0] * n[2],
                          r[0] * n[1] - r[1] * n[0] };
    // the antenna's boresight: the nose turned clockwise by the offset
    const double c = std::cos(mount_offset), s = std::sin(mount_offset);
    const double a[3] = { c * n[0] + s * r[0], c * n[1] + s * r[1], c * n[2] + s * r[2] };
    // its right axis = boresight x up; roll from its vertical part against up's
    const double a_right_up = a[0] * u[1] - a[1] * u[0];
    attitude out;
    out.pitch = std::asin(std::max(-1.0, std::min(1.0, a[2])));
    out.yaw = wrap_pi(std::atan2(a[0], a[1]));
    out.roll = std::atan2(-a_right_up, u[2]);
    return out;
}

} // namespace gyrocopter
} // namespace gr
