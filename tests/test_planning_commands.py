"""The operator's commands to the planner (docs/planner.md "Operator commands"):
set aside / bring back, pause / resume, choose the next tag, forget; validated,
in every mode (Planner and InformativePlanner share them)."""
import math

import pytest

from gnuradio.gyrocopter.core.messages import MessageError
from gnuradio.gyrocopter.planning.informative import make_planner

AREA = (0.0, 1000.0, 0.0, 1000.0)
ALL_MODES = ["continuous", "discretized", "informative"]


def estimate(tag, x, y, t=0.0, localized=False, n_updates=10, var=400.0):
    return {"tag": tag, "time": t, "x": x, "y": y, "cov": [var, 0.0, 0.0, var],
            "det_cov": var * var, "localized": localized, "n_eff": 100.0, "n_updates": n_updates}


def pose(x, y, t, z=30.0):
    return {"time": t, "x": x, "y": y, "z": z, "yaw": 0.0}


def settle(planner, p, t0, seconds=3.0, dt=0.1):
    sp = None
    for k in range(int(round(seconds / dt))):
        t = t0 + k * dt
        sp = planner.setpoint(dict(p, time=t), t)
    return sp


def two_tags(mode, **kw):
    pl = make_planner(mode, area=AREA, altitude=30.0, **kw)
    pl.update_estimate(estimate(0, 560.0, 500.0))      # 60 m east: the nearest
    pl.update_estimate(estimate(1, 500.0, 900.0))      # 400 m north
    return pl


@pytest.mark.parametrize("mode", ALL_MODES)
def test_choose_overrides_the_nearest_until_localized(mode):
    pl = two_tags(mode)
    here = pose(500.0, 500.0, 0.0)
    assert settle(pl, here, 0.0)["target_tag"] == 0
    ok, text = pl.command({"cmd": "choose", "tag": 1})
    assert ok and "tag1 chosen" in text and pl.chosen == 1
    sp = settle(pl, here, 3.0)
    assert sp["target_tag"] == 1 and sp["mode"] == mode
    assert sp["vy"] > 5.0 and abs(sp["vx"]) < 3.0        # north, toward tag 1 (400 m)
    # tag 1 localized: the choice ends, the nearest rule is back
    pl.update_estimate(estimate(1, 500.0, 900.0, t=6.0, localized=True))
    assert pl.chosen is None and "localized" in pl.choice_ended
    assert settle(pl, here, 6.0)["target_tag"] == 0


@pytest.mark.parametrize("mode", ALL_MODES)
def test_set_aside_until_brought_back_even_when_updated(mode):
    pl = two_tags(mode)
    here = pose(500.0, 500.0, 0.0)
    ok, _ = pl.command({"cmd": "set_aside", "tag": 0})
    assert ok and pl.set_aside_tags() == [0]
    assert settle(pl, here, 0.0)["target_tag"] == 1
    # an update does not bring it back (unlike a silent target): only the operator does
    pl.update_estimate(estimate(0, 560.0, 500.0, t=3.0, n_updates=20))
    assert settle(pl, here, 3.0)["target_tag"] == 1
    assert pl.command({"cmd": "bring_back", "tag": 0})[0]
    assert pl.set_aside_tags() == [] and settle(pl, here, 6.0)["target_tag"] == 0
    # set aside the chosen tag: the choice ends
    pl.command({"cmd": "choose", "tag": 1})
    pl.command({"cmd": "set_aside", "tag": 1})
    assert pl.chosen is None and "set aside" in pl.choice_ended
    assert settle(pl, here, 9.0)["target_tag"] == 0
    # bring back what was not set aside: refused, counted
    ok, text = pl.command({"cmd": "bring_back", "tag": 0})
    assert not ok and "not set aside" in text and pl.n_refused == 1


