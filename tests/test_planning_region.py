"""The planner flies the survey polygon less its no-fly zones (planning/region.py).

* the region's geometry: signed clearance, projection of goals, routes around a zone and
  a concave corner, search lanes clipped to the region;
* every planner mode, flown in closed loop on the kinematic vehicle, keeps the vehicle
  and its commanded look-ahead point inside the polygon and out of the zone while its
  goals lie in the zone and outside the polygon, and still gets near them;
* the search flies its clipped lanes without leaving the region; the flight home ends
  at the allowed point nearest a home on the polygon's corner;
* a pulse-level mission (fixed seeds) on a concave polygon with a no-fly zone between
  the tags localizes every tag without leaving the region, where the same mission on
  the bounding box enters the zone and the notch;
* the scenario's ``area.no_fly`` is validated and round-trips.
"""
import json

import numpy as np
import pytest
import yaml

from gnuradio.gyrocopter.core.paths import data_path
from gnuradio.gyrocopter.core.scenario import ScenarioError, scenario_from_dict
from gnuradio.gyrocopter.mission.pulse_engine import run_mission
from gnuradio.gyrocopter.planning.informative import make_planner
from gnuradio.gyrocopter.planning.region import SurveyRegion
from gnuradio.gyrocopter.sim.vehicle import MultirotorModel

# 500 m x 500 m with a wedge-shaped notch cut from the north edge (apex at (250, 300))
# and a no-fly square south of it: the straight line from the start (250, 10) north,
# and from the west arm to the east arm, both cross forbidden ground.
POLY = [[0, 0], [500, 0], [500, 500], [320, 500], [250, 300], [180, 500], [0, 500]]
ZONE = [[200, 120], [300, 120], [300, 200], [200, 200]]
AREA = (0.0, 500.0, 0.0, 500.0)
ALL_MODES = ["continuous", "discretized", "informative"]


def region():
    return SurveyRegion(POLY, [ZONE])


def estimate(tag, x, y, var=900.0, localized=False, n_updates=5):
    return {"tag": tag, "time": 0.0, "x": float(x), "y": float(y), "cov": [var, 0.0, 0.0, var],
            "det_cov": var * var, "localized": localized, "n_eff": 100.0, "n_updates": n_updates}


def fly(planner, seconds, x=250.0, y=10.0, dt=0.1, on_step=None):
    """Closed loop on the kinematic vehicle; (positions (N, 2), look-ahead points (N, 2))."""
    v = MultirotorModel(x=x, y=y, z=80.0)
    pos, ahead = [], []
    for k in range(int(seconds / dt)):
        t = k * dt
        pose = dict(v.pose(), time=t)
        if on_step is not None:
            on_step(planner, t)
        sp = planner.setpoint(pose, t)
        v.command(sp["vx"], sp["vy"], sp["vz"], sp["yaw_rate"])
        v.step(dt)
        pos.append((v.x, v.y))
        ahead.append((pose["x"] + sp["vx"] * planner.fence_lookahead_s,
                      pose["y"] + sp["vy"] * planner.fence_lookahead_s))
    return np.array(pos), np.array(ahead)


# --- geometry ---------------------------------------------------------------------

def test_clearance_is_positive_inside_and_negative_in_the_zone_the_notch_and_outside():
    r = region()
    c = r.clearance(np.array([[100, 100], [250, 160], [250, 450], [-20, 100], [250, 250]]))
    assert c[0] == pytest.approx(100.0)
    assert c[1] == pytest.approx(-40.0)          # inside the zone: 40 m from its edge
    assert c[2] < 0 and c[3] == pytest.approx(-20.0)
    assert 0 < c[4] <= 50.0                      # between the zone and the notch's apex


def test_goals_are_projected_to_the_nearest_allowed_point():
    r = region()
    for goal in ([250, 160], [250, 450], [-50, 250], [600, 600], [260, 198]):
        p = r.project(goal)
        assert r.allowed(p), goal
        # no allowed grid point is markedly nearer than the projection
        gx, gy = np.meshgrid(np.arange(-5, 506, 5.0), np.arange(-5, 506, 5.0))
        grid = np.stack((gx.ravel(), gy.ravel()), axis=1)
        grid = grid[r.allowed(grid)]
        nearest = np.min(np.hypot(*(grid - np.asarray(goal, float)).T))
        assert np.hypot(*(p - goal)) <= nearest + 16.0, goal
    inside = np.array([100.0, 100.0])
    assert np.array_equal(r.project(inside), inside)


@pytest.mark.parametrize("start, goal", [((250, 40), (250, 250)),      # across the zone
                                         ((100, 420), (420, 420)),     # across the notch
                                         ((400, 300), (150, 150))])
