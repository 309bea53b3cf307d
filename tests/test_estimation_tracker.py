"""The multi-tag tracker on pulse-level data drawn from the paper's equations
(testing.pulses): localization of a stationary and a moving tag from a gyrating
fly-by, independence from the truth's P and n, consistency (NEES) over seeds, the
baselines on their own data, and malformed input."""
import math

import numpy as np
import pytest
from scipy import stats

from gnuradio.gyrocopter.core.messages import MessageError, validate_estimate
from gnuradio.gyrocopter.estimation import MultiTagTracker, TrackerConfig, nees
from gnuradio.gyrocopter.testing.pulses import (PulseSynth, flyby_pulses,
                                                      gyrating_line_poses, random_walk)
from gnuradio.gyrocopter.estimation.windows import RssiWindower

TAG_XY = np.array([500.0, 520.0])
AREA = (0.0, 1000.0, 0.0, 1000.0)
N_PULSES = 120


# shadowing drifting as a random walk (a stand-in for terrain), 1.5 dB per sqrt(s); the
# filter told the same drift has the right model and must be consistent
SHADOW = {"shadow_drift_db": 1.5}


def flyby(seed, power_db=20.0, n=3.0, sigma_q=0.0, n_pulses=N_PULSES, dual=False, tag=0,
          shadow=None):
    """A gyrating (40 deg/s) straight pass at 10 m/s, 120 m south of the tag at closest."""
    rng = np.random.default_rng(seed)
    times = np.arange(n_pulses, dtype=float)
    poses = gyrating_line_poses(times, (0.0, 400.0), (10.0, 0.0), yaw0=rng.uniform(-np.pi, np.pi))
    track = random_walk(TAG_XY, n_pulses, sigma_q, rng) if sigma_q > 0 else np.tile(TAG_XY, (n_pulses, 1))
    synth = PulseSynth(power_db=power_db, pathloss_n=n, sigma_db=2.0, rng=rng, **(shadow or {}))
    return flyby_pulses(track, poses, times, synth, tag=tag, dual=dual), track


# the offset a random walk and no heading error: the model flyby() draws from
RANDOM_WALK_ONLY = {"offset_rate_sd_db_s": 0.0, "boresight_sd_deg": 0.0}


def run(model, pulses, seed, n_particles=2000, **kw):
    """Feed pulses; return (estimate at first localization or last, index of that pulse)."""
    tr = MultiTagTracker(TrackerConfig(model=model, n_particles=n_particles, area=AREA, seed=seed,
                                       **kw))
    for k, p in enumerate(pulses):
        est = tr.process_pulse(p)
        if est is not None and est["localized"]:
            return est, k
    return tr.estimate(pulses[0]["tag"]), None


def error(est, xy):
    return math.hypot(est["x"] - xy[0], est["y"] - xy[1])


# the paper's rolling window reuses each pulse m-1 times: it localizes early and is
# overconfident (docs/tracker.md), hence its looser bound
@pytest.mark.parametrize("model, median_m, max_m", [("pseudo_bearing", 30.0, 100.0),
                                                    ("pseudo_bearing_disjoint", 30.0, 100.0),
                                                    ("pseudo_bearing_rolling", 80.0, 250.0)])
def test_pseudo_bearing_localizes_a_stationary_tag(model, median_m, max_m):
    errors = []
    for seed in range(6):
        pulses, _ = flyby(seed)
        est, k = run(model, pulses, seed)
        assert k is not None, f"seed {seed}: never localized"
        validate_estimate(est)
        assert est["det_cov"] < 2e4
        errors.append(error(est, TAG_XY))
    # localized means sd ~ (2e4)^(1/4) = 12 m; a wrong mode would be hundreds of metres off
    assert np.median(errors) < median_m and max(errors) < max_m


def test_pseudo_bearing_follows_a_slowly_moving_tag():
    errors = []
    for seed in range(6):
        pulses, track = flyby(seed, sigma_q=2.0)
        est, k = run("pseudo_bearing", pulses, seed)
        assert k is not None
        errors.append(error(est, track[k]))
    assert np.median(errors) < 30.0 and max(errors) < 100.0


