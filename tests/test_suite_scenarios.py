"""The scenario suite of issue 21 (data/scenarios/suite/, `gyrocopter bench --suite`).

* every suite scenario loads by name and is at least as hard as the issue asks
  (relief, roughness, tags in valleys, fast tags, a 3:1 strip, close pairs, tags
  outside the edge, a polygon, the mismatches);
* the survey-condition keys are validated with one-line errors naming the key, and
  their defaults change nothing;
* the simulator's models do what docs/simulator.md "Survey conditions" says
  (motion statistics, polygon containment, attitude, shadowing, fading, the pose
  the estimator sees) and a mission applies the scenario's tracker and planner
  options, the caller's overriding them;
* the suite metrics are computed right on a constructed case (completion
  excludes suspect tags, coverage of the 95 % ellipse at localization and, grown
  by the tracker's random walk, at the end);
* the two small CI scenarios run at pulse level on fixed seeds through the
  suite's own task function, and `gyrocopter bench --suite` writes its report.
"""
import copy
import json
import math

import numpy as np
import pytest
import yaml

from gnuradio.gyrocopter.analysis import montecarlo as mc
from gnuradio.gyrocopter.cli.main import main
from gnuradio.gyrocopter.core.confidence import CHI2_2DOF_95, CHI2_2DOF_999
from gnuradio.gyrocopter.core.paths import data_path
from gnuradio.gyrocopter.core.scenario import (TRACKER_MODELS, ScenarioError, load_scenario,
                                                scenario_from_dict)
from gnuradio.gyrocopter.estimation.tracker import MODELS
from gnuradio.gyrocopter.mission.setup import MissionSetup
from gnuradio.gyrocopter.mission.suite import run_suite_task
from gnuradio.gyrocopter.sim.pulse_level import PulseLevelSimulator
from gnuradio.gyrocopter.sim.vehicle import scripted_track

SUITE = mc.suite_scenario_names()


def paper_dict():
    with open(data_path("scenarios", "paper_sim.yaml")) as f:
        return yaml.safe_load(f)


def with_keys(**sections):
    d = paper_dict()
    for k, v in sections.items():
        d[k] = v
    return d


def area_relief(sim, sc):
    a = sc.area.as_tuple()
    gx, gy = np.meshgrid(np.arange(a[0], a[1] + 1, 10.0), np.arange(a[2], a[3] + 1, 10.0))
    h = sim.terrain.height(gx, gy)
    return float(h.max() - h.min())


def ring_depth(terrain, x, y, r=150.0):
    a = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    return float(np.mean(terrain.height(x + r * np.cos(a), y + r * np.sin(a)))
                 - terrain.height(np.array([x]), np.array([y]))[0])


# --- the suite itself --------------------------------------------------------------

def test_every_suite_scenario_loads_by_name():
    assert len(SUITE) >= 14
    for name in SUITE:
        sc = load_scenario(name)
        assert sc.name == name.split("/")[1]
        assert sc.duration_s <= 1500            # the suite's time cap keeps --suite short


def test_rough_terrain_is_as_rough_as_the_issue_and_tags_sit_in_valleys():
    hardest = load_scenario("suite/rough_valleys")
    sim = PulseLevelSimulator(hardest)
    assert hardest.area.xmax - hardest.area.xmin == 1000.0
    assert area_relief(sim, hardest) >= 180.0
    assert hardest.terrain.spectral_exponent <= 2.6
    levels = []
    for name in ("suite/rough_moderate", "suite/rough_ridges", "suite/rough_valleys"):
        sc = load_scenario(name)
        s = PulseLevelSimulator(sc)
        levels.append(area_relief(s, sc))
        for t in sc.tags:                        # each tag well below its surroundings
            assert ring_depth(s.terrain, t.x, t.y) > 25.0, (name, t.name)
        # the vehicle clears the ground near the area
        a = sc.area.as_tuple()
        gx, gy = np.meshgrid(np.arange(a[0] - 100, a[1] + 101, 10.0),
                             np.arange(a[2] - 100, a[3] + 101, 10.0))
        assert sc.vehicle.altitude_m > s.terrain.height(gx, gy).max() + 20.0
    assert levels == sorted(levels) and levels[1] >= 180.0


