"""Planner decisions on crafted beliefs (paper Algorithm 1 + safety layer)."""
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.core.messages import MessageError, validate_setpoint
from gnuradio.gyrocopter.planning import (DISCRETE_HEADINGS, Planner, clip_to_geofence,
                                          discretized_action, expanding_square, lawnmower,
                                          predict_gaussian)
from gnuradio.gyrocopter.planning.informative import make_planner

AREA = (0.0, 1000.0, 0.0, 1000.0)
# the safety layer (search, geofence, limits, mission end, holds) is the base Planner's:
# the informative planner (planning/informative.py) must keep every bit of it
TRACKING_MODES = ["continuous", "informative"]
ALL_MODES = ["continuous", "discretized", "informative"]


def estimate(tag, x, y, t=0.0, localized=False, n_updates=10, var=400.0):
    return {"tag": tag, "time": t, "x": x, "y": y, "cov": [var, 0.0, 0.0, var],
            "det_cov": var * var, "localized": localized, "n_eff": 100.0, "n_updates": n_updates}


def pose(x, y, t, z=30.0, yaw=0.0, **extra):
    return dict({"time": t, "x": x, "y": y, "z": z, "yaw": yaw}, **extra)


def settle(planner, p, t0, seconds=5.0, dt=0.1):
    """Call the planner at 10 Hz from a fixed pose until the acceleration limit has settled."""
    sp = None
    for k in range(int(seconds / dt)):
        t = t0 + k * dt
        sp = planner.setpoint(dict(p, time=t), t)
    return sp


def heading_of(sp):
    return math.degrees(math.atan2(sp["vx"], sp["vy"])) % 360.0


def test_nearest_unlocalized_target_is_chosen():
    pl = Planner(area=AREA, altitude=30.0)
    pl.update_estimate(estimate(0, 900.0, 500.0))          # 400 m east
    pl.update_estimate(estimate(1, 500.0, 300.0))          # 200 m south: nearest
    pl.update_estimate(estimate(2, 510.0, 510.0, localized=True))  # nearer but localized
    pl.update_estimate(estimate(3, 500.0, 550.0, n_updates=0))     # prior only: not heard
    sp = settle(pl, pose(500.0, 500.0, 0.0), 0.0)
    assert sp["mode"] == "continuous" and sp["target_tag"] == 1
    assert heading_of(sp) == pytest.approx(180.0, abs=1.0)
    validate_setpoint(sp)


def test_continuous_velocity_points_at_predicted_mean_with_speed_v():
    pl = Planner(area=AREA, speed=7.0, altitude=30.0)
    pl.update_estimate(estimate(0, 800.0, 900.0))
    sp = settle(pl, pose(500.0, 500.0, 0.0), 0.0)
    assert math.hypot(sp["vx"], sp["vy"]) == pytest.approx(7.0, rel=1e-6)
    expected = math.degrees(math.atan2(300.0, 400.0)) % 360.0
    assert heading_of(sp) == pytest.approx(expected, abs=0.5)


@pytest.mark.parametrize("mode", ALL_MODES)
def test_constant_yaw_rate_whatever_the_direction(mode):
    for target in ((900.0, 500.0), (100.0, 500.0), (500.0, 900.0)):
        pl = make_planner(mode, area=AREA, yaw_rate_deg=40.0, altitude=30.0)
        pl.update_estimate(estimate(0, *target))
        sp = settle(pl, pose(500.0, 500.0, 0.0), 0.0, seconds=1.0)
        assert sp["mode"] == mode
        assert sp["yaw_rate"] == pytest.approx(math.radians(40.0))


