"""Closed-loop mission at pulse level: scenario -> vehicle -> pulses -> tracker -> planner."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from gnuradio.gyrocopter.mission.pulse_engine import ClosedLoopMission, run_mission
from gnuradio.gyrocopter.mission.setup import METHODS
from gnuradio.gyrocopter.core.scenario import default_scenario

FAST = {"n_particles": 2000}


@pytest.fixture(scope="module")
def two_tag_scenario():
    sc = default_scenario()
    return sc.replace(tags=sc.tags[2:4], name="two_tags")     # tag2 (520, 480), tag3 (230, 240)


@pytest.fixture(scope="module")
def two_tag_result(two_tag_scenario):
    return run_mission(two_tag_scenario, seed=3, max_time_s=400.0, tracker_overrides=FAST)


def test_short_mission_localizes_both_tags(two_tag_result, two_tag_scenario):
    r = two_tag_result
    assert r.all_localized and r.tags_localized == 2
    for tag in r.tags:
        assert tag["error_m"] < 60.0
        assert 0.5 < tag["detection_rate"] <= 1.0
        assert tag["nees"] >= 0.0
    # the mission ends when the last tag is localized
    assert r.mission_time_s == pytest.approx(r.time_all_localized_s, abs=0.2)
    # the vehicle flew from launch toward the tags (not a fixed script)
    start = (two_tag_scenario.vehicle.x, two_tag_scenario.vehicle.y)
    assert (r.vehicle_path["x"][0], r.vehicle_path["y"][0]) == pytest.approx(start)
    end = np.array([r.vehicle_path["x"][-1], r.vehicle_path["y"][-1]])
    last_tag = max(r.tags, key=lambda t: t["time_to_localize_s"])
    assert np.hypot(*(end - np.array(last_tag["true_final"]))) < 300.0
    # (speed is examples/bench_mission.py's to measure, not a test's)
    assert r.realtime_factor > 0.0


def test_result_is_json_serialisable(two_tag_result):
    d = json.loads(json.dumps(two_tag_result.to_dict()))
    assert d["tags_localized"] == 2 and len(d["true_tracks"]) == 2
    assert set(d["vehicle_path"]) == {"time", "x", "y", "z", "yaw"}


def test_truth_seed_pairs_ground_truth_independently_of_noise(two_tag_scenario):
    a = ClosedLoopMission(two_tag_scenario, seed=1, truth_seed=7, tracker_overrides=FAST)
    b = ClosedLoopMission(two_tag_scenario, seed=2, truth_seed=7, tracker_overrides=FAST)
    c = ClosedLoopMission(two_tag_scenario, seed=1, truth_seed=8, tracker_overrides=FAST)
    t = 120.0
    assert np.allclose(a.simulator.tag_positions(t), b.simulator.tag_positions(t))
    assert not np.allclose(a.simulator.tag_positions(t), c.simulator.tag_positions(t))


def test_vehicle_gyrates_at_the_commanded_rate(two_tag_scenario):
    ms = ClosedLoopMission(two_tag_scenario, seed=0, yaw_rate_deg=60.0, max_time_s=20.0,
                           tracker_overrides=FAST)
    while not ms.done:
        ms.step()
    assert ms.vehicle.yaw_rate == pytest.approx(math.radians(60.0), rel=1e-3)
    assert ms.setpoint["yaw_rate"] == pytest.approx(math.radians(60.0))


def test_rotation_for_bearing_stops_to_turn(two_tag_scenario):
    ms = ClosedLoopMission(two_tag_scenario, method="bearing", seed=0, max_time_s=30.0,
                           tracker_overrides=FAST)
    speeds = []
    while not ms.done:
        ms.step()
        speeds.append((ms.t, math.hypot(ms.setpoint["vx"], ms.setpoint["vy"]),
                       ms.setpoint["yaw_rate"]))
    turning = [s for t, s, w in speeds if t <= 10.0]
    assert max(turning) == 0.0
    assert all(w == pytest.approx(2 * math.pi / 10.0) for t, s, w in speeds if t <= 10.0)
    # after the turn: one bearing per tag heard, then it flies without spinning
    assert any(ms.tracker.estimate(k) is not None for k in range(2))
    assert any(s > 1.0 and w == 0.0 for t, s, w in speeds if 10.5 < t <= 18.0)


def test_bad_method_is_named():
    with pytest.raises(ValueError, match="method"):
        run_mission(default_scenario(), method="magic", max_time_s=1.0)
    assert "rssi_wrong_model" in METHODS and "dual_antenna" in METHODS


def test_mission_cli_writes_results_and_refuses_to_overwrite(tmp_path, two_tag_scenario):
    scenario_file = tmp_path / "two.yaml"
    data = yaml.safe_load(open(default_scenario().source))
    data["tags"] = data["tags"][2:4]
    data["name"] = "two_tags"
    scenario_file.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "gnuradio.gyrocopter.cli.main", "mission", str(scenario_file),
           "--seed", "3", "--max-time", "400", "--particles", "2000", "-o", str(out), "--json",
           "--quiet", "--fidelity", "pulse"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["tags_localized"] == 2
    assert (out / "mission.json").stat().st_size > 0
    png = (out / "mission_map.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    for t in summary["tags"]:
        assert "tag%d" % (t["tag"] + 2) == t["name"]
        assert f"{t['error_end_m']:.1f}" in proc.stdout      # the table: the final estimate
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "--force" in again.stderr


def test_same_seeds_same_mission(two_tag_scenario):
    a = run_mission(two_tag_scenario, seed=4, max_time_s=60.0, tracker_overrides=FAST)
    b = run_mission(two_tag_scenario, seed=4, max_time_s=60.0, tracker_overrides=FAST)
    assert a.vehicle_path == b.vehicle_path
    assert [t["final_estimate"]["x"] for t in a.tags if t["final_estimate"]] == \
        [t["final_estimate"]["x"] for t in b.tags if t["final_estimate"]]


def test_orbit_option_reaches_the_planner(two_tag_scenario):
    ms = ClosedLoopMission(two_tag_scenario, seed=0, planner_kwargs={"orbit_radius_m": 60.0},
                           tracker_overrides=FAST)
    assert ms.planner.orbit_radius_m == 60.0


def test_ideal_rssi_baseline_knows_the_terrain(two_tag_scenario):
    """method "rssi" (the bench's rssi_ideal) uses the simulator's own model,
    terrain included: it localizes with errors like pseudo-bearing's, where
    the wrong model (P = 10, n = 2, no terrain) is hundreds of metres off."""
    errors = {m: [] for m in ("rssi", "pseudo_bearing", "rssi_wrong_model")}
    for seed in range(3):
        for method, errs in errors.items():
            r = run_mission(two_tag_scenario, method=method, seed=seed, max_time_s=400.0,
                            tracker_overrides=FAST)
            assert r.all_localized, (method, seed)
            errs += [t["error_m"] for t in r.tags]
            if method == "rssi":
                assert r.settings["tracker"]["rssi_mean_fn"].startswith("simulator")
                json.dumps(r.to_dict())
    ideal, pb = np.mean(errors["rssi"]), np.mean(errors["pseudo_bearing"])
    assert max(errors["rssi"]) < 80.0 and ideal < 40.0 and ideal < 1.5 * pb + 10.0, errors
    assert np.mean(errors["rssi_wrong_model"]) > 300.0


def test_same_seeds_same_ideal_rssi_mission(two_tag_scenario):
    a = run_mission(two_tag_scenario, method="rssi", seed=4, max_time_s=40.0, tracker_overrides=FAST)
    b = run_mission(two_tag_scenario, method="rssi", seed=4, max_time_s=40.0, tracker_overrides=FAST)
    assert a.vehicle_path == b.vehicle_path
    key = [(t["final_estimate"]["x"], t["final_estimate"]["y"], t["final_estimate"]["det_cov"])
           for t in a.tags]
    assert len(key) == 2 and key == [(t["final_estimate"]["x"], t["final_estimate"]["y"],
                                      t["final_estimate"]["det_cov"]) for t in b.tags]


def test_one_setup_for_both_fidelities(two_tag_scenario):
    """Seeds, truth, vehicle, tracker and planner come from one set-up at either fidelity."""
    from gnuradio.gyrocopter.mission.setup import MissionSetup
    from gnuradio.gyrocopter.sim.vehicle import vehicle_from_scenario
    kw = dict(seed=2, truth_seed=5, yaw_rate_deg=75.0, speed=18.0,
              tracker_overrides={"n_particles": 500})
    pulse = MissionSetup.from_scenario(two_tag_scenario, fidelity="pulse", **kw)
    iq = MissionSetup.from_scenario(two_tag_scenario, fidelity="iq", **kw)
    assert pulse.tracker == iq.tracker and pulse.tracker.n_particles == 500
    assert pulse.tracker.seed == 2 and pulse.planner == iq.planner
    assert pulse.planner["pose_timeout_s"] == 2.0
    a, b = pulse.build_vehicle(), iq.build_vehicle()
    assert (a.max_speed, a.max_yaw_rate) == (b.max_speed, b.max_yaw_rate)
    assert a.max_speed == 18.0 and a.max_yaw_rate == pytest.approx(math.radians(200.0))
    assert a.pose() == vehicle_from_scenario(two_tag_scenario).pose()
    t = 77.0
    assert np.array_equal(pulse.simulator.tag_positions(t), iq.simulator.tag_positions(t))
    with pytest.raises(ValueError, match="IQ level"):
        MissionSetup.from_scenario(two_tag_scenario, method="bearing", fidelity="iq")
    with pytest.raises(ValueError, match="bogus"):
        MissionSetup.from_scenario(two_tag_scenario, tracker_overrides={"bogus": 1})
    # the rotation-for-bearing turn (360 deg in 10 s) is within the vehicle's limits
    import dataclasses
    slow = two_tag_scenario.replace(vehicle=dataclasses.replace(
        two_tag_scenario.vehicle, max_yaw_rate_deg_s=20.0, yaw_rate_deg_s=10.0))
    bearing = MissionSetup.from_scenario(slow, method="bearing")
    assert bearing.build_vehicle().max_yaw_rate == pytest.approx(math.radians(36.0))
    assert MissionSetup.from_scenario(slow).build_vehicle().max_yaw_rate == \
        pytest.approx(math.radians(20.0))
    assert MissionSetup.from_scenario(slow, yaw_rate_deg=-60.0).build_vehicle().max_yaw_rate \
        == pytest.approx(math.radians(60.0))          # the commanded gyration rate


def test_pulse_counts_are_over_the_pulses_sent(two_tag_result, two_tag_scenario):
    """detection_rate = n_pulses / pulses sent up to counted_until_s (the end at pulse level)."""
    r = two_tag_result
    assert r.counted_until_s == r.mission_time_s
    for tag in r.tags:
        assert tag["n_pulses"] > 0
        sent = tag["n_pulses"] / tag["detection_rate"]
        period = two_tag_scenario.tags[tag["tag"]].period_s
        assert abs(sent - r.mission_time_s / period) < 0.05 * r.mission_time_s / period + 2