def test_the_other_conditions_are_in_the_suite():
    strip = load_scenario("suite/long_strip")
    a = strip.area
    assert (a.xmax - a.xmin) >= 2000 and (a.ymax - a.ymin) >= 600
    assert (a.xmax - a.xmin) / (a.ymax - a.ymin) >= 3.0 and len(strip.tags) == 6
    assert strip.vehicle.x - a.xmin < 0.05 * (a.xmax - a.xmin)       # starts at one end
    assert all(t.sigma_q_m >= 5.0 for t in load_scenario("suite/fast_tags").tags)
    assert {t.motion.model for t in load_scenario("suite/stop_and_go").tags} == {"stop_and_go"}
    assert {t.motion.model for t in load_scenario("suite/home_range").tags} == {"home_range"}
    edge = load_scenario("suite/edge_tags")
    outside = [t for t in edge.tags if not (edge.area.xmin <= t.x <= edge.area.xmax
                                            and edge.area.ymin <= t.y <= edge.area.ymax)]
    assert outside and edge.area.tag_margin_m > 0
    pairs = load_scenario("suite/close_pairs")
    d = [math.hypot(p.x - q.x, p.y - q.y) for i, p in enumerate(pairs.tags)
         for q in pairs.tags[i + 1:]]
    assert sum(40.0 <= x <= 60.0 for x in d) >= 2
    assert pairs.antenna.mount_offset_deg == 90.0 and pairs.vehicle.yaw_rate_deg_s == 30.0
    poly = load_scenario("suite/polygon_area")
    assert poly.area.polygon and len(poly.area.polygon) >= 5
    assert poly.area.hectares < 0.9 * (poly.area.xmax - poly.area.xmin) * (
        poly.area.ymax - poly.area.ymin) / 1e4
    mount = load_scenario("suite/mount_offset_error")
    assert mount.estimator.mount_offset_deg != mount.antenna.mount_offset_deg
    assert 10.0 <= load_scenario("suite/attitude").vehicle.attitude.tilt_at_cruise_deg <= 20.0
    prop = load_scenario("suite/fading_shadowing").propagation
    assert prop.shadowing_sigma_db > 0 and prop.fading != "none"
    tm = load_scenario("suite/telemetry_errors").telemetry
    assert tm.latency_s > 0 and tm.yaw_bias_deg != 0 and tm.yaw_noise_deg > 0


def test_tracker_options_a_scenario_may_set_are_the_trackers():
    from gnuradio.gyrocopter.core.scenario import EstimatorSpec
    from gnuradio.gyrocopter.estimation.tracker import TrackerConfig
    assert set(TRACKER_MODELS) <= set(MODELS)
    assert set(EstimatorSpec.TRACKER_OPTIONS) <= set(TrackerConfig.option_names())


# --- validation -------------------------------------------------------------------

@pytest.mark.parametrize("sections, key", [
    ({"area": {"polygon": [[0, 0], [100, 0], [0, 100], [100, 100]]}}, "area.polygon"),
    ({"area": {"polygon": [[0, 0], [100, 0]]}}, "area.polygon"),
    ({"area": {"polygon": [[0, 0], [1000, 0], [1000, 1000], [0, 1000]], "xmax": 900}},
     "area.xmax"),
    ({"area": {"xmin": 0, "xmax": 1000, "ymin": 0}}, "area.ymax"),
    ({"area": {"polygon": [[0, 0], [1100, 0], [0, 1100]]}}, "tags[1].x"),
    ({"area": {"xmin": 0, "xmax": 1000, "ymin": 0, "ymax": 1000, "tag_margin_m": -1}},
     "area.tag_margin_m"),
    ({"tag_defaults": {"motion": {"model": "teleport"}}}, "tags[0].motion.model"),
    ({"tag_defaults": {"motion": {"model": "home_range", "home_x": 5.0}}},
     "tags[0].motion.home_x"),
    ({"vehicle": {"attitude": {"tilt_at_cruise_deg": 70}}}, "vehicle.attitude.tilt_at_cruise_deg"),
    ({"propagation": {"fading": "nakagami"}}, "propagation.fading"),
    ({"propagation": {"shadowing_corr_m": 0}}, "propagation.shadowing_corr_m"),
    ({"telemetry": {"latency_s": -0.1}}, "telemetry.latency_s"),
    ({"telemetry": {"yaw_noise": 3}}, "telemetry.yaw_noise"),
    ({"planner": {"name": "greedy"}}, "planner.name"),
    ({"planner": {"silent_timeout_s": 0}}, "planner.silent_timeout_s"),
    ({"planner": {"name": "continuous", "horizon_s": 10}}, "planner.horizon_s"),
    ({"estimator": {"model": "rssi"}}, "estimator.model"),
    ({"estimator": {"n_particles": 10}}, "estimator.n_particles"),
])
def test_bad_survey_condition_keys_are_refused_naming_the_key(sections, key):
    d = paper_dict()
    for section, value in sections.items():
        if section == "tag_defaults":
            d[section] = dict(d[section], **value)
        elif section in ("area",):
            d[section] = value
        else:
            d[section] = dict(d.get(section) or {}, **value)
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(d, source="s.yaml")
    message = str(err.value)
    assert f"key '{key}'" in message and "\n" not in message