def test_set_aside_every_open_tag_ends_the_mission_instead_of_searching():
    pl = make_planner("continuous", area=AREA, altitude=30.0, hold_s=0.0)
    pl.update_estimate(estimate(0, 560.0, 500.0, localized=True))
    pl.update_estimate(estimate(1, 500.0, 900.0))
    here = pose(500.0, 500.0, 0.0)
    assert settle(pl, here, 0.0)["target_tag"] == 1
    pl.command({"cmd": "set_aside", "tag": 1})
    assert settle(pl, here, 3.0)["mode"] in ("hold", "return")
    pl.command({"cmd": "bring_back", "tag": 1})
    assert settle(pl, here, 6.0)["target_tag"] == 1


@pytest.mark.parametrize("mode", ALL_MODES)
def test_pause_holds_in_place_and_resume_never_overrides_the_commander(mode):
    pl = two_tags(mode)
    here = pose(500.0, 500.0, 0.0)
    assert settle(pl, here, 0.0)["mode"] == mode
    assert pl.command({"cmd": "pause"})[0] and pl.paused
    sp = settle(pl, here, 3.0, seconds=0.2)
    assert sp["mode"] == "hold" and sp["vx"] == sp["vy"] == sp["yaw_rate"] == 0.0
    # the commander's status: the pilot took over; resume lifts only the pause
    pl.hold_plan(True)
    ok, text = pl.command({"cmd": "resume"})
    assert ok and "stays held" in text and not pl.paused
    assert settle(pl, here, 4.0, seconds=0.2)["mode"] == "hold"
    pl.hold_plan(False)
    assert settle(pl, here, 5.0)["mode"] == mode
    # the commander releasing its hold does not lift an operator's pause
    pl.command({"cmd": "pause"})
    pl.hold_plan(True)
    pl.hold_plan(False)
    assert settle(pl, here, 8.0, seconds=0.2)["mode"] == "hold"
    assert pl.operator_state()["paused"] is True


def test_choose_refuses_what_cannot_be_a_target_and_brings_back_a_set_aside_tag():
    pl = two_tags("continuous", n_tags=3)
    pl.update_estimate(estimate(2, 100.0, 100.0, n_updates=0))
    ok, text = pl.command({"cmd": "choose", "tag": 2})
    assert not ok and "not heard" in text and pl.chosen is None
    pl.update_estimate(estimate(2, 100.0, 100.0, localized=True))
    assert not pl.command({"cmd": "choose", "tag": 2})[0]
    pl.command({"cmd": "set_aside", "tag": 1})
    assert pl.command({"cmd": "choose", "tag": 1})[0]
    assert pl.set_aside_tags() == [] and pl.chosen == 1
    assert pl.n_refused == 2 and pl.n_commands == 2


def test_forget_drops_the_planners_belief_and_choice():
    pl = two_tags("continuous")
    pl.command({"cmd": "choose", "tag": 1})
    assert pl.command({"cmd": "forget", "tag": 1})[0]
    assert pl.chosen is None
    assert settle(pl, pose(500.0, 500.0, 0.0), 0.0)["target_tag"] == 0


@pytest.mark.parametrize("bad, key", [
    ("pause", "expected a dict"), ({}, "'cmd'"), ({"cmd": "fly_away"}, "'cmd'"),
    ({"cmd": "choose"}, "'tag'"), ({"cmd": "choose", "tag": -1}, "'tag'"),
    ({"cmd": "choose", "tag": 64}, "'tag'"), ({"cmd": "set_aside", "tag": True}, "'tag'"),
    ({"cmd": "set_aside", "tag": 1.5}, "'tag'"), ({"cmd": "choose", "tag": math.nan}, "'tag'"),
    ({"cmd": "choose", "tag": 3}, "not one of the 3 tags")])
def test_malformed_commands_are_refused_by_key_and_change_nothing(bad, key):
    pl = two_tags("continuous", n_tags=3)
    before = pl.operator_state()
    with pytest.raises(MessageError, match=key):
        pl.command(bad)
    assert pl.operator_state() == before and pl.n_commands == 0
