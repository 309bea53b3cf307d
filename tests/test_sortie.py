"""Which tags a sortie works on, chosen with the budget left (issue 22; docs/planner.md
"Endurance"): planning/sortie.py against brute force, and both planners skipping a
tag this battery cannot finish and turning home when none fits."""
import itertools

import numpy as np
import pytest

from gnuradio.gyrocopter.planning.informative import make_planner
from gnuradio.gyrocopter.planning.planner import RETURN_NOTHING_IN_REACH
from gnuradio.gyrocopter.planning.sortie import (EXACT_SUBSETS_MAX, choose_sortie_tags,
                                                  sortie_flight_s)


def brute_force(start, home, points, work, budget, speed, reach=0.0):
    """(count, seconds) of the best sortie by trying every order of every subset."""
    best = (0, sortie_flight_s(start, home, np.zeros((0, 2)), 0.0, speed))
    for r in range(1, len(points) + 1):
        for sub in itertools.combinations(range(len(points)), r):
            t = min(sortie_flight_s(start, home, points[list(p)], work[list(p)], speed, reach)
                    for p in itertools.permutations(sub))
            if t <= budget and (r > best[0] or (r == best[0] and t < best[1])):
                best = (r, t)
    return best


def test_sortie_flight_s_is_the_legs_at_speed_plus_the_work():
    # 0,0 -> 300,400 (500 m) -> 300,0 (400 m) -> home 0,0 (300 m): 1200 m at 10 m/s
    t = sortie_flight_s([0, 0], [0, 0], [[300, 400], [300, 0]], [20.0, 5.0], 10.0)
    assert t == pytest.approx(120.0 + 25.0)
    assert sortie_flight_s([0, 0], [30, 40], np.zeros((0, 2)), 7.0, 10.0) == pytest.approx(5.0)


def test_the_exact_choice_is_brute_force_on_small_cases():
    rng = np.random.default_rng(22)
    for _ in range(60):
        n = int(rng.integers(1, 7))
        points = rng.uniform(0.0, 1000.0, (n, 2))
        start, home = rng.uniform(0.0, 1000.0, 2), rng.uniform(0.0, 1000.0, 2)
        work = rng.uniform(0.0, 50.0, n)
        budget = float(rng.uniform(50.0, 400.0))
        chosen, seconds = choose_sortie_tags(start, home, points, work, budget, 10.0)
        count, best = brute_force(start, home, points, work, budget, 10.0)
        assert len(chosen) == count
        assert seconds == pytest.approx(best, abs=1e-9)
        if chosen:        # the indices are the tour's: its best order is that long
            t = min(sortie_flight_s(start, home, points[list(p)], work[list(p)], 10.0)
                    for p in itertools.permutations(chosen))
            assert t == pytest.approx(seconds) and t <= budget


def test_the_reach_shortens_every_leg_at_a_tag_and_the_choice_is_still_exact():
    # 0,0 -> 300,400 (500 - 100 m) -> 300,0 (400 - 200 m) -> home (300 - 100 m)
    t = sortie_flight_s([0, 0], [0, 0], [[300, 400], [300, 0]], 0.0, 10.0, reach_m=100.0)
    assert t == pytest.approx((400.0 + 200.0 + 200.0) / 10.0)
    # two tags 150 m apart seen from 100 m: no leg between them (never below 0)
    assert sortie_flight_s([0, 0], [0, 0], [[500, 0], [650, 0]], 0.0, 10.0, 100.0) == \
        pytest.approx((400.0 + 0.0 + 550.0) / 10.0)
    rng = np.random.default_rng(23)
    for _ in range(40):
        n = int(rng.integers(1, 6))
        points = rng.uniform(0.0, 1000.0, (n, 2))
        start, home = rng.uniform(0.0, 1000.0, 2), rng.uniform(0.0, 1000.0, 2)
        work = rng.uniform(0.0, 50.0, n)
        budget, reach = float(rng.uniform(50.0, 300.0)), float(rng.uniform(0.0, 200.0))
        chosen, seconds = choose_sortie_tags(start, home, points, work, budget, 10.0, reach)
        count, best = brute_force(start, home, points, work, budget, 10.0, reach)
        assert len(chosen) == count and seconds == pytest.approx(best, abs=1e-9)


def test_most_tags_first_then_the_shortest_flight():
    # two tags near home (2 x 100 m out and back) beat one slightly nearer the vehicle
    start = home = [0.0, 0.0]
    points = [[100.0, 0.0], [-100.0, 0.0], [0.0, 90.0]]
    chosen, seconds = choose_sortie_tags(start, home, points, 0.0, 45.0, 10.0)
    # best pair: (0, 2) or (1, 2): 10 + 13.45 + 9 = 32.45 s; all three need 50 s
    assert len(chosen) == 2 and 2 in chosen
    assert seconds == pytest.approx(10.0 + np.hypot(100.0, 90.0) / 10.0 + 9.0)


