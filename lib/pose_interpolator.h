/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Recent vehicle poses and their interpolation at a pulse time: position
// linearly, heading on the circle (the shortest arc, or the branch implied by
// the reported yaw rate when the vehicle spins fast between poses), roll and
// pitch (when both bracketing poses have them) linearly. antenna_attitude
// turns the airframe's attitude into the antenna frame's (docs/architecture.md
// "Attitude").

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
    // MAVLink ATTITUDE's Z-Y-X Euler angles (rad): roll right side down, pitch nose up
    double roll = 0.0, pitch = 0.0;
    bool has_attitude = false;
};

//! Largest plausible roll or pitch of a surveying multirotor (rad, 60 deg)
constexpr double MAX_TILT_RAD = 1.0471975511965976;

struct attitude {
    double yaw, roll, pitch;
};

//! The antenna frame's Euler angles (x along the boresight, level in the airframe
//! at mount_offset rad clockwise from the nose) for the airframe's: its axes
//! turned by the offset about the airframe's own vertical. Level: (yaw + offset,
//! 0, 0), yaw wrapped to [-pi, pi).
attitude antenna_attitude(double yaw, double roll, double pitch, double mount_offset);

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