def test_a_polygon_area_takes_its_bounding_box_and_round_trips():
    poly = [[0, 250], [450, 0], [1200, 120], [1100, 700], [600, 900], [80, 800]]
    d = paper_dict()
    d["area"] = {"polygon": poly}
    d["tags"] = [dict(d["tags"][2], x=600.0, y=400.0)]
    sc = scenario_from_dict(d)
    assert sc.area.as_tuple() == (0.0, 1200.0, 0.0, 900.0)
    again = scenario_from_dict(json.loads(json.dumps(sc.to_dict())))   # a saved scenario
    assert again.area.polygon == sc.area.polygon
    assert again.area.as_tuple() == sc.area.as_tuple()


def test_default_survey_sections_change_nothing():
    plain = scenario_from_dict(paper_dict())
    explicit = scenario_from_dict(with_keys(
        propagation={"shadowing_sigma_db": 0.0, "fading": "none"},
        telemetry={"latency_s": 0.0, "yaw_bias_deg": 0.0},
        planner={}, tag_defaults=dict(paper_dict()["tag_defaults"],
                                      motion={"model": "random_walk"})))
    track = scripted_track(plain, 120.0)
    a = PulseLevelSimulator(plain, rng=3).simulate(0.0, 120.0, track)
    b = PulseLevelSimulator(explicit, rng=3).simulate(0.0, 120.0, track)
    for k in ("rssi_db", "detected", "true_x", "yaw", "x"):
        np.testing.assert_array_equal(a[k], b[k])


# --- the simulator's survey conditions ------------------------------------------

def _tracks(motion, sigma=3.0, seconds=3000.0, **sections):
    d = paper_dict()
    d["tag_defaults"] = dict(d["tag_defaults"], sigma_q_m=sigma, motion=motion)
    d.update(sections)
    sim = PulseLevelSimulator(scenario_from_dict(d))
    sim.tracks.extend_to(seconds)
    return sim


def test_stop_and_go_rests_and_home_range_stays_home():
    sim = _tracks({"model": "stop_and_go", "move_s": 30.0, "stop_s": 60.0})
    steps = np.hypot(np.diff(sim.tracks.xs[2]), np.diff(sim.tracks.ys[2]))
    still = np.mean(steps == 0.0)
    assert 0.5 < still < 0.8                     # rests 2/3 of the time
    sim = _tracks({"model": "home_range", "home_tau_s": 100.0}, seconds=20000.0)
    x, y = sim.tracks.xs[2][500:], sim.tracks.ys[2][500:]
    spread = 3.0 * math.sqrt(100.0 / 2.0)        # sigma sqrt(tau / 2) = 21 m per axis
    assert abs(np.std(x) / spread - 1.0) < 0.25 and abs(np.std(y) / spread - 1.0) < 0.25
    assert abs(np.mean(x) - 520.0) < 15.0 and abs(np.mean(y) - 480.0) < 15.0   # tag2's start
    walk = _tracks({"model": "random_walk"}, seconds=20000.0)
    assert np.std(walk.tracks.xs[2][500:]) > 3 * spread       # an unbounded walk wanders


