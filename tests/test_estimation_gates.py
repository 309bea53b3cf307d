"""Bad data never stops the tracker (estimation/gates.py, docs/tracker.md "Bad input"):
one absurd pulse (another clock, 1e12 s, 1e308 s, RSSI +-1e308 dB) followed by 49 valid
pulses leaves the estimate where the 49 valid pulses alone put it; a stream that switches
time base re-anchors the clock; late (folded) pulses are admitted; no update ever
publishes a non-finite estimate; with n_tags unset at most max_tags filters exist."""
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.core.messages import MessageError, validate_estimate
from gnuradio.gyrocopter.estimation import MultiTagTracker, RssiWindower
from gnuradio.gyrocopter.estimation.gates import (DEFAULT_MAX_LATE_S, DEFAULT_MAX_TAGS,
                                                  ImplausibleMessage, TrackerClock,
                                                  max_late_for_fold_s)
from gnuradio.gyrocopter.testing.pulses import (PulseSynth, flyby_pulses, gyrating_line_poses,
                                                make_pulse)

TAG_XY = np.array([500.0, 520.0])
AREA = (0.0, 1000.0, 0.0, 1000.0)
RSSI_KW = {"rssi_power_dbm": 20.0, "rssi_pathloss_n": 3.0}


def valid_pulses(n=50, seed=0):
    """A gyrating pass at 10 m/s, 120 m south of the tag at closest approach, 1 pulse/s."""
    rng = np.random.default_rng(seed)
    times = np.arange(n, dtype=float)
    poses = gyrating_line_poses(times, (0.0, 400.0), (10.0, 0.0), yaw0=rng.uniform(-np.pi, np.pi))
    synth = PulseSynth(power_db=20.0, pathloss_n=3.0, sigma_db=2.0, rng=rng)
    return flyby_pulses(np.tile(TAG_XY, (n, 1)), poses, times, synth)


def feed(tracker, pulses):
    """Feed every pulse; return (estimates published, messages rejected)."""
    published, rejected = [], 0
    for p in pulses:
        try:
            est = tracker.process_pulse(p)
        except MessageError:
            rejected += 1
            continue
        if est is not None:
            validate_estimate(est)  # finite, schema-valid
            published.append(est)
    return published, rejected


def error(est):
    return math.hypot(est["x"] - TAG_XY[0], est["y"] - TAG_XY[1])


POISONS = [("pseudo_bearing", "time", 1e5), ("pseudo_bearing", "time", 1e12),
           ("pseudo_bearing", "time", 1e308), ("pseudo_bearing", "rssi_db", 1e308),
           ("pseudo_bearing", "rssi_db", -1e308), ("rssi", "rssi_db", 1e308),
           ("rssi", "time", 1e5), ("pseudo_bearing", "x", 1e308), ("pseudo_bearing", "yaw", 1e9)]


@pytest.mark.parametrize("model, key, value", POISONS)
def test_a_poison_pulse_first_then_49_valid_ones_are_all_used(model, key, value):
    pulses = valid_pulses()
    # 49 pulses of one pass localize the tag only without the nuisance states of the
    # defaults (offset rate, boresight: docs/tracker.md "Offset trend"), which one pass
    # cannot pin down; the gates are the same with or without them
    kw = RSSI_KW if model == "rssi" else {"offset_rate_sd_db_s": 0.0, "boresight_sd_deg": 0.0}
    clean = MultiTagTracker(model=model, n_particles=2000, area=AREA, seed=0, **kw)
    clean_out, _ = feed(clean, pulses[1:])
    poisoned = MultiTagTracker(model=model, n_particles=2000, area=AREA, seed=0, **kw)
    out, _ = feed(poisoned, [dict(pulses[0], **{key: value})] + pulses[1:])
    want, got = clean.estimate(0), poisoned.estimate(0)
    # every valid pulse was used: as many updates as without the poison (the time-1e5 rssi
    # case uses the poison's own valid RSSI as well: one more)
    assert got["n_updates"] >= want["n_updates"] >= 45
    assert got["localized"] == want["localized"] is True
    assert abs(error(got) - error(want)) < 5.0 and error(got) < 40.0
    assert got["time"] == pulses[-1]["time"]
    if not (key == "time" and value == 1e5):
        # rejected at the gates before touching any state: exactly the clean run
        assert got["x"] == want["x"] and got["y"] == want["y"]
        assert sum(poisoned.rejections.values()) == 1