def test_discretized_chooses_the_heading_minimising_eq_planner_reward():
    # target at compass bearing 100 deg: of the 8 headings, E (90 deg) ends nearest
    u = np.array([500.0, 500.0])
    target = u + 300.0 * np.array([math.sin(math.radians(100)), math.cos(math.radians(100))])
    k = discretized_action(u, target, speed=10.0, step_s=8.0)
    assert math.degrees(DISCRETE_HEADINGS[k]) == pytest.approx(90.0)
    # close target (40 m away, bearing 200 deg): 80 m legs overshoot; argmin of
    # the end-point distance is still the heading nearest 200 deg
    near = u + 40.0 * np.array([math.sin(math.radians(200)), math.cos(math.radians(200))])
    k = discretized_action(u, near, speed=10.0, step_s=8.0)
    assert math.degrees(DISCRETE_HEADINGS[k]) == pytest.approx(180.0)


def test_discretized_action_is_held_for_delta_t_then_replanned():
    pl = Planner(mode="discretized", area=AREA, step_s=8.0, altitude=30.0)
    pl.update_estimate(estimate(0, 900.0, 500.0))           # east
    sp = settle(pl, pose(500.0, 500.0, 0.0), 0.0, seconds=4.0)
    assert sp["mode"] == "discretized" and heading_of(sp) == pytest.approx(90.0, abs=0.5)
    # belief jumps north mid-action: the heading is kept until Delta T is over
    pl.update_estimate(estimate(0, 500.0, 900.0, t=4.0))
    sp = settle(pl, pose(500.0, 500.0, 4.0), 4.0, seconds=3.9)
    assert heading_of(sp) == pytest.approx(90.0, abs=0.5)
    sp = settle(pl, pose(500.0, 500.0, 8.05), 8.05, seconds=5.0)
    assert heading_of(sp) == pytest.approx(0.0, abs=0.5) or heading_of(sp) == pytest.approx(360.0, abs=0.5)


def test_prediction_adds_random_walk_variance():
    mean, cov = predict_gaussian([1.0, 2.0], np.diag([10.0, 20.0]), 5.0, sigma_q=2.0)
    assert np.allclose(mean, [1.0, 2.0])
    assert np.allclose(cov, np.diag([10.0 + 20.0, 20.0 + 20.0]))


@pytest.mark.parametrize("mode", TRACKING_MODES)
def test_geofence_clips_velocity_that_would_leave_area_plus_margin(mode):
    pl = make_planner(mode, area=AREA, geofence_margin=50.0, speed=10.0, max_accel=4.0,
                      altitude=30.0)
    # the belief (wrongly) lies outside the area, east; vehicle 20 m from the fence
    pl.update_estimate(estimate(0, 1400.0, 500.0))
    p = pose(1030.0, 500.0, 0.0)
    for k in range(60):
        t = 0.1 * k
        sp = pl.setpoint(dict(p, time=t), t)
        assert p["x"] + sp["vx"] * pl.fence_lookahead_s <= 1050.0 + 1e-9
    if mode == "continuous":      # straight at it: exactly the clipped speed
        assert sp["vx"] == pytest.approx((1050.0 - 1030.0) / pl.fence_lookahead_s)
    # outside the fence: the command points back inside
    out = make_planner(mode, area=AREA, geofence_margin=50.0, altitude=30.0)
    out.update_estimate(estimate(0, 1400.0, 500.0))
    sp = settle(out, pose(1100.0, 500.0, 0.0), 0.0)
    assert sp["vx"] < 0.0


def test_clip_to_geofence_is_per_axis():
    v = clip_to_geofence(np.array([10.0, 10.0]), np.array([990.0, 500.0]), (0, 1000, 0, 1000), 2.0)
    assert v[0] == pytest.approx(5.0) and v[1] == pytest.approx(10.0)


@pytest.mark.parametrize("mode", TRACKING_MODES)
def test_search_pattern_flown_before_any_tag_is_heard(mode):
    pl = make_planner(mode, area=AREA, search="lawnmower", search_spacing_m=200.0, altitude=30.0)
    sp = settle(pl, pose(0.0, 0.0, 0.0), 0.0)
    assert sp["mode"] == "search" and sp["target_tag"] == -1
    first = lawnmower(AREA, (0.0, 0.0), 200.0)[0]
    assert heading_of(sp) == pytest.approx(math.degrees(math.atan2(first[0], first[1])), abs=0.5)
    assert sp["yaw_rate"] == pytest.approx(math.radians(40.0))
    # at the first waypoint it moves on to the second (north along the lane)
    sp = settle(pl, pose(first[0], first[1], 10.0), 10.0)
    assert heading_of(sp) == pytest.approx(0.0, abs=0.5)
    # a tag heard: search ends
    pl.update_estimate(estimate(0, 600.0, 100.0, t=15.0))
    sp = settle(pl, pose(first[0], first[1], 15.0), 15.0)
    assert sp["mode"] == mode


