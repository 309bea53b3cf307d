"""Which tags a sortie works on, chosen with the budget left (issue 22; docs/planner.md
"Endurance"): planning/sortie.py's flight time, both planners skipping a tag this
battery cannot finish, keeping a tag taken up, and putting all the work on one tag
when none fits."""
import numpy as np
import pytest

from gnuradio.gyrocopter.planning.informative import make_planner
from gnuradio.gyrocopter.planning.sortie import sortie_flight_s


def test_sortie_flight_s_is_the_legs_at_speed_plus_the_work():
    # 0,0 -> 300,400 (500 m) -> 300,0 (400 m) -> home 0,0 (300 m): 1200 m at 10 m/s
    t = sortie_flight_s([0, 0], [0, 0], [[300, 400], [300, 0]], [20.0, 5.0], 10.0)
    assert t == pytest.approx(120.0 + 25.0)
    assert sortie_flight_s([0, 0], [30, 40], np.zeros((0, 2)), 7.0, 10.0) == pytest.approx(5.0)


def test_the_reach_shortens_every_leg_at_a_tag():
    # 0,0 -> 300,400 (500 - 100 m) -> 300,0 (400 - 200 m) -> home (300 - 100 m)
    t = sortie_flight_s([0, 0], [0, 0], [[300, 400], [300, 0]], 0.0, 10.0, reach_m=100.0)
    assert t == pytest.approx((400.0 + 200.0 + 200.0) / 10.0)
    # two tags 150 m apart seen from 100 m: no leg between them (never below 0)
    assert sortie_flight_s([0, 0], [0, 0], [[500, 0], [650, 0]], 0.0, 10.0, 100.0) == \
        pytest.approx((400.0 + 0.0 + 550.0) / 10.0)
    # one reach per point
    assert sortie_flight_s([0, 0], [0, 0], [[500, 0]], 5.0, 10.0, [50.0]) == \
        pytest.approx(90.0 + 5.0)


# -- both planners: the sortie's tags are those this battery can finish ------------------

HOME = (100.0, 100.0)
AREA = (0.0, 2000.0, 0.0, 2000.0)


def estimate(tag, x, y, t=0.0):
    var = 400.0
    return {"tag": tag, "time": t, "x": x, "y": y, "cov": [var, 0.0, 0.0, var],
            "det_cov": var * var, "localized": False, "n_eff": 100.0, "n_updates": 10}


def pose(x, y, t):
    return {"time": t, "x": x, "y": y, "z": 50.0, "yaw": 0.0, "vx": 0.0, "vy": 0.0,
            "vz": 0.0, "yaw_rate": 0.0}


def planner(mode, flight_time_s=400.0, tags=((0, 1300.0, 100.0), (1, 600.0, 100.0)),
            heard_at_take_off=True):
    """Home at HOME (its first pose at t = 0); then at (1000, 100) at t = 200 s. Tag 0
    is 300 m from there but 1200 m from home; tag 1 400 m from there, 500 m from home.
    Heard before take-off (a sortie chosen then) or just after it."""
    pl = make_planner(mode, area=AREA, speed=10.0, flight_time_s=flight_time_s,
                      reserve_s=30.0, sortie_choice=True, sortie_work_s=30.0,
                      sortie_margin_s=30.0, sortie_reach_m=0.0)
    if not heard_at_take_off:
        pl.setpoint(pose(*HOME, 0.0), 0.0)
    for tag, x, y in tags:
        pl.update_estimate(estimate(tag, x, y))
    if heard_at_take_off:
        pl.setpoint(pose(*HOME, 0.0), 0.0)
    return pl


@pytest.mark.parametrize("mode", ["continuous", "informative"])
def test_a_sortie_skips_the_nearest_tag_when_this_battery_cannot_finish_it(mode):
    # 200 s left, reserve 30, margin 30: 140 s to spend. Tag 0: 30 s out + 30 s work +
    # 120 s home = 180 s; tag 1: 40 + 30 + 50 = 120 s. Algorithm 1 would fly to tag 0.
    pl = planner(mode)
    sp = pl.setpoint(pose(1000.0, 100.0, 200.0), 200.0)
    assert sp["mode"] == mode and sp["target_tag"] == 1
    assert sp["vx"] < 0.0                       # toward tag 1, west, not tag 0 east
    assert pl.reserve_since is None
    endless = planner(mode, flight_time_s=None)
    sp = endless.setpoint(pose(1000.0, 100.0, 200.0), 200.0)
    assert sp["target_tag"] == 0 and sp["vx"] > 0.0