def test_tags_stay_in_a_polygon_or_its_margin():
    from gnuradio.gyrocopter.core.polygon import distance_to_polygon_edge, point_in_polygon
    poly = [[0, 0], [1000, 0], [1000, 400], [400, 400], [400, 1000], [0, 1000]]
    d = paper_dict()
    d["area"] = {"polygon": poly, "tag_margin_m": 20.0}
    d["tags"] = [dict(t, x=x, y=y) for t, (x, y) in
                 zip(d["tags"], [(200, 800), (900, 200), (380, 420), (200, 200), (700, 100)])]
    d["tag_defaults"] = dict(d["tag_defaults"], sigma_q_m=8.0)
    sim = PulseLevelSimulator(scenario_from_dict(d))
    sim.tracks.extend_to(4000.0)
    for x, y in zip(sim.tracks.xs, sim.tracks.ys):
        ok = point_in_polygon(x, y, poly) | (distance_to_polygon_edge(x, y, poly) <= 20.0 + 1e-9)
        assert ok.all()
    # the notch (x > 420, y > 420) is outside by more than the margin: never entered
    allx = np.concatenate(sim.tracks.xs)
    ally = np.concatenate(sim.tracks.ys)
    assert not np.any((allx > 421) & (ally > 421))


def test_attitude_tilts_the_pattern_only_in_flight():
    level = scenario_from_dict(paper_dict())
    tilted = scenario_from_dict(with_keys(vehicle=dict(
        paper_dict()["vehicle"], attitude={"tilt_at_cruise_deg": 15.0,
                                           "elevation_exponent": 0.0})))
    hover = {"time": 0.0, "x": 500.0, "y": 500.0, "z": 80.0, "yaw": 0.3, "yaw_rate": 0.7}
    a = PulseLevelSimulator(level, rng=1).simulate(0.0, 30.0, hover)
    b = PulseLevelSimulator(tilted, rng=1).simulate(0.0, 30.0, hover)
    np.testing.assert_allclose(a["gain_db"], b["gain_db"], atol=1e-9)   # no tilt at rest
    track = scripted_track(level, 200.0)
    a = PulseLevelSimulator(level, rng=1).simulate(0.0, 200.0, track)
    b = PulseLevelSimulator(tilted, rng=1).simulate(0.0, 200.0, track)
    diff = b["gain_db"] - a["gain_db"]
    assert np.sqrt(np.mean(diff ** 2)) > 0.5          # the tilt moves the pattern in cruise
    np.testing.assert_array_equal(a["yaw"], b["yaw"])  # the estimator's pose is unchanged


def test_tilt_follows_speed_squared():
    from gnuradio.gyrocopter.core.scenario import AttitudeSpec
    from gnuradio.gyrocopter.sim.conditions import tilt_rad
    att = AttitudeSpec(tilt_at_cruise_deg=15.0, max_tilt_deg=30.0)
    t = np.degrees(tilt_rad(att, 10.0, np.array([0.0, 10.0, 5.0, 30.0]), np.zeros(4)))
    assert t[0] == 0.0 and abs(t[1] - 15.0) < 1e-9
    assert abs(math.tan(math.radians(t[2])) - math.tan(math.radians(15.0)) / 4) < 1e-9
    assert t[3] == pytest.approx(30.0)


def test_shadowing_is_correlated_and_fading_has_unit_mean_power():
    from gnuradio.gyrocopter.core.scenario import PropagationSpec
    from gnuradio.gyrocopter.sim.conditions import fading_db, shadowing_db, shadowing_fields
    prop = PropagationSpec(shadowing_sigma_db=4.0, shadowing_corr_m=40.0)
    fields = shadowing_fields(prop, (0.0, 1000.0, 0.0, 1000.0), 2, 5)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 1000, 4000), rng.uniform(0, 1000, 4000)
    tag = np.zeros(4000, dtype=int)
    s0 = shadowing_db(fields, 4.0, tag, x, y)
    near = shadowing_db(fields, 4.0, tag, x + 5.0, y)
    far = shadowing_db(fields, 4.0, tag, x + 150.0, y)
    other = shadowing_db(fields, 4.0, tag + 1, x, y)
    assert abs(np.std(s0) - 4.0) < 0.6
    assert np.corrcoef(s0, near)[0, 1] > 0.9
    assert abs(np.corrcoef(s0, far)[0, 1]) < 0.2
    assert abs(np.corrcoef(s0, other)[0, 1]) < 0.2        # one field per tag
    for model, k in (("rician", 3.0), ("rayleigh", 0.0)):
        p = 10 ** (fading_db(rng, 200000, model, k) / 10)
        assert abs(p.mean() - 1.0) < 0.01
    ray = 10 ** (fading_db(rng, 200000, "rayleigh", 0.0) / 10)
    assert abs(np.std(ray) - 1.0) < 0.02                  # exponential power
    assert np.all(fading_db(rng, 10, "none", 0.0) == 0.0)


