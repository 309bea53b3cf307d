"""The antenna's boresight error (estimation/boresight.py, docs/tracker.md
"Boresight error"): Gaussian algebra of the shared belief, and the tracker
learning a heading error common to a tag's pulses from a gyrating fly-by."""
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.estimation import MultiTagTracker, TrackerConfig, nees
from gnuradio.gyrocopter.estimation.boresight import (BoresightBelief, gaussian_log_ratio,
                                                      likelihood_of_posterior)
from gnuradio.gyrocopter.recordings import checkpoint as ckpt
from gnuradio.gyrocopter.testing.pulses import PulseSynth, flyby_pulses, gyrating_line_poses

TAG_XY = np.array([500.0, 520.0])
AREA = (0.0, 1000.0, 0.0, 1000.0)
BIAS = math.radians(10.0)     # the antenna points 10 deg left of where the pose says


def test_gaussian_log_ratio_is_the_log_density_ratio():
    from scipy import stats
    b = np.linspace(-0.3, 0.3, 7)
    want = stats.norm.logpdf(b, 0.1, 0.05) - stats.norm.logpdf(b, 0.0, 0.2)
    np.testing.assert_allclose(gaussian_log_ratio(b, (0.1, 0.05), (0.0, 0.2)), want)


def test_likelihood_of_posterior_undoes_a_gaussian_product():
    prior, lik = (0.0, 0.04), (0.15, 0.01)                      # (mean, var)
    var = 1.0 / (1 / prior[1] + 1 / lik[1])
    mean = var * (prior[0] / prior[1] + lik[0] / lik[1])
    np.testing.assert_allclose(likelihood_of_posterior(mean, var, *prior), lik)
    # a posterior no tighter than its prior said nothing; one less than twice as
    # tight says too little for the division (its likelihood would be 3x as wide
    # as the prior, centred wherever the particles' noise put it)
    assert likelihood_of_posterior(0.1, 0.04, *prior) is None
    assert likelihood_of_posterior(-0.2, 0.03, *prior) is None
    assert likelihood_of_posterior(-0.2, 0.019, *prior) is not None


def test_the_vehicle_belief_multiplies_contributions_and_widens_by_tau():
    belief = BoresightBelief(prior_sd_rad=0.2, tag_sd_rad=0.05)
    assert belief.tag_prior() == (0.0, 0.2)     # nothing learnt: each tag on its own
    rng = np.random.default_rng(0)
    # a tag's posterior N(0.12, 0.03^2) from the prior N(0, 0.2^2)
    values, weights = rng.normal(0.12, 0.03, 200000), np.full(200000, 1 / 200000)
    assert belief.contribute(3, values, weights, (0.0, 0.2))
    m_lik, v_lik = likelihood_of_posterior(np.mean(values), np.var(values), 0.0, 0.04)
    v_contrib = v_lik + 0.05 ** 2
    precision = 1 / 0.04 + 1 / v_contrib
    mean, sd = belief.vehicle()
    assert mean == pytest.approx(m_lik / v_contrib / precision)
    assert sd == pytest.approx(math.sqrt(1 / precision))
    assert belief.tag_prior()[1] == pytest.approx(math.sqrt(sd ** 2 + 0.05 ** 2))
    # a tag whose cloud says nothing about b contributes nothing
    assert not belief.contribute(4, rng.normal(0, 0.2, 1000), np.full(1000, 1e-3), (0.0, 0.1))
    copy = BoresightBelief(0.2, 0.05)
    copy.restore(dict(belief.state(), **{"9": [float("nan"), 1.0]}))
    assert copy.contributions == belief.contributions
    belief.forget(3)
    assert belief.tag_prior() == (0.0, 0.2)


@pytest.mark.parametrize("kw, name", [({"boresight_sd_deg": -1.0}, "boresight_sd_deg"),
                                      ({"boresight_sd_deg": 50.0}, "boresight_sd_deg"),
                                      ({"boresight_sd_deg": float("nan")}, "boresight_sd_deg"),
                                      ({"boresight_tag_sd_deg": -0.5}, "boresight_tag_sd_deg"),
                                      ({"boresight_shared": "yes"}, "boresight_shared")])
def test_bad_boresight_options_name_the_option(kw, name):
    with pytest.raises(ValueError, match=name):
        TrackerConfig(**kw)