@pytest.mark.parametrize("mode", ["continuous", "informative"])
def test_a_tag_taken_up_is_kept_while_it_fits_without_the_margin(mode):
    # at (1000, 100): tag 2 at (1000, 300) needs 20 + 30 + 92.2 = 142 s, tag 1 at
    # (600, 100) 40 + 30 + 50 = 120 s. At 200 s (170 s to spend, 140 with the
    # margin) only tag 2 is heard: it fits only without the margin, and is taken up
    # rather than left. At 219 s (151 s, 121 with the margin) tag 1 is heard: it fits
    # with the margin, tag 2 only without: tag 2 is kept beside it, and a planner
    # that never took tag 2 up leaves it.
    pl = planner(mode, tags=((2, 1000.0, 300.0),), heard_at_take_off=False)
    sp = pl.setpoint(pose(1000.0, 100.0, 200.0), 200.0)
    assert pl.sortie_tags == [2] and sp["target_tag"] == 2 and pl.reserve_since is None
    pl.update_estimate(estimate(1, 600.0, 100.0))
    sp = pl.setpoint(pose(1000.0, 100.0, 219.0), 219.0)
    assert pl.sortie_tags == [1, 2]
    fresh = planner(mode, tags=((2, 1000.0, 300.0), (1, 600.0, 100.0)), heard_at_take_off=False)
    sp = fresh.setpoint(pose(1000.0, 100.0, 219.0), 219.0)   # never took tag 2 up
    assert fresh.sortie_tags == [1] and sp["target_tag"] == 1 and fresh.reserve_since is None


@pytest.mark.parametrize("mode", ["continuous", "informative"])
def test_when_no_tag_fits_all_the_work_goes_to_the_one_this_flight_does_quickest(mode):
    # at (1000, 100) at 260 s: 140 s left, 110 to spend. Tag 0 at (1150, 100), the
    # nearest: 15 + 30 + 105 = 150 s; tag 1 at (650, 100): 35 + 30 + 55 = 120 s. Neither
    # fits: the sortie works on tag 1 (west), not on both nor the nearest, and flies
    # on (home is 90 s away: 50 s over the reserve) until the reserve sends it home.
    pl = planner(mode, tags=((0, 1150.0, 100.0), (1, 650.0, 100.0)), heard_at_take_off=False)
    sp = pl.setpoint(pose(1000.0, 100.0, 260.0), 260.0)
    assert pl.sortie_tags == [1] and sp["target_tag"] == 1 and sp["vx"] < 0.0
    assert sp["mode"] == mode and pl.reserve_since is None
    endless = planner(mode, flight_time_s=None, tags=((0, 1150.0, 100.0), (1, 650.0, 100.0)),
                      heard_at_take_off=False)
    if mode == "continuous":                  # Algorithm 1 alone: the nearest, east
        sp = endless.setpoint(pose(1000.0, 100.0, 260.0), 260.0)
        assert sp["target_tag"] == 0 and sp["vx"] > 0.0
    sp = pl.setpoint(pose(700.0, 100.0, 340.0), 340.0)   # 60 s left, 60 s home: the reserve
    assert sp["mode"] == "return" and pl.reserve_since == 340.0


def test_without_a_budget_or_the_option_there_is_no_sortie_choice():
    pl = planner("continuous", flight_time_s=None)
    sp = pl.setpoint(pose(1000.0, 100.0, 5000.0), 5000.0)
    assert sp["target_tag"] == 0 and pl.sortie_tags is None
    off = make_planner("continuous", area=AREA, speed=10.0, flight_time_s=400.0, reserve_s=30.0)
    for tag, x, y in ((0, 1300.0, 100.0), (1, 600.0, 100.0)):
        off.update_estimate(estimate(tag, x, y))
    off.setpoint(pose(*HOME, 0.0), 0.0)
    sp = off.setpoint(pose(1000.0, 100.0, 200.0), 200.0)     # the nearest, as ever
    assert sp["target_tag"] == 0 and off.sortie_tags is None
    with pytest.raises(ValueError, match="sortie_choice"):
        make_planner("continuous", sortie_choice="yes")
    with pytest.raises(ValueError, match="sortie_margin_s"):
        make_planner("continuous", sortie_margin_s=-1.0)
    with pytest.raises(ValueError, match="sortie_work_s"):
        make_planner("informative", sortie_work_s=float("nan"))