@pytest.mark.parametrize("model, key, value", POISONS)
def test_a_poison_pulse_mid_stream_changes_nothing(model, key, value):
    pulses = valid_pulses(80)
    kw = RSSI_KW if model == "rssi" else {}
    clean = MultiTagTracker(model=model, n_particles=2000, area=AREA, seed=1, **kw)
    feed(clean, pulses)
    poisoned = MultiTagTracker(model=model, n_particles=2000, area=AREA, seed=1, **kw)
    poison = dict(pulses[30], **{key: value})
    out, rejected = feed(poisoned, pulses[:30] + [poison] + pulses[30:])
    assert rejected == 1 and sum(poisoned.rejections.values()) == 1
    want, got = clean.estimate(0), poisoned.estimate(0)
    assert (got["x"], got["y"], got["n_updates"]) == (want["x"], want["y"], want["n_updates"])
    # the 1e12 pulse used to move the estimate 20 km and keep it "localized"
    assert all(AREA[0] - 100 < e["x"] < AREA[1] + 100 and AREA[2] - 100 < e["y"] < AREA[3] + 100
               for e in out)


def test_rejections_are_counted_per_reason_and_name_the_problem():
    pulses = valid_pulses(10)
    tr = MultiTagTracker(n_particles=500, area=AREA, seed=0)
    feed(tr, pulses[:5])
    cases = [({"time": 1e308}, "time_absurd"), ({"time": 1e5}, "time_ahead"),
             ({"time": 4.0 - DEFAULT_MAX_LATE_S - 1.0}, "time_late"),
             ({"rssi_db": 1e308}, "rssi_range"), ({"x": -1e7}, "position_range"),
             ({"z": 1e6}, "position_range"), ({"yaw": float("nan")}, "malformed")]
    for change, reason in cases:
        with pytest.raises(MessageError) as info:
            tr.process_pulse(dict(pulses[5], **change))
        assert getattr(info.value, "reason", "malformed") == reason
    assert tr.rejections == {"time_absurd": 1, "time_ahead": 1, "time_late": 1,
                             "rssi_range": 1, "position_range": 2, "malformed": 1}
    with pytest.raises(ImplausibleMessage, match="rssi_db"):
        tr.process_pulse(dict(pulses[5], rssi_db=500.0))
    feed(tr, pulses[5:])
    assert tr.estimate(0)["n_updates"] == 9  # 10 valid pulses, the first only sets the offset


def test_late_pulses_of_a_folded_detection_are_admitted():
    # a K = 8 fold emits pulses up to 8 s late, each tag's in time order
    pulses = valid_pulses(40)
    tr = MultiTagTracker(n_particles=500, area=AREA, seed=0)
    feed(tr, pulses[:30])
    other = dict(pulses[22], tag=1)  # another tag's pulse, 8 s late
    assert tr.process_pulse(other) is None      # accepted (first pulse of tag 1: sets its offset)
    est = tr.process_pulse(dict(pulses[23], tag=1))
    assert est is not None and est["tag"] == 1
    assert sum(tr.rejections.values()) == 0


def test_a_stream_that_switches_time_base_reanchors_the_clock():
    pulses = valid_pulses(60)
    shifted = [dict(p, time=p["time"] + 1e5) for p in pulses[30:]]
    tr = MultiTagTracker(n_particles=1000, area=AREA, seed=0)
    out, rejected = feed(tr, pulses[:30] + shifted)
    # the first corroboration - 1 shifted pulses are rejected, then used once the clock moves
    assert rejected == TrackerClock().corroboration - 1
    assert tr.clock.n_reanchored == 1 and tr.n_recovered == TrackerClock().corroboration
    est = tr.estimate(0)
    assert est["time"] == shifted[-1]["time"]
    assert est["n_updates"] >= 56  # 60 pulses, two segment starts (offset unknown again)
    assert error(est) < 40.0