def test_a_route_flown_waypoint_by_waypoint_stays_clear_and_arrives(start, goal):
    r = region()
    at = np.asarray(start, float)
    legs = []
    for _ in range(20):
        nxt = r.route(at, goal, capture_m=10.0)
        legs.append((at, nxt))
        if np.allclose(nxt, goal):
            break
        at = nxt
    assert np.allclose(legs[-1][1], goal), legs
    assert len(legs) >= 2                      # the straight line was not clear
    starts, ends = np.array([a for a, _ in legs]), np.array([b for _, b in legs])
    assert np.all(r.segment_clearance(starts, ends) >= r.hard_m - 1e-6)


def test_search_lanes_are_cut_to_the_region_and_cover_it():
    r = region()
    wps = np.array(r.lawnmower(100.0, (250.0, 10.0)))
    assert np.all(r.allowed(wps))
    lane_x = sorted(set(np.round(wps[:, 0], 6)))
    assert len(lane_x) == 5
    # the lane through the zone is two runs (four waypoints) on either side of it
    middle = wps[np.isclose(wps[:, 0], 250.0)]
    assert len(middle) == 4 and not np.any((middle[:, 1] > 200) & (middle[:, 1] < 120))
    # every allowed point is within half a spacing of a run, diagonally at the run's
    # ends (as the rectangle's lawnmower), plus the inset
    runs = wps.reshape(-1, 2, 2)
    gx, gy = np.meshgrid(np.arange(0, 501, 10.0), np.arange(0, 501, 10.0))
    grid = np.stack((gx.ravel(), gy.ravel()), axis=1)
    grid = grid[r.allowed(grid)]
    from gnuradio.gyrocopter.planning.region import point_segment_distance
    d = np.min(point_segment_distance(grid, runs[:, 0], runs[:, 1]), axis=1)
    assert d.max() <= 50.0 * np.sqrt(2.0) + r.inset_m


def test_a_polygon_too_thin_for_the_inset_is_refused():
    with pytest.raises(ValueError, match="inset_m"):
        SurveyRegion([[0, 0], [100, 0], [100, 8], [0, 8]], inset_m=10.0)
    with pytest.raises(ValueError, match="no_fly\\[0\\]"):
        SurveyRegion(POLY, [[[0, 0], [1, 1]]])


# --- the planners in closed loop ----------------------------------------------------

@pytest.mark.parametrize("mode", ALL_MODES)
def test_no_setpoint_leads_out_of_the_polygon_or_into_the_zone(mode):
    """Beliefs in the zone and in the notch (outside the polygon): the vehicle goes
    near each goal's allowed projection and never leaves the region, nor does any
    setpoint's look-ahead point."""
    r = region()
    p = make_planner(mode=mode, speed=10.0, area=AREA, polygon=POLY, no_fly=[ZONE],
                     n_tags=2, altitude=80.0, return_home=False)
    goals = {0: (250.0, 160.0), 1: (250.0, 450.0)}
    closest = {0: np.inf, 1: np.inf}

    def beliefs(planner, t):
        # tag 0 first; after 60 s it is localized and tag 1 (in the notch) is the target
        planner.update_estimate(dict(estimate(0, *goals[0], localized=t >= 60.0), time=t))
        if t >= 60.0:
            planner.update_estimate(dict(estimate(1, *goals[1]), time=t))
    pos, ahead = fly(p, 150.0, on_step=beliefs)
    assert r.clearance(pos).min() > 0.5 * r.hard_m
    assert r.segment_clearance(pos, ahead).min() > 0.0
    for tag, sl in ((0, slice(0, 600)), (1, slice(600, None))):
        closest[tag] = np.min(np.hypot(*(pos[sl] - r.project(goals[tag])).T))
    # near the allowed point nearest each goal (the informative planner stands off)
    limit = 40.0 if mode == "informative" else 20.0
    assert closest[0] < limit and closest[1] < limit, closest


@pytest.mark.parametrize("mode", ALL_MODES)
def test_the_same_goals_without_the_region_cross_the_zone(mode):
    """The guard is what keeps the flight out: on the bounding box alone it goes in."""
    r = region()
    p = make_planner(mode=mode, speed=10.0, area=AREA, n_tags=1, altitude=80.0)
    p.update_estimate(estimate(0, 250.0, 160.0))
    pos, _ = fly(p, 40.0)
    assert r.clearance(pos).min() < -20.0


def test_the_search_flies_its_lanes_inside_the_region():
    r = region()
    p = make_planner(mode="continuous", speed=10.0, area=AREA, polygon=POLY, no_fly=[ZONE],
                     search_spacing_m=100.0, altitude=80.0)
    pos, ahead = fly(p, 400.0)
    assert r.clearance(pos).min() > 0.5 * r.hard_m
    assert r.segment_clearance(pos, ahead).min() > 0.0
    wps = np.array(p.search_pattern((250.0, 10.0)))
    reached = [np.min(np.hypot(*(pos - w).T)) for w in wps[:8]]
    assert max(reached) < 15.0, reached          # the first two lanes' runs, in order


