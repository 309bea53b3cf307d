"""Tags characterized in flight (docs/detector.md): the simulator's collars that
switch rate and drift non-linearly, their scenario keys, the characterizer
(estimation.tag_state) and the tag_state message."""
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.core import messages
from gnuradio.gyrocopter.core.scenario import ScenarioError, scenario_from_dict
from gnuradio.gyrocopter.estimation.tag_state import (LOCK_PULSES, TagCharacterizer, TagModel,
                                                      models_for)
from gnuradio.gyrocopter.sim.pulse_level import PulseLevelSimulator

CF = 150.1e6


def _scenario(**tag):
    t = {"name": "collar", "freq_hz": CF + 10e3, "x": 50.0, "y": 50.0, "sigma_q_m": 0.0,
         "period_s": 1.0}
    t.update(tag)
    return scenario_from_dict({
        "name": "t", "seed": 3, "duration_s": 600.0,
        "origin": {"lat_deg": 33.2, "lon_deg": -97.2, "alt_m": 200.0},
        "area": {"xmin": -200.0, "xmax": 200.0, "ymin": -200.0, "ymax": 200.0},
        "terrain": {"type": "flat"},
        "receiver": {"samp_rate": 50e3, "center_freq": CF, "noise_floor_dbm": -60.0},
        "vehicle": {"x": 0.0, "y": 0.0, "altitude_m": 30.0},
        "tags": [t]}, source="scenario.yaml")


# -- the simulator -------------------------------------------------------------

def test_a_collar_switches_period_at_the_given_time():
    sc = _scenario(period_changes=[[300.0, 1.5]], collar="mammal_activity_60ppm")
    tracks = PulseLevelSimulator(sc).tracks
    tracks.extend_to(600.0)
    t = tracks.times[0]
    gaps = np.diff(t)
    before, after = gaps[t[1:] < 300.0], gaps[t[:-1] > 301.0]
    assert before.size > 250 and after.size > 180
    np.testing.assert_allclose(before, 1.0, atol=1e-9)
    np.testing.assert_allclose(after, 1.5, atol=1e-9)
    assert sc.tags[0].allowed_periods() == [0.75, 1.0, 1.5]


def test_a_collar_without_changes_keeps_its_old_schedule():
    sc = _scenario(period_jitter_s=0.002)
    tracks = PulseLevelSimulator(sc).tracks
    tracks.extend_to(100.0)
    t = tracks.times[0]
    k = np.arange(t.size)
    # the old formula: t_first + k period + jitter within +-2 ms
    assert np.all(np.abs(t - (t[0] + k * 1.0)) <= 0.002 + 1e-12)


def test_carrier_drifts_on_its_curve():
    sc = _scenario(freq_offset_hz=-500.0, drift_hz_per_s=1.0, drift_hz_per_s2=0.004,
                   drift_curve=[[0.0, 0.0], [200.0, 300.0], [400.0, -100.0]])
    sim = PulseLevelSimulator(sc)
    t = np.array([0.0, 100.0, 200.0, 300.0, 400.0, 500.0])
    curve = np.array([0.0, 150.0, 300.0, 100.0, -100.0, -100.0])
    want = CF + 10e3 - 500.0 + 1.0 * t + 0.002 * t * t + curve
    np.testing.assert_allclose(sim.carrier_hz(np.zeros(t.size, dtype=int), t), want, atol=1e-6)
    # a linear collar beside it is exactly as before
    sc2 = _scenario(freq_offset_hz=-500.0, drift_hz_per_s=1.5)
    sim2 = PulseLevelSimulator(sc2)
    assert sim2.carrier_hz(0, 100.0) == CF + 10e3 + (-500.0 + 1.5 * 100.0)