def test_no_update_publishes_a_non_finite_estimate():
    # sigma_q = 1e200 m per sqrt(s): the first prediction makes the covariance infinite
    pulses = valid_pulses(5)
    tr = MultiTagTracker(n_particles=500, area=AREA, seed=0, sigma_q=1e200)
    assert tr.process_pulse(pulses[0]) is None
    before = tr.estimate(0)
    for p in pulses[1:]:
        with pytest.raises(ImplausibleMessage, match="non-finite"):
            tr.process_pulse(p)
    after = tr.estimate(0)
    validate_estimate(after)
    assert tr.rejections["non_finite_update"] == 4
    assert (after["x"], after["y"], after["n_updates"]) == (before["x"], before["y"], 0)
    np.testing.assert_array_equal(after["cov"], before["cov"])


def test_windows_and_bearings_are_gated_too():
    pulses = valid_pulses(8)
    rolling = MultiTagTracker(model="pseudo_bearing_rolling", n_particles=500, area=AREA, seed=0)
    windower = RssiWindower(m=4)
    windows = [w for p in pulses for w in windower.push(p)]
    assert rolling.process_window(windows[0]) is not None
    bad = dict(windows[1], rssi_db=np.array([1e308, 0.0, 0.0, 0.0]))
    with pytest.raises(ImplausibleMessage, match="rssi_db"):
        rolling.process_window(bad)
    with pytest.raises(ImplausibleMessage, match="time_s"):
        rolling.process_window(dict(windows[1], time_s=np.array([-1e9, 0.0, 0.0, 4.0])))
    assert rolling.process_window(windows[1]) is not None
    bearing = MultiTagTracker(model="bearing", n_particles=500, area=AREA, seed=0)
    meas = {"tag": 0, "time": 1.0, "x": 100.0, "y": 100.0, "bearing_rad": 0.5, "sigma_rad": 0.1}
    with pytest.raises(ImplausibleMessage, match="'x'"):
        bearing.process_bearing(dict(meas, x=1e300))
    assert bearing.process_bearing(meas) is not None


def test_the_windower_drops_an_absurd_pulse_without_losing_its_window():
    pulses = valid_pulses(6)
    w = RssiWindower(m=3)
    out = []
    for k, p in enumerate(pulses):
        if k == 2:
            with pytest.raises(ImplausibleMessage):
                w.push(dict(p, rssi_db=-1e308))
            with pytest.raises(ImplausibleMessage):
                w.push(dict(p, time=1e308))
        out += w.push(p)
    assert [tuple(x["time_s"]) for x in out] == [(0, 1, 2), (1, 2, 3), (2, 3, 4), (3, 4, 5)]
    assert w.rejections == {"rssi_range": 1, "time_absurd": 1}


def test_unset_n_tags_caps_the_number_of_filters():
    p = valid_pulses(1)[0]
    tr = MultiTagTracker(n_particles=100, area=AREA, seed=0)
    assert tr.max_tags == DEFAULT_MAX_TAGS == 64
    rejected = 0
    for tag in [2 ** 62] + list(range(299)):  # 300 bogus tags, one of them 2^62
        try:
            tr.process_pulse(dict(p, tag=tag))
        except ImplausibleMessage as exc:
            assert exc.reason == "tag_cap" and "max_tags" in str(exc)
            rejected += 1
    assert len(tr.tags) == 64 and 2 ** 62 in tr.tags and rejected == 236
    assert tr.rejections["tag_cap"] == 236
    tr.process_pulse(dict(p, tag=5, time=1.0))  # a known tag still works
    tr.forget(2 ** 62)
    tr.process_pulse(dict(p, tag=1000))         # room again after a forget
    assert 1000 in tr.tags
    # with n_tags set, the cap does not apply: [0, n_tags) is the rule
    many = MultiTagTracker(n_particles=100, area=AREA, seed=0, n_tags=100)
    for tag in range(100):
        many.process_pulse(dict(p, tag=tag))
    assert len(many.tags) == 100


