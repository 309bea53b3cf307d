/* -*- c++ -*- */
/*
 * Copyright 2026 gr-gyrocopter developers.
 *
 * SPDX-License-Identifier: GPL-3.0-or-later
 */

// Unit tests of the pose interpolator and the antenna frame's attitude.

#include "math_constants.h"
#include "pose_interpolator.h"
#include <boost/test/unit_test.hpp>
#include <cmath>

using namespace gr::gyrocopter;

namespace {
pose_sample pose(double t, double yaw, double roll, double pitch, bool attitude)
{
    pose_sample p{};
    p.time = t;
    p.x = 10.0 * t;
    p.y = 0.0;
    p.z = 80.0;
    p.yaw = yaw;
    p.has_yaw_rate = false;
    p.roll = roll;
    p.pitch = pitch;
    p.has_attitude = attitude;
    return p;
}

// the azimuth of an ENU direction in the frame (yaw, roll, pitch), clockwise from
// its x axis: core/frames.py body_relative_bearing, written out independently
double frame_azimuth(const attitude& a, double dx, double dy, double dz)
{
    const double sh = std::sin(a.yaw), ch = std::cos(a.yaw);
    const double sr = std::sin(a.roll), cr = std::cos(a.roll);
    const double sp = std::sin(a.pitch), cp = std::cos(a.pitch);
    const double nx = sh * cp, ny = ch * cp, nz = sp;
    const double rx = sh * sp * sr + ch * cr, ry = ch * sp * sr - sh * cr, rz = -cp * sr;
    return std::atan2(dx * rx + dy * ry + dz * rz, dx * nx + dy * ny + dz * nz);
}
} // namespace

BOOST_AUTO_TEST_CASE(roll_and_pitch_interpolate_only_between_poses_that_have_them)
{
    pose_interpolator poses(1.0);
    poses.add(pose(0.0, 0.0, 0.10, -0.20, true));
    poses.add(pose(0.5, 0.0, 0.20, -0.10, true));
    poses.add(pose(1.0, 0.0, 0.0, 0.0, false));
    pose_sample out;
    BOOST_REQUIRE(poses.at(0.25, out));
    BOOST_CHECK(out.has_attitude);
    BOOST_CHECK_CLOSE(out.roll, 0.15, 1e-9);
    BOOST_CHECK_CLOSE(out.pitch, -0.15, 1e-9);
    BOOST_REQUIRE(poses.at(0.75, out));
    BOOST_CHECK(!out.has_attitude); // a level pose is not half a tilt
}

BOOST_AUTO_TEST_CASE(level_antenna_attitude_is_heading_plus_offset)
{
    const attitude a = antenna_attitude(3.0, 0.0, 0.0, 0.5);
    BOOST_CHECK_CLOSE(a.yaw, wrap_pi(3.5), 1e-9);
    BOOST_CHECK_SMALL(a.roll, 1e-12);
    BOOST_CHECK_SMALL(a.pitch, 1e-12);
}

BOOST_AUTO_TEST_CASE(a_quarter_turn_mount_sees_the_roll_as_pitch)
{
    // the airframe rolls right side down by 0.2 rad; an antenna pointing right
    // then points down: its own pitch is -0.2 and its roll 0
    const attitude a = antenna_attitude(0.0, 0.2, 0.0, 0.5 * PI);
    BOOST_CHECK_CLOSE(a.pitch, -0.2, 1e-9);
    BOOST_CHECK_SMALL(a.roll, 1e-12);
    BOOST_CHECK_CLOSE(a.yaw, 0.5 * PI, 1e-9);
}

BOOST_AUTO_TEST_CASE(the_antenna_frame_sees_every_direction_at_the_airframe_azimuth_less_the_offset)
{
    const double yaws[] = { -2.5, 0.3, 1.9 }, rolls[] = { -0.3, 0.05, 0.25 },
                 pitches[] = { 0.2, -0.15, 0.0 }, offsets[] = { 0.0, 1.2, -2.0 };
    for (double yaw : yaws)
        for (double roll : rolls)
            for (double pitch : pitches)
                for (double offset : offsets) {
                    const attitude body{ yaw, roll, pitch };
                    const attitude ant = antenna_attitude(yaw, roll, pitch, offset);
                    for (double dz : { -80.0, 0.0, 30.0 }) {
                        const double want = wrap_pi(frame_azimuth(body, 120.0, -40.0, dz) - offset);
                        const double got = frame_azimuth(ant, 120.0, -40.0, dz);
                        BOOST_CHECK_SMALL(wrap_pi(got - want), 1e-9);
                    }
                }
}
