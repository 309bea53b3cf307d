"""The tracker uses a pulse's own RSSI standard deviation (rssi_sigma_db, from
its SNR: docs/detector.md "RSSI at low SNR") beside its sigma_db when the
pulse provides it: weak pulses weigh less, a pulse without the key is used as
before, and a bad value is refused before any state changes."""
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.core.messages import MessageError
from gnuradio.gyrocopter.estimation import MultiTagTracker, TrackerConfig
from gnuradio.gyrocopter.estimation.measurement_models import OffsetInnovations
from gnuradio.gyrocopter.estimation.tracker import pulse_rssi_var
from gnuradio.gyrocopter.testing.pulses import PulseSynth, flyby_pulses, gyrating_line_poses

TAG_XY = np.array([500.0, 520.0])
AREA = (0.0, 1000.0, 0.0, 1000.0)


def flyby(seed, n_pulses=120):
    rng = np.random.default_rng(seed)
    times = np.arange(n_pulses, dtype=float)
    poses = gyrating_line_poses(times, (0.0, 400.0), (10.0, 0.0), yaw0=rng.uniform(-np.pi, np.pi))
    synth = PulseSynth(power_db=20.0, pathloss_n=3.0, sigma_db=2.0, rng=rng)
    return flyby_pulses(np.tile(TAG_XY, (n_pulses, 1)), poses, times, synth)


def test_innovation_variance_adds_the_pulse_variance():
    sigma, var_pulse = 2.0, 3.0 ** 2
    a, b = OffsetInnovations(sigma, 0.0), OffsetInnovations(sigma, 0.0)
    e = np.array([0.0, 1.0, 4.0])
    a.update(e, None, 0.0)
    b.update(e, None, 0.0, var_pulse)
    assert a.var == pytest.approx(sigma ** 2)
    assert b.var == pytest.approx(sigma ** 2 + var_pulse)
    offs = np.zeros(3)
    ll_a, _ = a.update(e, offs, 1.0)
    ll_b, _ = b.update(e, offs, 1.0, var_pulse)
    s_a, s_b = 2 * sigma ** 2, 2 * sigma ** 2 + 2 * var_pulse
    # Gaussian log-likelihoods with those innovation variances
    assert ll_a == pytest.approx(-0.5 * (np.log(2 * np.pi * s_a) + e ** 2 / s_a))
    assert ll_b == pytest.approx(-0.5 * (np.log(2 * np.pi * s_b) + e ** 2 / s_b))


def test_pulse_variance_from_the_message():
    assert pulse_rssi_var({"rssi_db": -40.0}) == 0.0
    assert pulse_rssi_var({"rssi_sigma_db": 1.5}) == pytest.approx(2.25)
    for bad in (math.nan, -1.0, math.inf, "2", True):
        with pytest.raises(MessageError, match="rssi_sigma_db"):
            pulse_rssi_var({"rssi_sigma_db": bad})


@pytest.mark.parametrize("model", ["pseudo_bearing", "rssi"])
def test_weak_pulses_weigh_less(model):
    pulses = flyby(3)
    kw = dict(model=model, n_particles=1500, area=AREA, seed=4)
    if model == "rssi":
        kw.update(rssi_power_dbm=20.0, rssi_pathloss_n=3.0)
    plain, wide = MultiTagTracker(TrackerConfig(**kw)), MultiTagTracker(TrackerConfig(**kw))
    for p in pulses[:60]:
        plain.process_pulse(dict(p))
        wide.process_pulse(dict(p, rssi_sigma_db=6.0))   # each pulse 3x less certain
    det_plain = plain.estimate(0)["det_cov"]
    det_wide = wide.estimate(0)["det_cov"]
    assert det_wide > 2.0 * det_plain
    # a pulse that says it is as certain as the tracker assumed changes little
    same = MultiTagTracker(TrackerConfig(**kw))
    for p in pulses[:60]:
        same.process_pulse(dict(p, rssi_sigma_db=0.0))
    assert same.estimate(0)["det_cov"] == pytest.approx(det_plain, rel=1e-9)