def test_nothing_fits_gives_no_tags_and_the_flight_home():
    chosen, seconds = choose_sortie_tags([0, 0], [300, 400], [[2000, 0]], 30.0, 100.0, 10.0)
    assert chosen == [] and seconds == pytest.approx(50.0)
    assert choose_sortie_tags([0, 0], [0, 0], np.zeros((0, 2)), 30.0, 100.0, 10.0)[0] == []


def test_beyond_the_exact_size_the_greedy_choice_fits_and_takes_the_near_ones():
    # tags every 100 m along a line from home: k of them need 2 * 100 k / 10 + 10 k s
    n = EXACT_SUBSETS_MAX + 4
    points = np.column_stack((100.0 * np.arange(1, n + 1), np.zeros(n)))
    for k in (1, 3, 7, n):
        budget = 20.0 * k + 10.0 * k + 1e-6
        chosen, seconds = choose_sortie_tags([0, 0], [0, 0], points, 10.0, budget, 10.0)
        assert chosen == list(range(k)), (k, chosen)
        assert seconds == pytest.approx(30.0 * k) and seconds <= budget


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
                      reserve_s=30.0, sortie_work_s=30.0, sortie_margin_s=30.0,
                      sortie_reach_m=0.0)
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
def test_a_chosen_tag_is_kept_while_it_fits_without_the_margin(mode):
    # at 225 s: 145 s to spend, 115 s with the margin; tag 1 needs 120 s
    pl = planner(mode, heard_at_take_off=False)
    pl.setpoint(pose(1000.0, 100.0, 200.0), 200.0)            # tag 1 taken up
    assert pl.sortie_tags == [1]
    sp = pl.setpoint(pose(1000.0, 100.0, 225.0), 225.0)
    assert sp["target_tag"] == 1 and pl.reserve_since is None
    fresh = planner(mode, heard_at_take_off=False)             # never took it up: home
    sp = fresh.setpoint(pose(1000.0, 100.0, 225.0), 225.0)
    assert sp["mode"] == "return" and fresh.return_reason == RETURN_NOTHING_IN_REACH


@pytest.mark.parametrize("mode", ["continuous", "informative"])
def test_a_sortie_turns_home_when_no_tag_left_fits_but_one_fits_a_fresh_battery(mode):
    # only tag 0: 180 s > 140 s; a fresh battery from home: 2 x 120 + 30 + 30 = 300 s
    # <= 400 - 30 s. Home now (900 m), not at the reserve (200 - 90 s = 110 s > 30 s).
    pl = planner(mode, tags=((0, 1300.0, 100.0),))
    sp = pl.setpoint(pose(1000.0, 100.0, 200.0), 200.0)
    assert sp["mode"] == "return" and sp["vx"] < 0.0
    assert pl.return_reason == RETURN_NOTHING_IN_REACH and pl.reserve_since == 200.0
    assert pl.setpoint(pose(1000.0, 100.0, 201.0), 201.0)["mode"] == "return"  # latched
    assert pl.setpoint(pose(*HOME, 300.0), 300.0)["mode"] == "hold" and pl.sortie_over
    pl.new_sortie(400.0)                    # the next battery goes for it from home
    assert pl.return_reason is None
    sp = pl.setpoint(pose(*HOME, 400.0), 400.0)
    assert sp["mode"] == mode and sp["target_tag"] == 0


@pytest.mark.parametrize("mode", ["continuous", "informative"])
def test_no_early_return_just_after_take_off_nor_for_a_tag_no_battery_can_do(mode):
    # 100 s batteries: tag 0 needs 2 x 120 + 30 s from home, more than any battery
    pl = planner(mode, flight_time_s=100.0, tags=((0, 1300.0, 100.0),))
    sp = pl.setpoint(pose(*HOME, 10.0), 10.0)
    assert sp["mode"] == mode and sp["target_tag"] == 0 and pl.reserve_since is None
    # with 320 s left the model says tag 0 (270 s from home, 300 s with the margin)
    # fits only a fresh battery (320 + flown - 30 s): 20 s after take-off, less than
    # sortie_work_s flown, a fresh one would do no better, so it works on it; 31 s
    # after, with the battery's figure as low, the sortie turns home
    pl = planner(mode, tags=((0, 1300.0, 100.0),))
    pl.update_battery(20.0, 320.0)
    sp = pl.setpoint(pose(*HOME, 20.0), 20.0)
    assert sp["mode"] == mode and sp["target_tag"] == 0 and pl.reserve_since is None
    pl.update_battery(31.0, 299.5)
    pl.setpoint(pose(*HOME, 31.0), 31.0)
    assert pl.reserve_since == 31.0 and pl.return_reason == RETURN_NOTHING_IN_REACH


def test_without_a_budget_there_is_no_sortie_choice():
    pl = planner("continuous", flight_time_s=None)
    sp = pl.setpoint(pose(1000.0, 100.0, 5000.0), 5000.0)
    assert sp["target_tag"] == 0 and pl.return_reason is None
    with pytest.raises(ValueError, match="sortie_margin_s"):
        make_planner("continuous", sortie_margin_s=-1.0)
    with pytest.raises(ValueError, match="sortie_work_s"):
        make_planner("informative", sortie_work_s=float("nan"))
