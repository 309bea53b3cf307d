/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Recent vehicle poses and their interpolation at a pulse time: position
// linearly, heading on the circle (the shortest arc, or the branch implied by
// the reported yaw rate when the vehicle spins fast between poses).

#ifndef INCLUDED_GYROCOPTER_POSE_INTERPOLATOR_H
#define INCLUDED_GYROCOPTER_POSE_INTERPOLATOR_H

#include <cstddef>
#include <deque>

namespace gr {
namespace gyrocopter {

struct pose_sample {
    double time, x, y, z, yaw;
    double yaw_rate;
    bool has_yaw_rate;
};

class pose_interpolator
{
public:
    explicit pose_interpolator(double max_gap, std::size_t max_poses = 20000)
        : d_max_gap(max_gap), d_max_poses(max_poses)
    {
    }

    void add(const pose_sample& p);
    //! Interpolated pose at t; false if t is outside the poses' span or the
    //! bracketing poses are more than max_gap apart.
    bool at(double t, pose_sample& out) const;
    //! Latest pose time (-inf if none)
    double latest_time() const;
    bool empty() const { return d_poses.empty(); }
    //! Forget poses older than t (keeps one before t for bracketing)
    void prune_before(double t);

private:
    double d_max_gap;
    std::size_t d_max_poses;
    std::deque<pose_sample> d_poses; // sorted by time
};

double wrap_pi(double a);

} // namespace gyrocopter
} // namespace gr

#endif