def biased_flyby(seed, bias=BIAS, tag=0, n_pulses=120, passes=1):
    """Gyrating passes at 10 m/s (tests/test_estimation_tracker.py's ``flyby``):
    120 m south of the tag eastwards, then (``passes=2``) 120 m north westwards,
    the poses reporting the heading ``bias`` short of the antenna's."""
    rng = np.random.default_rng(seed)
    pulses = []
    for k, (start, velocity) in enumerate([((0.0, 400.0), (10.0, 0.0)),
                                           ((1000.0, 640.0), (-10.0, 0.0))][:passes]):
        times = k * n_pulses + np.arange(n_pulses, dtype=float)
        poses = gyrating_line_poses(times - times[0], start, velocity,
                                    yaw0=rng.uniform(-np.pi, np.pi))
        synth = PulseSynth(power_db=20.0, pathloss_n=3.0, sigma_db=2.0, rng=rng)
        pulses += flyby_pulses(np.tile(TAG_XY, (n_pulses, 1)), poses, times, synth, tag=tag)
    return [dict(p, yaw=p["yaw"] - bias) for p in pulses]


def fly(seed, sd_deg, pulses=None, **kw):
    tr = MultiTagTracker(TrackerConfig(n_particles=2000, area=AREA, seed=seed,
                                       boresight_sd_deg=sd_deg, **kw))
    for p in pulses if pulses is not None else biased_flyby(seed):
        tr.process_pulse(p)
    return tr


SEEDS = range(6)


def test_a_heading_bias_the_filter_is_not_told_of_misleads_it_confidently():
    # the reason for the boresight state: 10 deg at ~150 m moves the tag by ~26 m
    # along every bearing, and the filter's ellipse does not grow for it
    results = [fly(seed, 0.0).estimate(0) for seed in SEEDS]
    errors = [math.hypot(e["x"] - TAG_XY[0], e["y"] - TAG_XY[1]) for e in results]
    assert np.median(errors) > 30.0
    assert np.median([nees(e, TAG_XY) for e in results]) > 9.21    # chi2(2) 99 %


def test_the_boresight_state_learns_the_bias_and_keeps_the_estimate_honest():
    for seed in SEEDS:
        tr = fly(seed, 10.0)
        est = tr.estimate(0)
        error = math.hypot(est["x"] - TAG_XY[0], est["y"] - TAG_XY[1])
        mean, sd = tr.filter(0).boresight_summary()
        assert error < 20.0, f"seed {seed}: {error:.1f} m"
        assert nees(est, TAG_XY) < 13.8, f"seed {seed}"             # chi2(2) 99.9 %
        # the posterior of b holds the truth (3.5 sd: a 1-in-2000 miss per seed)
        assert abs(mean - BIAS) < 3.5 * sd, f"seed {seed}: b {math.degrees(mean):.1f} deg"
        assert sd < math.radians(5.0)                                # it learnt something


def test_without_a_bias_the_boresight_state_costs_little_accuracy():
    errors = {sd: [] for sd in (0.0, 10.0)}
    for seed in SEEDS:
        pulses = biased_flyby(seed, bias=0.0)
        for sd in errors:
            e = fly(seed, sd, pulses).estimate(0)
            errors[sd].append(math.hypot(e["x"] - TAG_XY[0], e["y"] - TAG_XY[1]))
    assert np.median(errors[10.0]) < 20.0
    assert np.median(errors[10.0]) < 2.5 * np.median(errors[0.0]) + 5.0


def test_a_localized_tag_shares_what_it_learnt_with_the_next_tag():
    # two passes: with b unknown one pass leaves the ellipse wider than N_th
    tr = fly(1, 10.0, biased_flyby(1, passes=2), boresight_tag_sd_deg=2.0,
             boresight_shared=True)
    assert tr.estimate(0)["localized"]
    assert 0 in tr.boresight.contributions
    mean, sd = tr.boresight.tag_prior()
    assert abs(mean - BIAS) < 3.5 * sd and sd < math.radians(5.0)
    fresh = tr.filter(1)                       # a tag heard for the first time now
    assert fresh.boresight_prior == pytest.approx((mean, sd))
    assert abs(np.mean(fresh.pf.aux["boresight"]) - mean) < 5 * sd / math.sqrt(fresh.pf.n)
    # the operator resets the tag: what it said of the boresight goes too
    tr.reset(0)
    assert 0 not in tr.boresight.contributions
    assert tr.filter(1).boresight_prior == pytest.approx((0.0, math.radians(10.0)))
    unshared = fly(1, 10.0, biased_flyby(1, passes=2))     # the default: each tag its own
    assert unshared.boresight is None
    assert unshared.filter(1).boresight_prior == pytest.approx((0.0, math.radians(10.0)))