def test_search_patterns_cover_the_area():
    lanes = lawnmower(AREA, (0.0, 0.0), 200.0)
    xs = sorted({round(x) for x, _ in lanes})
    assert xs[0] <= 100 and xs[-1] >= 900 and max(np.diff(xs)) <= 200
    square = expanding_square(AREA, (500.0, 500.0), 100.0)
    legs = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(square, square[1:])]
    assert legs[:4] == pytest.approx([100.0, 200.0, 200.0, 300.0])
    pts = np.array(square)
    assert pts[:, 0].min() <= 100 and pts[:, 0].max() >= 900
    with pytest.raises(ValueError, match="search"):
        Planner(search="spiral")


@pytest.mark.parametrize("mode", TRACKING_MODES)
def test_all_localized_holds_then_returns_to_launch(mode):
    pl = make_planner(mode, area=AREA, n_tags=2, hold_s=5.0, return_home=True, altitude=30.0)
    settle(pl, pose(100.0, 100.0, 0.0), 0.0, seconds=0.5)        # launch at (100, 100)
    pl.update_estimate(estimate(0, 600.0, 600.0, t=1.0, localized=True))
    sp = settle(pl, pose(600.0, 600.0, 1.0), 1.0, seconds=1.0)
    assert sp["mode"] != "hold"                                  # one tag left: keep searching
    pl.update_estimate(estimate(1, 650.0, 600.0, t=2.0, localized=True))
    sp = settle(pl, pose(600.0, 600.0, 2.0), 2.0, seconds=3.0)
    assert sp["mode"] == "hold" and sp["vx"] == sp["vy"] == 0.0 and sp["yaw_rate"] == 0.0
    sp = settle(pl, pose(600.0, 600.0, 8.0), 8.0, seconds=5.0)
    assert sp["mode"] == "return"
    assert heading_of(sp) == pytest.approx(225.0, abs=0.5)
    sp = settle(pl, pose(100.5, 100.5, 30.0), 30.0, seconds=1.0)
    assert sp["mode"] == "hold"
    no_return = make_planner(mode, area=AREA, n_tags=1, hold_s=0.0, return_home=False,
                             altitude=30.0)
    no_return.update_estimate(estimate(0, 600.0, 600.0, localized=True))
    assert settle(no_return, pose(600.0, 600.0, 0.0), 0.0)["mode"] == "hold"


@pytest.mark.parametrize("mode", ALL_MODES)
def test_pose_timeout_and_missing_pose_hold(mode):
    pl = make_planner(mode, area=AREA, pose_timeout_s=2.0, altitude=30.0)
    pl.update_estimate(estimate(0, 900.0, 500.0))
    sp = settle(pl, pose(500.0, 500.0, 0.0), 0.0)
    assert sp["mode"] == mode and math.hypot(sp["vx"], sp["vy"]) > 5.0
    stale = pl.setpoint(pose(500.0, 500.0, 10.0), 12.5)
    assert stale["mode"] == "hold" and stale["vx"] == stale["vy"] == stale["vz"] == 0.0
    assert stale["yaw_rate"] == 0.0
    assert pl.setpoint(None, 13.0)["mode"] == "hold"
    # a fresh pose again: it flies again, from the hold's zero velocity
    sp = pl.setpoint(pose(500.0, 500.0, 13.1), 13.1)
    assert sp["mode"] == mode and math.hypot(sp["vx"], sp["vy"]) <= pl.max_accel * 0.1 + 1e-9