def test_bad_pulse_sigma_is_refused_before_any_state_changes():
    pulses = flyby(5)
    tr = MultiTagTracker(TrackerConfig(model="pseudo_bearing", n_particles=500, area=AREA, seed=1))
    for p in pulses[:10]:
        tr.process_pulse(p)
    with pytest.raises(MessageError):
        tr.process_pulse(dict(pulses[10], rssi_sigma_db=math.nan))
    # the same pulse, well formed, then lands as if the bad one never came
    ref = MultiTagTracker(TrackerConfig(model="pseudo_bearing", n_particles=500, area=AREA, seed=1))
    for p in pulses[:11]:
        ref.process_pulse(p)
    tr.process_pulse(pulses[10])
    a, b = tr.estimate(0), ref.estimate(0)
    for key in ("x", "y", "det_cov", "n_updates"):
        assert a[key] == pytest.approx(b[key], rel=1e-12), key


def test_windows_carry_the_pulse_sigma_and_skip_pulses_too_weak_to_tell():
    from gnuradio.gyrocopter.estimation.tracker import pulses_of_window
    from gnuradio.gyrocopter.estimation.windows import RssiWindower
    pulses = flyby(7)[:6]
    w = RssiWindower(m=4)
    sig = [0.4, 1.0, 9.0, 2.0, 2.5, 0.7]   # the third: a fold's noise-level pulse
    out = []
    for p, s in zip(pulses, sig):
        out += w.push(dict(p, rssi_sigma_db=s))
    assert w.rejections["rssi_sigma"] == 1
    assert len(out) == 2   # pulses 1, 2, 4, 5 and 2, 4, 5, 6 (a gap of 2 s is bridged)
    assert list(out[0]["rssi_sigma_db"]) == [0.4, 1.0, 2.0, 2.5]
    assert [p["rssi_sigma_db"] for p in pulses_of_window(out[1])] == [1.0, 2.0, 2.5, 0.7]
    # pulses without the key (other sources) are used as before, with sigma 0 in windows
    w2 = RssiWindower(m=4)
    out2 = [win for p in pulses for win in w2.push(p)]
    assert len(out2) == 3 and all(list(win["rssi_sigma_db"]) == [0.0] * 4 for win in out2)
    with pytest.raises(ValueError, match="max_pulse_sigma_db"):
        RssiWindower(max_pulse_sigma_db=0.0)


def test_windows_skip_pulses_that_noise_explains():
    # a K-pulse fold's constituent at an antenna null: heard (emitted), but its
    # power is what noise alone reaches in its search (noise_p, pulse_detector)
    from gnuradio.gyrocopter.estimation.windows import DEFAULT_MAX_NOISE_P, RssiWindower
    pulses = flyby(7)[:6]
    w = RssiWindower(m=4)
    noise_p = [1e-9, 1e-5, 0.02, 5e-4, 1e-3, 1e-8]   # the third: noise-like
    out = [win for p, q in zip(pulses, noise_p) for win in w.push(dict(p, noise_p=q))]
    assert w.rejections["noise_like"] == 1 and DEFAULT_MAX_NOISE_P == 1e-3
    assert len(out) == 2
    assert [t for t in out[0]["time_s"]] == [pulses[k]["time"] for k in (0, 1, 3, 4)]
    w2 = RssiWindower(m=4, max_noise_p=0.05)
    assert len([win for p, q in zip(pulses, noise_p) for win in w2.push(dict(p, noise_p=q))]) == 3
    with pytest.raises(ValueError, match="max_noise_p"):
        RssiWindower(max_noise_p=0.0)


def test_window_filter_uses_the_pulses_sigma():
    # the rolling-window model weighs a window's pulses by their own RSSI
    # variance: the same windows with wide sigmas move the cloud less
    from gnuradio.gyrocopter.estimation.tracker import MultiTagTracker
    from gnuradio.gyrocopter.estimation.windows import RssiWindower
    pulses = flyby(11)
    spread = {}
    for s in (0.0, 6.0):
        tr = MultiTagTracker(model="pseudo_bearing_rolling", area=AREA, n_particles=3000, seed=3)
        w = RssiWindower(m=4, max_pulse_sigma_db=10.0)
        for p in pulses:
            for win in w.push(dict(p, rssi_sigma_db=s)):
                tr.process_window(win)
        spread[s] = tr.estimate(0)["det_cov"]
    assert spread[6.0] > 1.5 * spread[0.0]   # measured 2.3x (overlapping windows, 3000 particles)
    w = RssiWindower(m=2)
    w.push(pulses[0])
    win = w.push(pulses[1])[0]
    win["rssi_sigma_db"] = [1.0, float("nan")]
    tr = MultiTagTracker(model="pseudo_bearing_rolling", area=AREA, n_particles=500, seed=3)
    with pytest.raises(MessageError, match="rssi_sigma_db"):
        tr.process_window(win)