def test_the_flight_home_ends_at_the_allowed_point_nearest_a_corner_home():
    r = region()
    p = make_planner(mode="continuous", speed=10.0, area=AREA, polygon=POLY, no_fly=[ZONE],
                     n_tags=1, altitude=80.0, hold_s=1.0)
    p.update_estimate(estimate(0, 420.0, 420.0, localized=True))
    pos, ahead = fly(p, 120.0, x=2.0, y=2.0)     # home on the polygon's corner
    assert r.clearance(pos[20:]).min() > 0.5 * r.hard_m   # out of the band at once
    assert r.segment_clearance(pos, ahead).min() > -3.0
    end = r.project((2.0, 2.0))
    assert np.hypot(*(pos[-1] - end)) < p.home_radius_m + 1.0


# --- a pulse-level mission -------------------------------------------------------------

def polygon_scenario(area):
    d = yaml.safe_load(open(data_path("scenarios/suite/ci_fast_small.yaml")))
    d["area"] = area
    t0, t1 = d["tags"]
    d["tags"] = [dict(t0, x=110.0, y=400.0), dict(t1, x=250.0, y=255.0),
                 dict(t1, name="tag2", freq_hz=150.07e6, x=420.0, y=420.0, freq_offset_hz=150.0)]
    d["tag_defaults"]["sigma_q_m"] = 2.0
    d["estimator"]["sigma_q_m"] = 2.0
    return scenario_from_dict(d)


@pytest.mark.parametrize("mode, seed", [("continuous", 1), ("informative", 0), ("informative", 2)])
def test_a_mission_on_a_concave_polygon_with_a_zone_localizes_every_tag_inside(mode, seed):
    r = region()
    sc = polygon_scenario({"polygon": POLY, "no_fly": [ZONE]})
    res = run_mission(sc, planner_mode=mode, seed=seed, max_time_s=400.0, path_rate_hz=10.0)
    path = np.column_stack((res.vehicle_path["x"], res.vehicle_path["y"]))
    assert r.clearance(path).min() > 0.0
    assert res.tags_localized == 3, [t["localized"] for t in res.tags]
    assert max(t["error_m"] for t in res.tags) < 50.0


def test_the_same_mission_on_the_bounding_box_enters_the_zone_or_the_notch():
    r = region()
    sc = polygon_scenario({"xmin": 0.0, "xmax": 500.0, "ymin": 0.0, "ymax": 500.0})
    res = run_mission(sc, planner_mode="continuous", seed=1, max_time_s=400.0,
                      path_rate_hz=10.0)
    path = np.column_stack((res.vehicle_path["x"], res.vehicle_path["y"]))
    assert r.clearance(path).min() < -10.0


# --- the scenario key ------------------------------------------------------------------

def test_area_no_fly_round_trips_and_bad_zones_are_refused_naming_the_key():
    sc = polygon_scenario({"polygon": POLY, "no_fly": [ZONE]})
    again = scenario_from_dict(json.loads(json.dumps(sc.to_dict())))
    assert again.area.no_fly == sc.area.no_fly == [[[float(a), float(b)] for a, b in ZONE]]
    for bad, key in (([[[0, 0], [10, 0]]], "area.no_fly[0]"),
                     ([ZONE, [[0, 0], [100, 0], [0, 100], [100, 100]]], "area.no_fly[1]"),
                     ([[[0, 0], [10, "x"], [0, 10]]], "area.no_fly[0][1]"),
                     ("square", "area.no_fly")):
        with pytest.raises(ScenarioError) as err:
            polygon_scenario({"polygon": POLY, "no_fly": bad})
        assert f"key '{key}'" in str(err.value) and "\n" not in str(err.value)


# --- the flowgraph's option strings ------------------------------------------------------

def test_polygon_option_strings_round_trip_and_bad_ones_name_the_option():
    from gnuradio.gyrocopter.core.polygon import format_polygons_enu, parse_polygons_enu
    from gnuradio.gyrocopter.planner_block import region_options
    text = format_polygons_enu([ZONE, POLY])
    assert parse_polygons_enu(text, "no_fly_enu") == [[[float(a), float(b)] for a, b in p]
                                                     for p in (ZONE, POLY)]
    assert parse_polygons_enu("", "no_fly_enu") == []
    opts = region_options(format_polygons_enu([POLY]), format_polygons_enu([ZONE]))
    p = make_planner(mode="continuous", area=AREA, **opts)
    assert p.region is not None and len(p.region.zones) == 1
    assert make_planner(mode="continuous", area=AREA, **region_options("", "")).region is None
    for poly, zones, name in (("0,0;1,x;0,1", "", "polygon_enu"), ("", "0,0;1,0", "no_fly_enu"),
                              (format_polygons_enu([POLY, ZONE]), "", "polygon_enu")):
        with pytest.raises(ValueError, match=name):
            region_options(poly, zones)
