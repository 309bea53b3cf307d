"""examples/bench_mission.py end to end on a tiny configuration: the IQ-level
seeds and the pulse level on the same seeds (docs/planner.md "Numbers")."""
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "examples", "bench_mission.py")


@pytest.mark.parametrize("planner", ["continuous", "informative"])
def test_bench_mission_reports_every_iq_seed_beside_the_pulse_level(planner):
    proc = subprocess.run([sys.executable, SCRIPT, "--iq-seeds", "2", "--max-time", "12",
                           "--mc", "1", "--planner", planner, "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["iq_seeds"] == [0, 1]
    assert len(out["iq_tags_localized"]) == len(out["pulse_tags_localized_same_seeds"]) == 2
    # 12 s is too short to localize all five tags: every run counts at the cap
    assert out["iq_mean_time_s"] == pytest.approx(12.0, abs=0.2)
    assert out["pulse_mean_time_s_same_seeds"] == pytest.approx(12.0, abs=0.2)
    assert out["realtime_factor_iq"] > 0 and out["mc_runs"] == 1
    for key in ("iq_mean_error_m", "pulse_mean_error_m_same_seeds"):
        assert key in out and (out[key] is None or out[key] >= 0.0)


def test_bench_mission_weak_tags_folds_one_gyration_apart_and_prints_the_tour_bound():
    import math
    proc = subprocess.run([sys.executable, SCRIPT, "--weak-tags", "1", "--max-time", "40", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    # 40 deg/s and 1 s pulses: one gyration is 9 pulse periods
    assert out["weak_tag_fold_period_s_k4"] == pytest.approx(9.0)
    assert out["weak_tag_fold_slip_deg_k4"] == pytest.approx(0.0)
    runs = {r["K"]: r for r in out["weak_tag_runs"]}
    assert set(runs) == {1, 4}
    for run in runs.values():
        # a pulse is heard when it came or later (a fold's up to 27 s later)
        assert run["first_detection_s"] >= run["first_pulse_s"] - 1e-6
        assert run["mission_time_s"] == pytest.approx(40.0)         # the cap: nothing localized
    # nothing localized: the bound is the shortest tour through the tags themselves
    # (start (250, 250), the 4 tags of weak_tags.yaml, 10 m/s)
    tags = [(900.0, 2300.0), (2400.0, 2500.0), (1700.0, 1200.0), (2600.0, 500.0)]
    import itertools
    best = min(sum(math.dist(a, b) for a, b in zip([(250.0, 250.0)] + [tags[i] for i in o[:-1]],
                                                     [tags[i] for i in o]))
               for o in itertools.permutations(range(4)))
    assert out["weak_tag_tour_bound_radius_m"] == 0.0
    assert out["weak_tag_tour_bound_s"] == pytest.approx(best / 10.0, rel=1e-3)
    assert out["weak_tag_mission_time_ratio_k4_k1"] == pytest.approx(1.0)
    # 40 s is shorter than the tour: no time above the bound to compare
    assert out["weak_tag_time_above_bound_ratio_k4_k1"] is None
    assert out["targets"]["met"] is False


def bench_module():
    """examples/bench_mission.py imported as a module (its functions, not its CLI)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("bench_mission", SCRIPT)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_weak_tag_lanes_come_from_the_folds_reach():
    # folded one gyration apart, K = 4's lanes are twice the fold's own reach
    # through the median gain, 10^(dB saved / 30) x K = 1's on the weak_tags
    # link budget (n = 3); folded one period apart, the windowed range
    bench = bench_module()
    from gnuradio.gyrocopter import pulse_detector
    from gnuradio.gyrocopter.analysis import detection_theory as theory
    from gnuradio.gyrocopter.core.scenario import load_scenario
    from gnuradio.gyrocopter.mission.setup import detector_fold_kwargs
    sc = load_scenario("weak_tags")
    k1 = bench.weak_tag_spacing(sc, 1)
    windowed = bench.weak_tag_spacing(sc, 4)
    reach = bench.weak_tag_spacing(sc, 4, fold_period="gyration")
    rx = sc.receiver
    det1 = pulse_detector(rx.samp_rate, rx.center_freq, list(sc.tag_freqs))
    det4 = pulse_detector(rx.samp_rate, rx.center_freq, list(sc.tag_freqs),
                          **detector_fold_kwargs(sc, 4))
    saved = (theory.en0_db_for_pd(0.9, 10 ** (det1.threshold_db() / 10))
             - theory.k_pulse_en0_db_for_pd(0.9, 10 ** (det4.fold_threshold_db() / 10), 4))
    n = sc.tags[0].pathloss_n
    assert reach / k1 == pytest.approx(10 ** (saved / (10 * n)), rel=1e-6)
    assert 1.35 < reach / k1 < 1.5
    assert 1.2 < windowed / k1 < 1.3


def test_weak_scale_stretches_the_area_and_the_tags_not_the_start():
    bench = bench_module()
    from gnuradio.gyrocopter.core.scenario import load_scenario
    base = load_scenario("weak_tags")
    big = bench.scaled_area(base, 2.0)
    assert big.area.as_tuple() == tuple(2.0 * v for v in base.area.as_tuple())
    assert [(t.x, t.y) for t in big.tags] == [(2.0 * t.x, 2.0 * t.y) for t in base.tags]
    assert (big.vehicle.x, big.vehicle.y) == (base.vehicle.x, base.vehicle.y)
    assert [(t.x, t.y) for t in base.tags][0] == (900.0, 2300.0)    # the original untouched
    assert bench.scaled_area(base, 1.0) is base
    for bad in (0.5, float("nan")):
        with pytest.raises(ValueError, match="--weak-scale"):
            bench.scaled_area(base, bad)


def test_bench_mission_survey_reports_the_issue_keys_from_its_runs():
    # survey_ring with 240 s batteries keeps this quick (the default, survey_petals with
    # 480 s batteries and the sortie choice, takes 7 minutes over its 3 seeds on a loaded machine)
    proc = subprocess.run([sys.executable, SCRIPT, "--survey", "--survey-seeds", "1", "--json",
                           "--survey-scenario", "survey_ring", "--flight-time", "240",
                           "--no-sortie-choice"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    (run,) = out["survey_runs"]
    assert out["survey_completion_rate"] == float(run["complete"])
    assert out["survey_flights_mean"] == run["flights"] >= 2       # 240 s batteries: 2 sorties
    assert out["survey_flight_time_s"] == pytest.approx(run["airborne_s"])
    assert out["survey_min_reserve_s"] == pytest.approx(run["min_reserve_s"])
    assert out["survey_min_reserve_s"] >= out["survey_reserve_s"]
    assert out["survey_airborne_ratio"] == pytest.approx(run["airborne_s"] / run["single_s"])
    assert out["survey_error_mean_m"] == pytest.approx(run["error_m"])
    # tags localized per flight (issue 22): they add up to the tags localized
    assert sum(run["localized_per_flight"]) == sum(f is not None for f in run["tag_flight"])
    assert out["survey_localized_per_flight"] == [float(v) for v in run["localized_per_flight"]]
    assert out["survey_later_flights_localizing_mean"] == \
        sum(1 for v in run["localized_per_flight"][1:] if v > 0)
    assert out["survey_sortie_choice"] is False