def test_result_does_not_depend_on_truth_power_and_exponent():
    """20 dBm / n = 3 against 10 dBm / n = 2, same seeds: same error distribution."""
    a, b = [], []
    for seed in range(16):
        pa, _ = flyby(seed, 20.0, 3.0)
        pb, _ = flyby(seed, 10.0, 2.0)
        a.append(error(run("pseudo_bearing", pa, seed, 1500)[0], TAG_XY))
        b.append(error(run("pseudo_bearing", pb, seed, 1500)[0], TAG_XY))
    assert stats.ks_2samp(a, b).pvalue > 0.05
    # the means agree within 3 standard errors of their difference
    se = math.sqrt(np.var(a, ddof=1) / len(a) + np.var(b, ddof=1) / len(b))
    assert abs(np.mean(a) - np.mean(b)) < 3.0 * se + 1.0


def test_nees_at_localization_within_chi_square_band():
    """Data drawn from the filter's own model (tag random walk sigma_Q = 2 m/sqrt(s), offset
    random walk 1.5 dB/sqrt(s), no heading error): the mean NEES over seeds of a consistent
    filter lies in chi2(2K)/K. 99% band: the seeds are fixed, so this is a regression check
    whose margin is the theory's spread. The filter is the one whose model drew the data:
    no offset rate, no boresight state (the defaults add both, docs/tracker.md "Offset trend")."""
    values = []
    for seed in range(40):
        pulses, track = flyby(100 + seed, sigma_q=2.0, shadow=SHADOW)
        est, k = run("pseudo_bearing", pulses, seed, 1500, offset_drift_db=SHADOW["shadow_drift_db"],
                     **RANDOM_WALK_ONLY)
        if k is not None:
            values.append(nees(est, track[k]))
    assert len(values) >= 36
    kk = len(values)
    lo, hi = stats.chi2.ppf([0.005, 0.995], 2 * kk) / kk
    assert lo <= np.mean(values) <= hi, (np.mean(values), lo, hi)


def test_rolling_window_double_counts_and_is_overconfident():
    """The paper's rolling window (m = 4) reuses each pulse up to 3 times: it is declared
    localized sooner and its NEES is far above that of the every-pulse-once default."""
    rolling, default, t_rolling, t_default = [], [], [], []
    for seed in range(16):
        pulses, track = flyby(200 + seed, sigma_q=2.0, shadow=SHADOW)
        for model, values, times in (("pseudo_bearing_rolling", rolling, t_rolling),
                                     ("pseudo_bearing", default, t_default)):
            est, k = run(model, pulses, seed, 1000, offset_drift_db=SHADOW["shadow_drift_db"])
            if k is not None:
                values.append(nees(est, track[k]))
                times.append(k)
    assert np.mean(t_rolling) < np.mean(t_default)
    assert np.mean(rolling) > 3.0 * np.mean(default)


def test_rssi_model_converges_with_the_exact_model():
    errors = []
    for seed in range(4):
        pulses, _ = flyby(seed)
        est, k = run("rssi", pulses, seed, rssi_power_dbm=20.0, rssi_pathloss_n=3.0)
        assert k is not None
        errors.append(error(est, TAG_XY))
    assert np.median(errors) < 30.0


def test_rssi_model_with_the_wrong_model_is_biased():
    """P = 10, n = 2 when the truth is 20 dBm, n = 3: confidently wrong (why differencing)."""
    pulses, _ = flyby(0)
    est, k = run("rssi", pulses, 0, rssi_power_dbm=10.0, rssi_pathloss_n=2.0)
    assert error(est, TAG_XY) > 4.0 * max(est["det_cov"], 1.0) ** 0.25


def test_dual_antenna_converges_on_its_own_data():
    errors = []
    for seed in range(4):
        pulses, _ = flyby(seed, dual=True)
        est, k = run("dual_antenna", pulses, seed)
        assert k is not None
        errors.append(error(est, TAG_XY))
    assert np.median(errors) < 30.0