def test_the_estimator_sees_a_late_biased_pose_and_the_believed_mount_offset():
    d = with_keys(telemetry={"latency_s": 0.2, "yaw_bias_deg": 5.0, "yaw_noise_deg": 2.0})
    d["antenna"] = dict(d["antenna"], mount_offset_deg=90.0)
    d["estimator"] = dict(d["estimator"], mount_offset_deg=80.0)
    sc = scenario_from_dict(d)
    rate = 0.7                                        # rad/s
    pose = {"time": 0.0, "x": 500.0, "y": 500.0, "z": 80.0, "yaw": 0.0, "yaw_rate": rate,
            "vx": 3.0, "vy": 0.0}
    b = PulseLevelSimulator(sc, rng=2).simulate(0.0, 8.0, pose)
    err = np.degrees(np.angle(np.exp(1j * (b["yaw"] - b["true_yaw"]))))
    expected = 5.0 - 10.0 - math.degrees(0.2 * rate)     # bias, mount error, latency
    assert abs(np.mean(err) - expected) < 1.5
    assert 1.0 < np.std(err) < 3.5
    np.testing.assert_allclose(b["x"], b["true_x_rx"] - 3.0 * 0.2, atol=1e-9)
    # the radio sees the truth: the received power is the one without telemetry errors
    plain = dict(d, telemetry={}, estimator=dict(d["estimator"], mount_offset_deg=None))
    c = PulseLevelSimulator(scenario_from_dict(plain), rng=2).simulate(0.0, 8.0, pose)
    np.testing.assert_array_equal(b["true_rssi_db"], c["true_rssi_db"])


def test_pose_reporter_delays_and_biases_pose_messages():
    from gnuradio.gyrocopter.sim.conditions import PoseReporter
    sc = scenario_from_dict(with_keys(telemetry={"latency_s": 0.2, "yaw_bias_deg": 4.0}))
    rep = PoseReporter(sc, 0)
    out = [rep.report({"time": k * 0.04, "x": k * 1.0, "y": 0.0, "z": 80.0, "yaw": 0.0})
           for k in range(20)]
    assert out[-1]["time"] == pytest.approx(19 * 0.04)
    assert out[-1]["x"] == pytest.approx(14.0)              # 5 poses (0.2 s) back
    assert out[0]["x"] == 0.0                               # held at the first
    assert out[-1]["yaw"] == pytest.approx(math.radians(4.0))


# --- a mission applies the scenario's options ----------------------------------------

def test_scenario_tracker_and_planner_options_apply_and_callers_override():
    d = with_keys(planner={"name": "informative", "silent_timeout_s": 40.0,
                           "target_max_sd_m": 60.0, "horizon_s": 15.0})
    d["estimator"] = dict(d["estimator"], n_particles=3000, offset_drift_db=2.5)
    sc = scenario_from_dict(d)
    setup = MissionSetup.from_scenario(sc)
    assert setup.planner_mode == "informative"
    assert setup.planner["silent_timeout_s"] == 40.0 and setup.planner["horizon_s"] == 15.0
    assert setup.tracker.n_particles == 3000 and setup.tracker.offset_drift_db == 2.5
    # another planner than the section names gets its own defaults
    other = MissionSetup.from_scenario(sc, planner_mode="continuous")
    assert other.planner_mode == "continuous" and "silent_timeout_s" not in other.planner
    over = MissionSetup.from_scenario(sc, tracker_overrides={"n_particles": 500},
                                      planner_kwargs={"silent_timeout_s": 10.0})
    assert over.tracker.n_particles == 500 and over.planner["silent_timeout_s"] == 10.0
    # an unnamed section configures whichever planner runs
    d2 = with_keys(planner={"silent_timeout_s": 25.0})
    s2 = MissionSetup.from_scenario(scenario_from_dict(d2), planner_mode="continuous")
    assert s2.planner["silent_timeout_s"] == 25.0
    # an informative-only option without a planner name cannot reach Algorithm 1
    d4 = with_keys(planner={"horizon_s": 12.0})
    assert MissionSetup.from_scenario(scenario_from_dict(d4),
                                      planner_mode="informative").planner["horizon_s"] == 12.0
    with pytest.raises(ValueError, match="planner.horizon_s"):
        MissionSetup.from_scenario(scenario_from_dict(d4), planner_mode="continuous")
    # the formulation is the default method's only
    d3 = paper_dict()
    d3["estimator"] = dict(d3["estimator"], model="pseudo_bearing_rolling")
    sc3 = scenario_from_dict(d3)
    assert MissionSetup.from_scenario(sc3).tracker.model == "pseudo_bearing_rolling"
    assert MissionSetup.from_scenario(sc3, method="dual_antenna").tracker.model == "dual_antenna"