def test_a_checkpoint_keeps_each_particle_boresight_and_the_vehicle_belief(tmp_path):
    tr = fly(2, 10.0, biased_flyby(2, passes=2), boresight_shared=True)
    assert tr.boresight.contributions
    path = str(tmp_path / ckpt.TRACKER_FILE)
    ckpt.write_tracker_checkpoint(path, tr.checkpoint_state(), clock_epoch=1.7e9)
    state, _ = ckpt.read_tracker_checkpoint(path)
    back = MultiTagTracker(TrackerConfig(n_particles=2000, area=AREA, seed=9,
                                         boresight_sd_deg=10.0, boresight_shared=True))
    back.restore_state(state)
    np.testing.assert_array_equal(back.filter(0).pf.aux["boresight"],
                                  tr.filter(0).pf.aux["boresight"])
    assert back.filter(0).boresight_prior == pytest.approx(tr.filter(0).boresight_prior)
    assert back.boresight.contributions == pytest.approx(tr.boresight.contributions)
    # a checkpoint written without the state restores into a tracker with it
    plain = fly(2, 0.0)
    ckpt.write_tracker_checkpoint(path, plain.checkpoint_state(), clock_epoch=1.7e9)
    state, _ = ckpt.read_tracker_checkpoint(path)
    back = MultiTagTracker(TrackerConfig(n_particles=2000, area=AREA, seed=9,
                                         boresight_sd_deg=10.0))
    back.restore_state(state)
    assert back.filter(0).pf.aux["boresight"].shape == (2000,)


# -- the heading error as a random walk (boresight_drift_deg; docs/tracker.md
# "Boresight drift") ------------------------------------------------------------

def test_a_drifting_state_spreads_by_its_drift_squared_times_dt_and_a_static_one_does_not():
    from gnuradio.gyrocopter.estimation.particle_filter import ParticleFilter
    pf = ParticleFilter(20000, (0.0, 1000.0, 0.0, 1000.0), sigma_q=0.0,
                        rng=np.random.default_rng(4))
    pf.add_state("walk", lambda k, rng: np.zeros(k), drift=0.5)
    pf.add_state("still", lambda k, rng: np.zeros(k))
    pf.predict(16.0)
    # var 0.25 x 16 = 4; the sample variance of 20000 normals has sd 4 sqrt(2 / 20000) = 1 %
    assert np.var(pf.aux["walk"]) == pytest.approx(4.0, rel=4 * math.sqrt(2 / 20000))
    assert np.all(pf.aux["still"] == 0.0)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), 11.0])
def test_a_bad_boresight_drift_is_refused_naming_it(bad):
    from gnuradio.gyrocopter.estimation.tracker import TrackerConfig
    with pytest.raises(ValueError, match="boresight_drift_deg"):
        TrackerConfig(boresight_drift_deg=bad)


def test_with_a_drift_the_tags_heading_error_is_forgotten_between_pulses():
    # the same two pulses 100 s apart: with a drift of 0.3 deg per sqrt(s) the
    # boresight's spread grows by 0.3^2 x 100 = 9 deg^2 (5 deg prior: 25 -> ~34)
    from gnuradio.gyrocopter.estimation.tracker import MultiTagTracker
    sds = {}
    for drift in (0.0, 0.3):
        tr = MultiTagTracker(n_particles=20000, area=(0.0, 1000.0, 0.0, 1000.0), seed=1,
                             boresight_drift_deg=drift)
        for t in (10.0, 110.0):
            tr.process_pulse({"tag": 0, "time": t, "rssi_db": -60.0, "freq_hz": 150.0e6,
                              "snr_db": 20.0, "noise_db": -80.0, "width_s": 0.02,
                              "pose_valid": True,
                              "x": 500.0, "y": 500.0,
                              "z": 100.0, "yaw": 0.0})
        mean, sd = tr._filters[0].boresight_summary()
        sds[drift] = math.degrees(sd)
    assert sds[0.0] == pytest.approx(5.0, rel=0.05)
    assert sds[0.3] == pytest.approx(math.sqrt(25.0 + 9.0), rel=0.05)