def test_bearing_model_converges_on_its_own_data():
    """Rotation-for-bearing: one bearing per 10 s stop, 9 deg noise (paper's baseline)."""
    rng = np.random.default_rng(5)
    tr = MultiTagTracker(TrackerConfig(model="bearing", n_particles=2000, area=AREA, seed=1))
    sigma = math.radians(9.0)
    stops = [(100.0 + 60.0 * k, 300.0) for k in range(12)] + [(800.0, 360.0 + 60.0 * k) for k in range(8)]
    for k, (ux, uy) in enumerate(stops):
        bearing = math.atan2(TAG_XY[0] - ux, TAG_XY[1] - uy) + rng.normal(0, sigma)
        est = tr.process_bearing({"tag": 0, "time": 10.0 * k, "x": ux, "y": uy,
                                  "bearing_rad": bearing, "sigma_rad": sigma})
    assert est["n_updates"] == 20
    assert error(est, TAG_XY) < 4.0 * est["det_cov"] ** 0.25
    assert est["det_cov"] < 1e6  # sd ~ 20-30 m from 20 bearings, 9 deg, at 200-500 m


def test_rolling_windows_equal_pulses_through_the_tracker_window_policy():
    pulses, _ = flyby(3, n_pulses=40)
    a = MultiTagTracker(TrackerConfig(model="pseudo_bearing_rolling", n_particles=500, seed=9, m=4))
    b = MultiTagTracker(TrackerConfig(model="pseudo_bearing_rolling", n_particles=500, seed=9, m=4))
    windower = RssiWindower(m=4)
    for p in pulses:
        a.process_pulse(p)
        for w in windower.push(p):
            b.process_window(w)
        b.process_pulse(p)  # the same pulse again via the pulse port: not used twice
    np.testing.assert_allclose(a.filter(0).particles, b.filter(0).particles)
    assert a.estimate(0)["n_updates"] == b.estimate(0)["n_updates"] == 37


def test_offset_model_uses_each_pulse_once_from_windows():
    pulses, _ = flyby(4, n_pulses=30)
    a = MultiTagTracker(TrackerConfig(model="pseudo_bearing", n_particles=500, seed=2))
    b = MultiTagTracker(TrackerConfig(model="pseudo_bearing", n_particles=500, seed=2))
    windower = RssiWindower(m=4)
    for p in pulses:
        a.process_pulse(p)
        for w in windower.push(p):
            b.process_window(w)
    # the first window brings pulses 0-3, later windows one new pulse each: same updates
    np.testing.assert_allclose(a.filter(0).particles, b.filter(0).particles)
    assert a.estimate(0)["n_updates"] == 29


def test_malformed_input_raises_and_changes_nothing():
    pulses, _ = flyby(1, n_pulses=10)
    tr = MultiTagTracker(TrackerConfig(model="pseudo_bearing", n_particles=300, seed=1, n_tags=2))
    for p in pulses:
        tr.process_pulse(p)
    before = tr.filter(0).particles.copy()
    good = pulses[-1]
    bad = [dict(good, rssi_db=float("nan")), dict(good, tag=5), dict(good, tag=-1),
           dict(good, tag="0"), {k: v for k, v in good.items() if k != "yaw"}, "pulse", None]
    for msg in bad:
        with pytest.raises(MessageError):
            tr.process_pulse(msg)
    with pytest.raises(MessageError):
        tr.process_bearing({"tag": 0, "time": 1.0})
    assert tr.tags == [0]
    np.testing.assert_array_equal(tr.filter(0).particles, before)
    # a pulse without a pose is ignored
    assert tr.process_pulse(dict(good, time=good["time"] + 1, pose_valid=False)) is None


def test_reset_forget_and_estimates():
    tr = MultiTagTracker(TrackerConfig(model="pseudo_bearing", n_particles=300, seed=1))
    for tag in (0, 3):
        for p in flyby(tag, n_pulses=8, tag=tag)[0]:
            tr.process_pulse(p)
    assert [e["tag"] for e in tr.estimates()] == [0, 3]
    tr.reset(0)
    assert tr.estimate(0)["n_updates"] == 0 and not tr.estimate(0)["localized"]
    tr.forget(3)
    assert tr.tags == [0] and tr.estimate(3) is None


@pytest.mark.parametrize("kw, name", [({"model": "x"}, "model"), ({"area": (0, 1)}, "area"),
                                      ({"sigma_db": -1}, "sigma_db"), ({"m": 1}, "m"),
                                      ({"n_particles": 0}, "n_particles"), ({"seed": -2}, "seed"),
                                      ({"localized_det": 0}, "localized_det"),
                                      ({"offset_drift_db": -1}, "offset_drift_db")])