# --- the suite's metrics --------------------------------------------------------------

def _est(x, y, var, t, localized=True, **extra):
    return dict({"tag": 0, "x": x, "y": y, "cov": [var, 0.0, 0.0, var], "time": t,
                 "localized": localized, "n_updates": 10}, **extra)


def constructed_result():
    """Three tags, truth at the origin at localization; sigma_Q 2 m per sqrt(s)."""
    inside = _est(3.0, 4.0, 25.0, 100.0)             # d^2 = 25 / 25 = 1: inside
    outside = _est(30.0, 40.0, 25.0, 100.0)          # d^2 = 100: a confident miss
    stale = _est(0.0, 0.0, 25.0, 100.0)      # 200 s old at the end
    return {"mission_time_s": 300.0, "time_all_localized_s": 250.0, "wall_time_s": 1.0,
            "settings": {"tracker": {"sigma_q": 2.0}},
            "tags": [
                # localized, still at the end; the truth moved 30 m in 200 s: outside the
                # reported 5 m ellipse but inside it grown by 2^2 x 200 = 800 m^2
                {"localized": True, "error_m": 5.0, "nees": 1.0, "detection_rate": 0.5,
                 "estimate_at_localization": inside, "final_estimate": stale,
                 "true_final": [30.0, 0.0]},
                # a confident miss, refreshed at the end: outside both ellipses
                {"localized": True, "error_m": 50.0, "nees": 100.0, "detection_rate": 0.5,
                 "estimate_at_localization": outside,
                 "final_estimate": _est(30.0, 40.0, 25.0, 300.0), "true_final": [0.0, 0.0]},
                # localized once, suspect at the end: not complete
                {"localized": True, "error_m": 5.0, "nees": 1.0, "detection_rate": 0.5,
                 "estimate_at_localization": inside,
                 "final_estimate": _est(3.0, 4.0, 25.0, 300.0, status="suspect"),
                 "true_final": [0.0, 0.0]},
            ]}


def test_suite_metrics_on_a_constructed_case():
    s = mc.summarize_suite_mission(constructed_result())
    assert [t["status_end"] for t in s["tags"]] == ["localized", "localized", "suspect"]
    assert not s["complete"] and s["time_all_localized_s"] is None
    first, second, _ = s["tags"]
    assert first["covered_at_localization"] and not second["covered_at_localization"]
    # grown: 25 + 800 = 825 m^2; 30^2 / 825 = 1.09 < 5.99; ungrown 36 > 5.99
    assert first["covered_at_end"] and 30.0 ** 2 / 25.0 > CHI2_2DOF_95
    assert not second["covered_at_end"]
    agg = mc.aggregate_suite([{"result": s}])
    assert agg["completion_rate"] == 0.0 and agg["time_mean_s"] is None
    assert agg["suspect_rate"] == pytest.approx(1 / 3)
    assert agg["coverage95_at_localization"] == pytest.approx(2 / 3)   # all three localized
    assert agg["coverage95_at_end"] == pytest.approx(1 / 2)            # the two LOCALIZED
    assert agg["frac_nees_gt_13_8"] == pytest.approx(1 / 3) and 100.0 > CHI2_2DOF_999
    assert agg["error_mean_m"] == pytest.approx(20.0)
    assert agg["error_end_mean_m"] == pytest.approx(40.0)              # 30 and 50 m
    # the same tags all LOCALIZED: complete, its time counted
    ok = constructed_result()
    ok["tags"][2]["final_estimate"] = _est(3.0, 4.0, 25.0, 300.0)
    s2 = mc.summarize_suite_mission(ok)
    assert s2["complete"]
    agg2 = mc.aggregate_suite([{"result": s2}, {"result": s}])
    assert agg2["completion_rate"] == 0.5 and agg2["time_mean_s"] == 250.0


def test_tag_status_reads_both_suspect_forms():
    assert mc.tag_status(None) == "searching"
    assert mc.tag_status({"localized": True}) == "localized"
    assert mc.tag_status({"localized": False}) == "tracking"
    assert mc.tag_status({"localized": True, "suspect": True}) == "suspect"
    assert mc.tag_status({"localized": True, "status": "suspect"}) == "suspect"