def test_bad_gate_parameters_name_themselves():
    for kw, name in [({"max_tags": 0}, "max_tags"), ({"max_late_s": -1.0}, "max_late_s"),
                     ({"max_ahead_s": float("inf")}, "max_ahead_s"),
                     ({"rssi_limits_db": (10.0, -10.0)}, "rssi_limits_db"),
                     ({"position_margin_m": float("nan")}, "position_margin_m")]:
        with pytest.raises(ValueError, match=name):
            MultiTagTracker(n_particles=100, **kw)
    tr = MultiTagTracker(n_particles=100)
    with pytest.raises(ValueError, match="implausible"):
        tr.predict_to(1e308)


def test_make_pulse_fixture_passes_the_gates():
    # the test fixture's plausible values stay inside every default bound
    tr = MultiTagTracker(n_particles=100, area=AREA, seed=0)
    tr.process_pulse(make_pulse(0, 0.0, -60.0, 10.0, 20.0, 30.0, 0.5))
    assert sum(tr.rejections.values()) == 0


def test_max_late_for_fold_covers_the_oldest_constituent():
    # docs/detector.md "K-pulse mode": a fold emits its oldest pulse (K - 1) periods
    # (each up to the tolerance long) plus a jitter after it arrived; 2 s of margin
    assert max_late_for_fold_s(1, 1.0) == DEFAULT_MAX_LATE_S       # no folding
    assert max_late_for_fold_s(8, 1.0) == DEFAULT_MAX_LATE_S       # 9.016 s: the default covers it
    assert max_late_for_fold_s(16, 1.0) == pytest.approx(15 * 1.002 + 0.002 + 2.0)
    # pulses one gyration apart (9 s at 40 deg/s): 3 x 9.01 + 0.005 + 2
    assert max_late_for_fold_s(4, 9.0, 0.01, 0.005) == pytest.approx(29.035)
    for args, name in [((0, 1.0), "fold_pulses"), ((2.5, 1.0), "fold_pulses"),
                       ((4, 0.0), "fold_period_s"), ((4, float("nan")), "fold_period_s"),
                       ((4, 1.0, -1e-3), "fold_period_tolerance_s"),
                       ((4, 1.0, 0.002, float("inf")), "fold_jitter_s")]:
        with pytest.raises(ValueError, match=name):
            max_late_for_fold_s(*args)


def test_a_tracker_with_the_fold_window_admits_pulses_one_gyration_late():
    pulses = valid_pulses(40)
    late = dict(pulses[8], tag=1)          # 4 pulses one gyration (9 s) apart: 27 s late
    strict = MultiTagTracker(n_particles=500, area=AREA, seed=0)
    feed(strict, pulses[:36])
    with pytest.raises(MessageError, match="tracker clock"):
        strict.process_pulse(late)
    assert strict.rejections["time_late"] == 1
    folded = MultiTagTracker(n_particles=500, area=AREA, seed=0,
                             max_late_s=max_late_for_fold_s(4, 9.0))
    feed(folded, pulses[:36])
    assert folded.process_pulse(late) is None    # accepted (first pulse of tag 1: sets its offset)
    assert sum(folded.rejections.values()) == 0


def test_tracker_config_admits_what_a_folding_detector_emits_late():
    from gnuradio.gyrocopter.estimation.tracker import TrackerConfig
    base = TrackerConfig()
    assert base.admitting_folds({}) is base
    assert base.admitting_folds({"fold_pulses": 1, "fold_period_s": 9.0}) is base
    det = {"fold_pulses": 4, "fold_period_s": 9.0, "fold_jitter_s": 0.001, "fold_drift_hz": 5.0}
    raised = base.admitting_folds(det)
    assert raised.max_late_s == pytest.approx(max_late_for_fold_s(4, 9.0, fold_jitter_s=0.001))
    assert raised.n_particles == base.n_particles
    # silence is judged only once a fold's late pulses are in (estimation/silence.py)
    assert raised.silence_delay_s == pytest.approx(raised.max_late_s)
    # a config that admits more already is kept
    wide = base.replace(max_late_s=60.0, silence_delay_s=60.0)
    assert wide.admitting_folds(det) is wide