def test_bad_parameters_name_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        TrackerConfig(**kw)


def test_rssi_model_accepts_a_caller_supplied_exact_mean():
    """rssi_mean_fn replaces the log-distance mean (the benchmark's terrain-aware baseline)."""
    from gnuradio.gyrocopter.estimation.measurement_models import GainTable, log_distance_rssi
    pulses, _ = flyby(2, n_pulses=30)
    table = GainTable()
    calls = []

    def mean(px, py, p):
        calls.append(p["time"])
        return (log_distance_rssi(px, py, p["x"], p["y"], p["z"], 20.0, 3.0)
                + table.gain_from(px, py, p["x"], p["y"], p["yaw"]))

    a = MultiTagTracker(TrackerConfig(model="rssi", n_particles=400, seed=5, rssi_power_dbm=20.0,
                                      rssi_pathloss_n=3.0))
    b = MultiTagTracker(TrackerConfig(model="rssi", n_particles=400, seed=5, rssi_mean_fn=mean))
    for p in pulses:
        a.process_pulse(p)
        b.process_pulse(p)
    assert len(calls) == 30
    np.testing.assert_allclose(a.filter(0).particles, b.filter(0).particles)
    with pytest.raises(ValueError, match="rssi_mean_fn"):
        TrackerConfig(model="rssi", rssi_mean_fn=3)


def test_tracker_config_is_one_typed_frozen_configuration():
    """Every option in one frozen dataclass; None is the one "unset"; unknown names are refused."""
    import dataclasses
    import json
    cfg = TrackerConfig(model="rssi", n_particles=300, seed=4, pattern="default")
    assert cfg.seed == 4 and cfg.n_tags is None and cfg.pattern is None   # "default" is unset
    assert TrackerConfig(pattern="").pattern is None and TrackerConfig().seed is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.n_particles = 10
    with pytest.raises(ValueError, match="bogus"):
        cfg.replace(bogus=1)
    with pytest.raises(ValueError, match="seed"):
        TrackerConfig(seed=-1)                       # -1 is not "unset": None is
    with pytest.raises(ValueError, match="n_tags"):
        TrackerConfig(n_tags=0)
    assert cfg.replace(n_particles=500).n_particles == 500 and cfg.n_particles == 300
    tr = MultiTagTracker(cfg)
    assert tr.options is cfg and tr.config["n_particles"] == 300 and tr.seed == 4
    assert MultiTagTracker(cfg, n_particles=400).options.n_particles == 400
    assert MultiTagTracker(model="rssi", n_particles=300, seed=4).options == cfg
    rec = json.loads(json.dumps(TrackerConfig(rssi_mean_fn=lambda px, py, p: px).to_record()))
    assert rec["pattern"] == "default" and rec["rssi_mean_fn"] and rec["prior"] is None
    assert set(rec) == set(TrackerConfig.option_names())
    with pytest.raises(TypeError, match="TrackerConfig"):
        MultiTagTracker("rssi")


# --- the localization decision (docs/tracker.md "Localization") ---------------------------

N_JUDGE = 4000


def judged_filter(localize_updates, model="pseudo_bearing"):
    """A tag filter whose cloud the test sets before each update (sigma_q = 0: the
    prediction leaves it as set; a flat likelihood: the update leaves it as set). The
    consistency test, which needs pulses, is off: these tests are about the cloud's
    shape (test_estimation_consistency.py tests the model's verdict)."""
    tr = MultiTagTracker(TrackerConfig(model=model, n_particles=N_JUDGE, seed=0, sigma_q=0.0,
                                       localize_updates=localize_updates,
                                       consistency_window=0))
    return tr.filter(0)


def gaussian_cloud(sd, seed, centre=(500.0, 500.0)):
    return np.random.default_rng(seed).normal(centre, sd, (N_JUDGE, 2))


def update_with(f, cloud, t):
    """One update of filter ``f`` whose cloud is ``cloud``; True when it is then localized."""
    f.pf.particles = cloud
    f.pf.log_weights = np.full(N_JUDGE, -math.log(N_JUDGE))
    assert f._apply(t, lambda px, py: np.zeros_like(px))
    return f.localized_time is not None