def test_suite_plan_pairs_seeds_across_methods():
    cfg = mc.SuiteConfig(scenarios=("suite/ci_fast_small", "suite/ci_rough_small"), sets=3,
                         iq_sets=1)
    tasks, rows = mc.plan_suite_tasks(cfg)
    # methods that fly the same planner with the same options share their missions
    # ("default" is the informative planner, a scenario without a planner section)
    def distinct(methods):
        return len({mc.suite_planner("suite/ci_fast_small", m) for m in methods})
    assert distinct(("default", "informative")) == 1
    assert len(tasks) == 2 * (distinct(("default", "continuous")) * 3 + 1)
    three = mc.SuiteConfig(scenarios=("suite/ci_fast_small",), sets=2, iq_sets=0,
                           methods=("default", "continuous", "informative"))
    t3, r3 = mc.plan_suite_tasks(three)
    assert len(t3) == distinct(("default", "continuous", "informative")) * 2 == 4
    # None: the scenario's planner, else mission.setup.DEFAULT_PLANNER_MODE
    from gnuradio.gyrocopter.mission.setup import DEFAULT_PLANNER_MODE
    assert {t3[i]["planner_mode"] or DEFAULT_PLANNER_MODE
            for i in r3[("ci_fast_small", "informative")]} == {"informative"}
    for key in ("ci_fast_small", "ci_rough_small"):
        pairs = {m: [(tasks[i]["truth_seed"], tasks[i]["seed"]) for i in rows[(key, m)]]
                 for m in ("default", "continuous")}
        assert pairs["default"] == pairs["continuous"] and len(set(pairs["default"])) == 3
        iq = [tasks[i] for i in rows[(key, "default_iq")]]
        assert iq[0]["fidelity"] == "iq"
        assert (iq[0]["truth_seed"], iq[0]["seed"]) == pairs["default"][0]
    with pytest.raises(ValueError, match="unknown"):
        mc.SuiteConfig(methods=("greedy",)).validate()


def test_suite_on_dask_gives_the_numbers_of_a_serial_run():
    distributed = pytest.importorskip("distributed")
    cfg = mc.SuiteConfig(scenarios=("suite/ci_fast_small",), sets=2, iq_sets=0,
                         methods=("continuous",), panels=False)
    serial, rs = mc.run_suite(cfg, run_suite_task, workers=1)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None,
                                       memory_limit="1GiB", silence_logs=40)
    try:
        dask, rd = mc.run_suite(cfg, run_suite_task, scheduler=cluster.scheduler_address)
    finally:
        cluster.close()

    def numbers(results):
        return [[(t["error_m"], t["nees"], t["status_end"]) for t in r["result"]["tags"]]
                for r in results]
    assert numbers(rs) == numbers(rd)
    assert dask["executor"]["scheduler"].startswith("tcp://127.0.0.1")
    a = serial["suite"]["ci_fast_small"]["continuous"]
    b = dask["suite"]["ci_fast_small"]["continuous"]
    assert {k: a[k] for k in mc.SUITE_METRICS} == {k: b[k] for k in mc.SUITE_METRICS}


# --- the small CI scenarios at pulse level -------------------------------------------

@pytest.mark.parametrize("name", ["suite/ci_rough_small", "suite/ci_fast_small"])
def test_small_suite_scenarios_run_at_pulse_level(name):
    cfg = mc.SuiteConfig(scenarios=(name,), sets=2, iq_sets=0, methods=("continuous",))
    tasks, _ = mc.plan_suite_tasks(cfg)
    out = [run_suite_task(t) for t in tasks]
    sc = load_scenario(name)
    for r in out:
        s = r["result"]
        assert s["n_tags"] == len(sc.tags)
        assert 0.0 < s["mission_time_s"] <= sc.duration_s + 1e-6
        assert all(t["detection_rate"] > 0.05 for t in s["tags"])       # both tags heard
        assert any(t["localized_once"] for t in s["tags"])
        if s["complete"]:
            assert s["time_all_localized_s"] <= s["mission_time_s"] + 1e-6
    assert "panel" in out[0] and "panel" not in out[1]      # the first seed's map
    assert out[0]["panel"]["true_tracks"] and out[0]["panel"]["vehicle_path"]["x"]
    again = run_suite_task(tasks[0])["result"]               # fixed seeds: reproducible
    first = out[0]["result"]["tags"]
    assert [t["error_m"] for t in again["tags"]] == [t["error_m"] for t in first]