@pytest.mark.parametrize("mode", ALL_MODES)
def test_acceleration_speed_and_altitude_limits(mode):
    pl = make_planner(mode, area=AREA, speed=10.0, max_accel=2.0, altitude=50.0, max_climb=1.5)
    pl.update_estimate(estimate(0, 900.0, 500.0))
    previous = np.zeros(2)
    for k in range(40):
        t = 0.1 * k
        sp = pl.setpoint(pose(500.0, 500.0, t, z=30.0), t)
        v = np.array([sp["vx"], sp["vy"]])
        assert np.hypot(*(v - previous)) <= 2.0 * 0.1 + 1e-9
        assert np.hypot(*v) <= 10.0 + 1e-9
        previous = v
        assert sp["vz"] == pytest.approx(1.5)                  # climbing, rate-limited
    sp = pl.setpoint(pose(500.0, 500.0, 5.0, z=50.4), 5.0)
    assert sp["vz"] == pytest.approx(0.5 * -0.4)


def test_bad_parameters_and_messages_are_rejected_by_name():
    with pytest.raises(ValueError, match="mode"):
        Planner(mode="greedy")
    with pytest.raises(ValueError, match="speed"):
        Planner(speed=0.0)
    with pytest.raises(ValueError, match="area"):
        Planner(area=(10, 0, 0, 10))
    with pytest.raises(ValueError, match="n_tags"):
        Planner(n_tags=0)
    pl = Planner(area=AREA)
    with pytest.raises(MessageError, match="cov"):
        pl.update_estimate(dict(estimate(0, 1.0, 2.0), cov=[1.0, 2.0]))
    with pytest.raises(MessageError, match="x"):
        pl.setpoint({"time": 0.0, "y": 1.0, "z": 1.0, "yaw": 0.0}, 0.0)
    assert pl.localized_tags() == []


def test_orbit_action_flies_straight_far_and_tangent_near():
    from gnuradio.gyrocopter.planning.planner import orbit_action
    u = np.array([0.0, 0.0])
    far = orbit_action(u, (0.0, 1000.0), speed=10.0, radius_m=50.0)
    assert np.hypot(*far) == pytest.approx(10.0)
    assert math.degrees(math.atan2(far[0], far[1])) == pytest.approx(
        math.degrees(math.asin(50.0 / 1000.0)), abs=1e-6)          # turned right by asin(r/d)
    tangent = orbit_action(u, (0.0, 50.0), speed=10.0, radius_m=50.0)
    assert tangent == pytest.approx([10.0, 0.0], abs=1e-9)           # on the circle: tangent
    inside = orbit_action(u, (0.0, 10.0), speed=10.0, radius_m=50.0)
    assert inside[1] < 0.0                                           # inside: steer outward
    assert orbit_action(u, (0.0, 10.0), 10.0, 0.0) == pytest.approx([0.0, 10.0])


def test_orbit_radius_keeps_vehicle_near_the_circle():
    pl = Planner(area=AREA, altitude=30.0, orbit_radius_m=60.0)
    pl.update_estimate(estimate(0, 500.0, 500.0))
    p = np.array([500.0, 300.0])
    dists = []
    for k in range(600):                     # 60 s, simple kinematics at the command
        t = 0.1 * k
        sp = pl.setpoint(pose(p[0], p[1], t), t)
        p = p + 0.1 * np.array([sp["vx"], sp["vy"]])
        dists.append(np.hypot(*(p - 500.0)))
    late = np.array(dists[300:])
    assert late.min() > 40.0 and late.max() < 85.0


def finite_setpoint(sp):
    validate_setpoint(sp)  # every number finite, mode known
    return sp


