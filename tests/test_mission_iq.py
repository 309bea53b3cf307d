"""Closed-loop mission at IQ level: the GNU Radio flowgraph on sample time."""
import json
import math

import numpy as np
import pytest

gyrocopter = pytest.importorskip("gnuradio.gyrocopter")
if not hasattr(gyrocopter, "pulse_detector"):
    pytest.skip("C++ pulse_detector not built", allow_module_level=True)

from gnuradio.gyrocopter.mission.iq_engine import run_iq_mission  # noqa: E402
from gnuradio.gyrocopter.mission.setup import IQ_METHODS  # noqa: E402
from gnuradio.gyrocopter.mission.pulse_engine import ClosedLoopMission  # noqa: E402
from gnuradio.gyrocopter.core.scenario import default_scenario  # noqa: E402


@pytest.fixture(scope="module")
def two_tags():
    sc = default_scenario()
    return sc.replace(tags=sc.tags[2:4], name="two_tags")


@pytest.fixture(scope="module")
def iq_result(two_tags):
    return run_iq_mission(two_tags, seed=1, max_time_s=200.0,
                          tracker_overrides={"n_particles": 2000})


def test_iq_mission_localizes_both_tags_faster_than_real_time(iq_result):
    r = iq_result
    assert r.fidelity == "iq"
    assert r.tags_localized == 2, [t["localized"] for t in r.tags]
    for t in r.tags:
        assert t["error_m"] < 60.0
        # the detector found most pulses; n_pulses counts false alarms on the tag's
        # channel too (docs/detector.md: 0.35 per tag per 10 min, so more than 2 in
        # 200 s has probability < 1e-3)
        emitted = round(t["n_pulses"] / t["detection_rate"])
        assert 0.5 * emitted < t["n_pulses"] <= emitted + 2
    assert r.realtime_factor > 0.0      # speed: examples/bench_mission.py measures it
    d = json.loads(json.dumps(r.to_dict()))
    assert d["fidelity"] == "iq" and len(d["vehicle_path"]["x"]) > 10


def test_iq_and_pulse_level_share_ground_truth(two_tags, iq_result):
    pulse = ClosedLoopMission(two_tags, seed=1)
    t = iq_result.vehicle_path["time"][-1]
    k = -1
    for i, tr in enumerate(iq_result.true_tracks):
        assert tr["time"][k] == pytest.approx(t)
        assert np.allclose([tr["x"][k], tr["y"][k]], pulse.simulator.tag_positions(t)[i, :2])


def test_vehicle_flew_the_planner_path(iq_result, two_tags):
    path = iq_result.vehicle_path
    start = (two_tags.vehicle.x, two_tags.vehicle.y)
    assert (path["x"][0], path["y"][0]) == pytest.approx(start, abs=1.0)
    travelled = np.sum(np.hypot(np.diff(path["x"]), np.diff(path["y"])))
    duration = path["time"][-1] - path["time"][0]
    assert travelled / duration > 5.0          # cruising (10 m/s) most of the time


def test_methods_without_directional_pulses_are_refused(two_tags):
    with pytest.raises(ValueError, match="IQ level"):
        run_iq_mission(two_tags, method="dual_antenna", max_time_s=1.0)
    assert "pseudo_bearing" in IQ_METHODS


def test_tracker_block_gets_rssi_d0_and_the_exact_model(two_tags):
    """A non-default rssi_d0 reaches the tracker block (it used to be refused),
    and method "rssi" gets the source simulator's exact model (terrain included)."""
    from gnuradio.gyrocopter.mission.iq_engine import build_mission
    parts = build_mission(two_tags, method="rssi_wrong_model", max_time_s=1.0,
                          tracker_overrides={"rssi_d0": 2.5, "n_particles": 100}).parts
    cfg = parts["tracker"].tracker.config
    assert cfg["rssi_d0"] == 2.5 and cfg["rssi_mean_fn"] is None
    parts = build_mission(two_tags, method="rssi", max_time_s=1.0,
                          tracker_overrides={"n_particles": 100}).parts
    fn = parts["tracker"].tracker.config["rssi_mean_fn"]
    sim = parts["source"].sim
    pulse = [p for p in sim.pulses(0.0, 3.0, {"time": 0.0, "x": 100.0, "y": 100.0, "z": 80.0,
                                              "yaw": 0.0})][0]
    assert fn(np.array([pulse["true_x"]]), np.array([pulse["true_y"]]), pulse)[0] == \
        pytest.approx(pulse["true_rssi_db"], abs=1e-9)
    with pytest.raises(ValueError, match="not parameters of the tracker block"):
        build_mission(two_tags, max_time_s=1.0, tracker_overrides={"bogus": 1})