# Issue 21: no confident miss on the small suite scenarios. The paper's configuration
# (the tracker without its consistency, silence and tempering, the informative planner
# without its stall rule) on the same seeds is the reference that shows the test can
# fail: measured on seeds 0-7 of ci_rough_small (2 tags each) it reported 10 of 16
# tags LOCALIZED with NEES > 13.8 (mean error 77.5 m; at least one on seeds 0-5), the
# default 1 of 16 (seed 6; mean error 7.4 m); on ci_fast_small seeds 0-3 the paper's
# configuration completed 0.5 of the tags, the default all 8, no miss either way.
PAPER_CONFIG = {"noise_scale_window": 0, "consistency_window": 0, "silence_range_m": None,
                "min_ess_fraction": 0.0, "offset_rate_sd_db_s": 0.0, "boresight_sd_deg": 0.0}


def _small_suite_runs(name, seeds, paper=False, tracker_overrides=None):
    from gnuradio.gyrocopter.mission.pulse_engine import run_mission
    sc = mc.load_bench_scenario(name)
    out = []
    for seed in seeds:
        r = run_mission(sc, seed=seed, truth_seed=seed, max_time_s=float(sc.duration_s),
                        tracker_overrides=PAPER_CONFIG if paper else tracker_overrides,
                        planner_kwargs={"stall_s": None} if paper else None)
        out += r.to_dict()["tags"]
    return out


def _confident_misses(tags):
    return sum(1 for t in tags if t["localized"] and t["nees"] > CHI2_2DOF_999)


def test_no_confident_miss_in_small_rough_terrain():
    seeds = range(6)
    default = _small_suite_runs("suite/ci_rough_small", seeds)
    assert all(t["localized"] for t in default)
    # measured 0 of 12; one allowed (seed 6 of 0-7 has one: about 1 in 16 tags)
    assert _confident_misses(default) <= 1
    paper = _small_suite_runs("suite/ci_rough_small", seeds, paper=True)
    assert _confident_misses(paper) >= 5         # measured 8 of 12: the test can fail


def test_no_confident_miss_with_fast_tags_and_every_tag_found():
    tags = _small_suite_runs("suite/ci_fast_small", range(4))
    assert all(t["localized"] for t in tags)
    assert _confident_misses(tags) == 0


def test_no_confident_miss_with_a_mount_offset_the_tracker_is_not_told_of():
    """suite/mount_offset_error: the antenna 10 deg off what the tracker believes. The
    default's boresight state with the offset's rate (docs/tracker.md "Offset trend")
    localized all 20 tags of seeds 0-3 with none over NEES 13.8; the tracker without
    them reported 19 of 20 over it (mean error 75.7 m). The reference's margin (10 of
    15 against 14 expected) shows the test can fail."""
    seeds = range(3)
    default = _small_suite_runs("suite/mount_offset_error", seeds)
    assert all(t["localized"] for t in default)
    assert _confident_misses(default) == 0
    without = _small_suite_runs("suite/mount_offset_error", seeds, tracker_overrides={
        "offset_rate_sd_db_s": 0.0, "boresight_sd_deg": 0.0})
    assert _confident_misses(without) >= 10


# --- the command line -------------------------------------------------------------------

def test_bench_suite_cli_writes_its_report(tmp_path, capsys):
    out = tmp_path / "suite"
    argv = ["bench", "--suite", "--suite-scenarios", "ci_fast_small", "--suite-sets", "1",
            "--no-iq", "-o", str(out), "--workers", "1", "--json", "--quiet"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    stats = summary["suite"]["ci_fast_small"]
    assert set(stats) == {"default", "continuous"}
    for row in stats.values():
        assert all(k in row for k in mc.SUITE_METRICS)
        assert row["runs"] == 1
    for name in ("suite.md", "suite.json", "suite_table.csv", "suite_runs.jsonl",
                 "suite_ci_fast_small.png"):
        assert (out / name).stat().st_size > 0
    assert main(argv) == 2                                   # never overwrite silently
    assert "not empty" in capsys.readouterr().err
    bad = ["bench", "--suite", "--suite-scenarios", "no_such_place", "-o",
           str(tmp_path / "bad"), "--quiet"]
    assert main(bad) == 2
    err = capsys.readouterr().err
    assert "--suite-scenarios" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()