@pytest.mark.parametrize("mode", ALL_MODES)
def test_an_absurd_estimate_never_gives_a_non_finite_setpoint(mode):
    # x = y = 1e308 follows the estimate schema; it used to become a NaN setpoint
    absurd = estimate(0, 1e308, 1e308)
    pl = make_planner(mode, area=AREA, altitude=30.0)
    with pytest.raises(MessageError, match="'x', 'y'"):
        pl.update_estimate(absurd)                 # implausible: rejected by default
    assert finite_setpoint(settle(pl, pose(500.0, 500.0, 0.0), 0.0))["mode"] == "search"
    # with the plausibility box opened, the output guard still holds instead of NaN
    wide = make_planner(mode, area=AREA, altitude=30.0, estimate_margin_m=1e308)
    wide.update_estimate(absurd)
    wide.update_estimate(estimate(1, -1e308, 1e308))
    sps = [finite_setpoint(wide.setpoint(pose(500.0, 500.0, 0.1 * k), 0.1 * k)) for k in range(30)]
    # (a discretized heading, or an informative candidate, is finite whatever the means:
    # only the continuous direction to the mean overflows)
    if mode == "continuous":
        assert {sp["mode"] for sp in sps} == {"hold"} and wide.n_nonfinite_holds == 30
    # and the planner is not stuck: real estimates give real commands again
    wide.update_estimate(estimate(0, 900.0, 500.0))
    wide.update_estimate(estimate(1, 900.0, 520.0))
    sp = finite_setpoint(settle(wide, pose(500.0, 500.0, 3.0), 3.0, seconds=10.0))  # > step_s
    assert sp["mode"] == mode and sp["target_tag"] == 0 and sp["vx"] > 5.0


@pytest.mark.parametrize("mode", TRACKING_MODES)
def test_absurd_poses_and_times_hold_or_are_rejected(mode):
    pl = make_planner(mode, area=AREA, altitude=30.0)
    pl.update_estimate(estimate(0, 900.0, 500.0))
    settle(pl, pose(500.0, 500.0, 0.0), 0.0)
    for bad in (pose(1e308, -1e308, 5.0), pose(500.0, 500.0, 5.0, z=1e308),
                pose(500.0, 500.0, 5.0, vx=1e308)):
        sp = finite_setpoint(pl.setpoint(bad, 5.0))
        assert sp["mode"] in ("hold", mode)
    assert pl.n_implausible_poses == 2
    with pytest.raises(ValueError, match="now"):
        pl.setpoint(pose(500.0, 500.0, 5.0), float("nan"))
    with pytest.raises(ValueError, match="estimate_margin_m"):
        Planner(estimate_margin_m=-1.0)
    sp = finite_setpoint(settle(pl, pose(500.0, 500.0, 6.0), 6.0))
    assert sp["mode"] == mode and sp["vx"] > 5.0


def test_a_silent_target_is_set_aside_until_its_next_update():
    # the vehicle sits at tag 0's estimate and hears nothing of it: after
    # silent_timeout_s the belief is taken to be wrong and the next tag (or the
    # search) is flown; a new update of tag 0 makes it a target again
    pl = Planner(area=AREA, altitude=30.0, silent_timeout_s=30.0, silent_radius_m=100.0)
    pl.update_estimate(estimate(0, 500.0, 520.0, t=0.0))     # 20 m away
    pl.update_estimate(estimate(1, 900.0, 500.0, t=0.0))     # 400 m east
    here = pose(500.0, 500.0, 0.0)
    sp = settle(pl, here, 0.0, seconds=29.0)
    assert sp["target_tag"] == 0 and pl.n_silent == 0
    sp = settle(pl, here, 29.0, seconds=3.0)
    assert sp["target_tag"] == 1 and pl.n_silent == 1
    pl.update_estimate(estimate(0, 500.0, 520.0, t=32.0))    # heard again
    sp = settle(pl, here, 32.0, seconds=2.0)
    assert sp["target_tag"] == 0
    # time spent far from the estimate does not count; tag 1 alone, set aside: search
    pl2 = Planner(area=AREA, altitude=30.0, silent_timeout_s=30.0, silent_radius_m=100.0)
    pl2.update_estimate(estimate(1, 900.0, 500.0, t=0.0))
    assert settle(pl2, here, 0.0, seconds=40.0)["target_tag"] == 1
    assert settle(pl2, pose(880.0, 500.0, 40.0), 40.0, seconds=31.0)["mode"] == "search"
    # off by default (the paper's Algorithm 1)
    pl3 = Planner(area=AREA, altitude=30.0)
    pl3.update_estimate(estimate(0, 500.0, 520.0, t=0.0))
    assert settle(pl3, here, 0.0, seconds=60.0)["target_tag"] == 0
    with pytest.raises(ValueError, match="silent_timeout_s"):
        Planner(area=AREA, silent_timeout_s=0.0)