TIGHT_SD, WIDE_SD = 5.0, 50.0         # det = sd^4: 625 and 6.25e6 m^4 against N_th = 2e4


def test_a_transient_dip_below_n_th_does_not_localize():
    f = judged_filter(3)
    for k in range(12):                              # tight, wide, tight, wide, ...
        sd = TIGHT_SD if k % 2 == 0 else WIDE_SD
        assert not update_with(f, gaussian_cloud(sd, k), float(k))
        assert (f.pf.det_cov() < 2e4) == (sd == TIGHT_SD)
    # two dips in a row are still one short
    for k in (12, 13):
        assert not update_with(f, gaussian_cloud(TIGHT_SD, k), float(k))
    assert update_with(f, gaussian_cloud(TIGHT_SD, 14), 14.0)
    assert f.localized_time == 14.0 and f.estimate()["localized"]
    # sticky: a wide cloud afterwards does not undo it
    assert update_with(f, gaussian_cloud(WIDE_SD, 15), 15.0)


def test_one_update_below_n_th_localizes_with_localize_updates_1():
    f = judged_filter(1)
    assert not update_with(f, gaussian_cloud(WIDE_SD, 0), 0.0)
    assert update_with(f, gaussian_cloud(TIGHT_SD, 1), 1.0) and f.localized_time == 1.0


def test_a_bimodal_cloud_with_a_small_det_is_not_localized():
    """Two tight lobes 200 m apart: det(cov) = (100^2 + 1) * 1 ~ 1e4 m^4 < N_th, yet the tag
    is in one of two places 200 m apart."""
    f = judged_filter(1)
    lobes = np.concatenate([gaussian_cloud(1.0, 1, (400.0, 500.0))[:N_JUDGE // 2],
                            gaussian_cloud(1.0, 2, (600.0, 500.0))[:N_JUDGE // 2]])
    for k in range(5):
        assert not update_with(f, lobes, float(k))
        assert f.pf.det_cov() < 2e4 and f.pf.bimodality() > 0.9
    # the same spread in one lobe (a Gaussian elongated 100 x 1 m) is localized
    one = np.random.default_rng(3).normal((500.0, 500.0), (100.0, 1.0), (N_JUDGE, 2))
    assert update_with(f, one, 5.0) and f.pf.bimodality() < 5.0 / 9.0


def test_localize_updates_default_per_model_and_checks():
    assert TrackerConfig().resolved_localize_updates == 3
    assert TrackerConfig(model="bearing").resolved_localize_updates == 1
    assert TrackerConfig(model="bearing", localize_updates=4).resolved_localize_updates == 4
    assert TrackerConfig(localize_updates=1).resolved_localize_updates == 1
    assert MultiTagTracker(model="bearing", n_particles=100).config["localize_updates"] == 1
    assert MultiTagTracker(model="rssi", n_particles=100).config["localize_updates"] == 3
    assert TrackerConfig().localize_max_bimodality == pytest.approx(5.0 / 9.0)
    for bad in (0, -1, 1.5, True, "3", float("nan"), float("inf")):
        with pytest.raises(ValueError, match="localize_updates"):
            TrackerConfig(localize_updates=bad)
    for bad in (0.0, -0.5, float("nan"), None):
        with pytest.raises(ValueError, match="localize_max_bimodality"):
            TrackerConfig(localize_max_bimodality=bad)


def test_a_cloud_collapsed_onto_one_particle_is_localized():
    """Without roughening, resampling after a likelihood only one particle survives leaves
    copies of it: det(cov) = 0, a point, localized (its bimodality must not read the
    round-off of the mean as a second mode)."""
    tr = MultiTagTracker(TrackerConfig(n_particles=500, seed=0, sigma_q=0.0, regularization=0.0,
                                       localize_updates=1, consistency_window=0))
    f = tr.filter(0)

    def one_survivor(px, py):
        out = np.full_like(px, -np.inf)
        out[123] = 0.0
        return out
    assert f._apply(1.0, one_survivor)
    assert f.pf.n_resamples == 1 and f.pf.det_cov() < 1e-12
    assert f.localized_time == 1.0