@pytest.mark.parametrize("tag, key, words", [
    ({"period_changes": [[300.0]]}, "tags[0].period_changes[0]", "[time_s, period_s]"),
    ({"period_changes": [[300.0, 1.5], [200.0, 1.0]]}, "tags[0].period_changes[1]", "increase"),
    ({"period_changes": [[300.0, 0.01]]}, "tags[0].period_changes[0]", "pulse_width_s"),
    ({"period_changes": [[-1.0, 1.5]]}, "tags[0].period_changes[0]", "[0, 86400]"),
    ({"period_changes": [[300.0, 2.0]], "collar": "mammal_activity_60ppm"}, "tags[0].collar",
     "not one of its rates"),
    ({"period_changes": [[300.0, 2.0]], "rates": [1.0, 1.5]}, "tags[0].rates", "2"),
    ({"collar": "no_such_collar"}, "tags[0].collar", "unknown collar model"),
    ({"rates": [0.0]}, "tags[0].rates[0]", "[0.01, 3600]"),
    ({"drift_curve": [[0.0, 0.0], [100.0, 2500.0]]}, "tags[0].freq_hz", "tolerance"),
    ({"drift_hz_per_s2": 0.02}, "tags[0].freq_hz", "tolerance"),
    ({"drift_hz_per_s2": 11.0}, "tags[0].drift_hz_per_s2", "[-10, 10]"),
    ({"drift_curve": [[0.0, "x"]]}, "tags[0].drift_curve[0]", "number"),
])
def test_scenario_errors_name_the_key(tag, key, words):
    with pytest.raises(ScenarioError) as exc:
        _scenario(**tag)
    text = str(exc.value)
    assert f"key '{key}'" in text and words in text and "scenario.yaml" in text
    assert "\n" not in text


# -- the characterizer ---------------------------------------------------------

def _train(rng, duration=600.0, switch=300.0, p0=1.0, p1=1.5, jitter=0.001, missed=0.1,
           offset=lambda t: -1500.0 + 3000.0 * (t / 600.0) ** 2):
    times, t = [], 0.4
    while t < duration:
        times.append(t + rng.uniform(-jitter, jitter))
        t += p0 if t < switch else p1
    times = np.array(times)
    times = times[rng.random(times.size) >= missed]
    return [{"tag": 0, "time": float(tt), "freq_hz": CF + offset(tt) + 5.0 * rng.standard_normal(),
             "snr_db": 15.0, "width_s": 0.018} for tt in times]


def _run(pulses, model):
    c = TagCharacterizer([model])
    return [(p, c.update(p)) for p in pulses], c


def test_carrier_period_and_switch_tracked():
    rng = np.random.default_rng(5)
    offset = lambda t: -1500.0 + 3000.0 * (t / 600.0) ** 2       # noqa: E731
    out, c = _run(_train(rng, offset=offset), TagModel(CF, [1.0, 1.5, 0.75]))
    states = [s for _, s in out if s is not None]
    for s in states:
        messages.validate_tag_state(s)
        assert messages.classify(s) == "tag_state"
    locked = [s for s in states if s["locked"]]
    assert len(locked) >= len(states) - LOCK_PULSES - 2
    carrier_err = max(abs(s["carrier_offset_hz"] - offset(s["time"])) for s in locked)
    assert carrier_err < 25.0
    # the drift: d/dt of the curve, 10 Hz/s at the end
    last = states[-1]
    assert abs(last["drift_hz_per_s"] - 6000.0 * last["time"] / 600.0 ** 2) < 1.0
    switches = [s for s in states if s["switched"]]
    assert len(switches) == 1
    sw = switches[0]
    assert sw["switch_from_s"] == 1.0 and sw["rate_period_s"] == 1.5
    assert 300.0 < sw["time"] <= 300.0 + 10 * 1.5
    steady = [s for s in locked if s["time"] < 300.0 or s["time"] > sw["time"] + 5.0]
    true_period = [1.0 if s["time"] < 300.0 else 1.5 for s in steady]
    assert max(abs(s["period_s"] - p) for s, p in zip(steady, true_period)) < 0.002
    # 1 ms uniform jitter has an rms of 0.58 ms
    assert 0.0003 < last["jitter_s"] < 0.001
    # about 10 % of the pulses were missed, each counted as whole periods
    assert 0.05 < last["missed_pulses"] / (last["pulses"] + last["missed_pulses"]) < 0.15


def test_no_switch_announced_without_one_despite_stray_pulses():
    rng = np.random.default_rng(8)
    pulses = _train(rng, switch=1e9, offset=lambda t: 200.0)
    # stray pulses (false alarms, another tag's) at random times and carriers
    for t in rng.uniform(0.0, 600.0, 30):
        pulses.append({"tag": 0, "time": float(t), "freq_hz": CF + rng.uniform(-2000, 2000),
                       "snr_db": 13.0, "width_s": 0.018})
    pulses.sort(key=lambda p: p["time"])
    out, c = _run(pulses, TagModel(CF, [1.0, 1.5, 0.75]))
    states = [s for _, s in out if s is not None]
    assert not any(s["switched"] for s in states)
    assert states[-1]["rate_period_s"] == 1.0
    assert abs(states[-1]["period_s"] - 1.0) < 0.001
    assert abs(states[-1]["carrier_offset_hz"] - 200.0) < 10.0
    assert states[-1]["outliers"] >= 15