@pytest.mark.parametrize("mode", ALL_MODES)
def test_every_mode_sets_a_silent_target_aside(mode):
    # the rule lives in the planner's shared decision order, so each mode obeys it
    pl = make_planner(mode, area=AREA, altitude=30.0, silent_timeout_s=30.0,
                      silent_radius_m=100.0)
    pl.update_estimate(estimate(0, 500.0, 520.0, t=0.0))     # 20 m away, never heard again
    here = pose(500.0, 500.0, 0.0)
    sp = settle(pl, here, 0.0, seconds=29.0)
    assert sp["mode"] == mode and sp["target_tag"] == 0 and pl.n_silent == 0
    sp = settle(pl, here, 29.0, seconds=3.0)
    assert sp["mode"] == "search" and pl.n_silent == 1
    pl.update_estimate(estimate(0, 500.0, 520.0, t=32.0))    # heard again: a target again
    assert settle(pl, here, 32.0, seconds=2.0)["mode"] == mode


def test_a_belief_broader_than_target_max_sd_is_left_to_the_search():
    # a tag heard once from afar: its cloud is still most of the area, its mean
    # says nothing (the area's middle); with target_max_sd_m the search goes on
    # until the belief is narrower than that
    pl = Planner(area=AREA, altitude=30.0, search_spacing_m=200.0, target_max_sd_m=100.0)
    pl.update_estimate(estimate(0, 500.0, 500.0, t=0.0, var=300.0 ** 2))
    sp = settle(pl, pose(100.0, 100.0, 0.0), 0.0)
    assert sp["mode"] == "search"
    pl.update_estimate(estimate(0, 500.0, 500.0, t=5.0, var=60.0 ** 2))
    sp = settle(pl, pose(100.0, 100.0, 5.0), 5.0)
    assert sp["mode"] == "continuous" and sp["target_tag"] == 0
    # elongated: the larger axis decides
    pl.update_estimate({**estimate(0, 500.0, 500.0, t=9.0), "cov": [150.0 ** 2, 0.0, 0.0, 10.0 ** 2]})
    assert settle(pl, pose(100.0, 100.0, 9.0), 9.0)["mode"] == "search"
    assert settle(Planner(area=AREA, altitude=30.0), pose(100.0, 100.0, 0.0), 0.0)["mode"] == "search"
    with pytest.raises(ValueError, match="target_max_sd_m"):
        Planner(area=AREA, target_max_sd_m=-1.0)


@pytest.mark.parametrize("mode", ALL_MODES)
def test_non_finite_estimates_are_rejected_and_change_nothing(mode):
    pl = make_planner(mode, area=AREA, altitude=30.0)
    good = estimate(0, 900.0, 500.0)
    for bad in (dict(good, x=float("nan")), dict(good, y=float("inf")),
                dict(good, cov=[400.0, 0.0, 0.0, float("nan")]),
                dict(good, time=float("nan")), dict(good, cov=[1.0, 2.0])):
        with pytest.raises(MessageError):
            pl.update_estimate(bad)
    sp = finite_setpoint(settle(pl, pose(500.0, 500.0, 0.0), 0.0))
    assert sp["mode"] == "search" and pl._candidates() == []
    pl.update_estimate(good)
    sp = finite_setpoint(settle(pl, pose(500.0, 500.0, 5.0), 5.0, seconds=10.0))
    assert sp["mode"] == mode and sp["target_tag"] == 0 and sp["vx"] > 5.0