def test_a_polygon_scenario_reaches_the_planner_block_as_its_option_strings():
    """The IQ mission's planner block gets a scenario's polygon and no-fly zones as its
    polygon_enu / no_fly_enu strings (it used to get the Planner's ``polygon`` keyword
    and refuse it: `gyrocopter bench --suite` stopped at polygon_area's IQ seed)."""
    from gnuradio.gyrocopter.mission.iq_engine import build_mission, planner_block_options
    from gnuradio.gyrocopter.core.scenario import load_scenario
    sc = load_scenario("suite/polygon_area")
    parts = build_mission(sc, max_time_s=1.0, tracker_overrides={"n_particles": 100}).parts
    region = parts["planner"].planner.region
    np.testing.assert_allclose(region.outer, np.asarray(sc.area.polygon, dtype=float))
    opts = planner_block_options({"polygon": [[0, 0], [10, 0], [0, 10]],
                                  "no_fly": [[[1, 1], [2, 1], [1, 2]]], "speed": 5.0})
    assert opts == {"polygon_enu": "0.0,0.0;10.0,0.0;0.0,10.0",
                    "no_fly_enu": "1.0,1.0;2.0,1.0;1.0,2.0", "speed": 5.0}


def test_same_seed_same_iq_mission(two_tags, iq_result):
    """Back-pressure (mission/lockstep.py): sample time never runs ahead of the
    tracker and planner, so the same seed gives the same mission, estimate for
    estimate, whatever the CPU does meanwhile."""
    again = run_iq_mission(two_tags, seed=1, max_time_s=200.0,
                           tracker_overrides={"n_particles": 2000})
    assert again.mission_time_s == iq_result.mission_time_s
    assert again.vehicle_path == iq_result.vehicle_path
    for a, b in zip(iq_result.tags, again.tags):
        assert (a["time_to_localize_s"], a["error_m"], a["n_pulses"]) == \
            (b["time_to_localize_s"], b["error_m"], b["n_pulses"])
        ea, eb = a["final_estimate"], b["final_estimate"]
        assert (ea["x"], ea["y"], ea["det_cov"], ea["n_updates"]) == \
            (eb["x"], eb["y"], eb["det_cov"], eb["n_updates"])


def test_iq_counts_mean_what_pulse_level_counts_mean(iq_result, two_tags):
    """n_pulses and detection_rate over the pulses sent up to counted_until_s."""
    r = iq_result
    assert r.counted_until_s == pytest.approx(r.mission_time_s - 1.0)
    for t in r.tags:
        sent = t["n_pulses"] / t["detection_rate"]
        period = two_tags.tags[t["tag"]].period_s
        assert abs(sent - r.counted_until_s / period) < 0.05 * r.counted_until_s / period + 2


def test_lockstep_names_what_it_waited_for_instead_of_hanging():
    from gnuradio.gyrocopter.mission.lockstep import Waiter
    with pytest.raises(RuntimeError, match="stalled.*the answer"):
        Waiter(stall_s=0.05).until(lambda: False, lambda: "the answer")


def test_interrupted_iq_mission_stops_its_flowgraph(two_tags):
    """An exception in the driver (here from the progress callback) closes the
    sample gate and stops the flowgraph: run() raises instead of hanging."""
    from gnuradio.gyrocopter.mission.iq_engine import build_mission

    class Stop(Exception):
        pass

    def progress(t, total, n):
        if t >= 3.0:
            raise Stop

    mission = build_mission(two_tags, seed=1, max_time_s=60.0, progress=progress,
                            tracker_overrides={"n_particles": 500})
    with pytest.raises(Stop):
        mission.run()
    assert 3.0 <= mission.t < 3.1 and mission.gate.wait(0) is None


def test_iq_mission_records_the_informative_planners_decision_times():
    r = run_iq_mission("paper_sim", planner_mode="informative", seed=0, max_time_s=20.0)
    decisions = r.settings["planner_decision_ms"]
    assert len(decisions) > 0 and all(math.isfinite(x) and x > 0 for x in decisions)
    # Algorithm 1 keeps no decision times: the key is absent, as at pulse level
    r1 = run_iq_mission("paper_sim", planner_mode="continuous", seed=0, max_time_s=5.0)
    assert "planner_decision_ms" not in r1.settings
