"""The weak-tag scenario (issue 16): the paper's set-up in 3 km x 3 km with
tags 10 dB weaker, and the IQ-level mission running its detector in K-pulse
mode with the tags' period and jitter as tolerances (docs/detector.md)."""
import pytest

from gnuradio.gyrocopter.core.scenario import load_scenario


def test_weak_tags_are_10_db_weaker_in_a_3_km_area():
    weak, paper = load_scenario("weak_tags"), load_scenario("paper_sim")
    a = weak.area
    assert (a.xmax - a.xmin, a.ymax - a.ymin) == (3000.0, 3000.0)
    assert all(t.power_dbm == pytest.approx(paper.tags[0].power_dbm - 10.0) for t in weak.tags)
    assert all(a.xmin < t.x < a.xmax and a.ymin < t.y < a.ymax for t in weak.tags)
    # within the detector's default jitter tolerance (2 ms) and period
    assert all(t.period_jitter_s <= 0.002 and t.period_s == 1.0 for t in weak.tags)


def test_iq_mission_folds_with_the_tags_tolerances():
    pytest.importorskip("gnuradio.gyrocopter.mission.iq_engine")
    from gnuradio.gyrocopter.mission.iq_engine import build_mission
    sc = load_scenario("weak_tags")
    m1 = build_mission(sc, seed=0, max_time_s=5.0)
    m4 = build_mission(sc, seed=0, max_time_s=5.0, fold_pulses=4)
    assert m1.parts["detector"].fold_pulses() == 1
    det = m4.parts["detector"]
    assert det.fold_pulses() == 4
    assert det.fold_threshold_db() > det.threshold_db()
    r = m4.run()
    assert r.mission_time_s == pytest.approx(5.0, abs=0.1)


def test_iq_mission_folding_one_gyration_apart_admits_its_late_pulses():
    pytest.importorskip("gnuradio.gyrocopter.mission.iq_engine")
    from gnuradio.gyrocopter.analysis.detection_theory import gyration_fold_period_s
    from gnuradio.gyrocopter.estimation.gates import DEFAULT_MAX_LATE_S, max_late_for_fold_s
    from gnuradio.gyrocopter.mission.iq_engine import build_mission
    sc = load_scenario("weak_tags")
    period, slip = gyration_fold_period_s(sc.tags[0].period_s, sc.vehicle.yaw_rate_deg_s)
    assert (period, slip) == (pytest.approx(9.0), pytest.approx(0.0))
    m9 = build_mission(sc, seed=0, max_time_s=5.0, fold_pulses=4, fold_period_s=period)
    m1 = build_mission(sc, seed=0, max_time_s=5.0, fold_pulses=4)
    late = m9.parts["tracker"].tracker.options.max_late_s
    assert late == pytest.approx(max_late_for_fold_s(4, 9.0, fold_jitter_s=sc.tags[0].period_jitter_s))
    assert late > 27.0
    assert m1.parts["tracker"].tracker.options.max_late_s == DEFAULT_MAX_LATE_S


def test_gyrocopter_mission_folds_one_gyration_apart(tmp_path):
    pytest.importorskip("gnuradio.gyrocopter.mission.iq_engine")
    import json
    from gnuradio.gyrocopter.cli.main import main as gyrocopter
    out = tmp_path / "m"
    assert gyrocopter(["mission", "weak_tags", "--fold-pulses", "4", "--fold-period", "gyration",
                       "--max-time", "3", "--no-map", "--quiet", "-o", str(out)]) == 0
    with open(out / "mission.json") as f:
        d = json.load(f)
    # 1 s pulses at the scenario's 40 deg/s: one gyration is 9 periods
    assert d["detector_fold"] == {"fold_pulses": 4, "fold_period_s": pytest.approx(9.0)}
    out2 = tmp_path / "m2"
    assert gyrocopter(["mission", "weak_tags", "--fold-pulses", "4", "--fold-period", "gyration",
                       "--yaw-rate", "30", "--max-time", "3", "--no-map", "--quiet",
                       "-o", str(out2)]) == 0
    with open(out2 / "mission.json") as f:
        assert json.load(f)["detector_fold"]["fold_period_s"] == pytest.approx(12.0)