def test_off_nominal_flag_beyond_half_the_tolerance():
    rng = np.random.default_rng(2)
    offset = lambda t: 5.0 * t            # noqa: E731  1000 Hz (half of 2 kHz) at 200 s
    out, _ = _run(_train(rng, duration=300.0, switch=1e9, missed=0.0, offset=offset),
                  TagModel(CF, [1.0], tolerance_hz=2000.0))
    for p, s in out:
        if s is not None and abs(p["time"] - 200.0) > 10.0:
            assert s["off_nominal"] == (p["time"] > 200.0)


def test_rates_for_every_tag_or_each():
    m = models_for([1e8, 2e8], [1.5, 0.75])
    assert [x.period_s for x in m] == [1.5, 1.5] and m[1].periods == [0.75, 1.5]
    m = models_for([1e8, 2e8], [[1.0], [2.0, 1.0]])
    assert [x.period_s for x in m] == [1.0, 2.0]
    with pytest.raises(ValueError, match="rates"):
        models_for([1e8, 2e8], [[1.0]])
    with pytest.raises(ValueError, match="periods"):
        TagModel(1e8, [0.0])
    with pytest.raises(ValueError, match="'tag'"):
        TagCharacterizer(models_for([1e8], [1.0])).update({"tag": 3, "time": 1.0, "freq_hz": 1e8})


# -- the message ---------------------------------------------------------------

def _state():
    rng = np.random.default_rng(1)
    out, _ = _run(_train(rng, duration=20.0, switch=1e9, missed=0.0), TagModel(CF, [1.0, 1.5]))
    return dict(out[-1][1])


@pytest.mark.parametrize("key, value, words", [
    ("carrier_offset_hz", float("nan"), "finite"),
    ("carrier_offset_hz", 2e6, "within"),
    ("drift_hz_per_s", 5e3, "within"),
    ("period_s", 0.0, "[0.01, 3600]"),
    ("jitter_s", -1.0, ">= 0"),
    ("pulses", -1, ">= 0"),
    ("tag", -2, ">= 0"),
    ("switched", True, "switch_from_s"),
    ("locked", 1, "bool"),
])
def test_tag_state_validation_names_the_key(key, value, words):
    msg = _state()
    messages.validate_tag_state(msg)
    msg[key] = value
    with pytest.raises(messages.MessageError) as exc:
        messages.validate_tag_state(msg)
    assert (key in str(exc.value) or words == "switch_from_s") and words in str(exc.value)


def test_classify_keeps_the_other_kinds():
    assert messages.classify(_state()) == "tag_state"
    assert "tag_state" in messages.MESSAGE_KINDS
    pulse = {"tag": 0, "freq_hz": CF, "time": 1.0, "rssi_db": -80.0, "snr_db": 20.0,
             "noise_db": -100.0, "width_s": 0.018, "pose_valid": False}
    assert messages.classify(pulse) == "pulse"
    assert messages.classify({"time": 1.0, "x": 0.0, "y": 0.0, "z": 0.0, "yaw": 0.0}) == "pose"


def test_monitor_and_page_take_tag_states():
    from gnuradio.gyrocopter.monitor_state import MonitorState
    from gnuradio.gyrocopter.web.feed import Feed
    s = _state()
    ms = MonitorState()
    assert ms.add(dict(s)) == "tag_state"
    assert ms.tags[0]["tag_state"]["period_s"] == s["period_s"]
    with pytest.raises(messages.MessageError):
        ms.add(dict(s, period_s=-1.0))
    feed = Feed(origin=(33.2, -97.2, 200.0))
    assert feed.publish("tag_state", dict(s)) is not None
    assert feed.tags[0]["period_s"] == s["period_s"]
    assert feed.publish("tag_state", dict(s, carrier_offset_hz=float("inf"))) is None
    assert feed.dropped["malformed tag_state"] == 1
    assert math.isfinite(feed.tags[0]["carrier_offset_hz"])
