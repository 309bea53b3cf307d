"""Does the model explain the data (estimation/consistency.py), and does not hearing a
tag move its belief (estimation/silence.py)? The predictive scores against their law,
the noise scale and the chi-square test against theirs, a tag whose RSSI the model
cannot explain reported suspect, and a belief the vehicle parks over without hearing
it moving away (issue: honest in any terrain)."""
import math

import numpy as np
import pytest
from scipy import stats

from gnuradio.gyrocopter.estimation import MultiTagTracker, TrackerConfig
from gnuradio.gyrocopter.estimation.consistency import (ConsistencyTest, NoiseScale,
                                                            predictive_normal_score)
from gnuradio.gyrocopter.estimation.silence import SilenceModel, draw_outside_heard
from gnuradio.gyrocopter.testing.pulses import PulseSynth, flyby_pulses, gyrating_line_poses

AREA = (0.0, 1000.0, 0.0, 1000.0)


def test_predictive_scores_of_draws_from_the_mixture_are_standard_normal():
    # a 3-component mixture of predictions; observations drawn from it
    rng = np.random.default_rng(1)
    preds = np.array([-3.0, 0.0, 4.0])
    w = np.array([0.2, 0.5, 0.3])
    s = 2.0
    n = 4000
    comp = rng.choice(3, size=n, p=w)
    z = preds[comp] + math.sqrt(s) * rng.standard_normal(n)
    q = np.array([predictive_normal_score(zi - preds, s, w) for zi in z])
    # mean 0 +- 4 standard errors, variance 1 +- 4 of its standard errors (sqrt(2/n))
    assert abs(q.mean()) < 4 / math.sqrt(n)
    assert abs(q.var() - 1.0) < 4 * math.sqrt(2.0 / n)
    assert stats.kstest(q, "norm").pvalue > 0.001


def test_predictive_score_is_bounded_for_a_wild_observation():
    q = predictive_normal_score(np.array([1e6]), 1.0, np.array([1.0]))
    assert 5.0 < q < 6.5   # SCORE_CLIP: one pulse cannot dominate a test


@pytest.mark.parametrize("true_scale", [1.0, 4.0])
def test_noise_scale_recovers_how_much_wider_the_innovations_are(true_scale):
    rng = np.random.default_rng(2)
    ns = NoiseScale(window=400, prior_scores=3.0)
    for _ in range(400):
        v = math.sqrt(true_scale) * rng.standard_normal()
        ns.push(predictive_normal_score(np.array([v]), 1.0, np.array([1.0])))
    # the mean of 400 scaled chi-square(1): sd true_scale * sqrt(2 / 400) = 7 %
    assert ns.value == pytest.approx(true_scale, rel=4 * math.sqrt(2 / 400))
    assert ns.value >= 1.0


def test_noise_scale_never_sharpens_and_starts_from_its_prior():
    ns = NoiseScale(window=30, prior_scores=3.0)
    assert ns.value == 1.0
    for _ in range(30):
        ns.push(0.0)       # calm innovations cannot make s narrower than the model's
    assert ns.value == 1.0
    ns.push(6.0)           # one wild pulse widens at once: (3 + 36) / (3 + 30)
    assert ns.value == pytest.approx(39.0 / 33.0)


def test_consistency_test_rejects_at_its_level_and_catches_a_wider_law():
    rng = np.random.default_rng(3)
    n_trials, window, alpha = 2000, 20, 0.01
    rejected = 0
    for _ in range(n_trials):
        t = ConsistencyTest(window, alpha)
        for q in rng.standard_normal(window):
            t.push(q)
        rejected += not t.consistent
    # binomial(2000, 0.01): sd 4.4; 4 sd margin
    assert abs(rejected - alpha * n_trials) < 4 * math.sqrt(n_trials * alpha * (1 - alpha))
    wide = ConsistencyTest(window, alpha)
    for q in 2.0 * rng.standard_normal(window):   # innovations twice as wide as modelled
        wide.push(q)
    assert not wide.consistent


def _parked_flyby_tracker(silence, seed=0):
    """A tracker that localized nothing yet but holds a tight belief about a tag at
    (500, 520): a gyrating pass 120 m south, then the vehicle parks over the belief."""
    rng = np.random.default_rng(seed)
    times = np.arange(60, dtype=float)
    poses = gyrating_line_poses(times, (200.0, 400.0), (10.0, 0.0), yaw0=0.3)
    track = np.tile([500.0, 520.0], (len(times), 1))
    pulses = flyby_pulses(track, poses, times, PulseSynth(sigma_db=2.0, rng=rng))
    options = dict(n_particles=3000, area=AREA, seed=seed, localized_det=1.0,  # never localizes
                   silence_range_m=200.0 if silence else None)
    tr = MultiTagTracker(**options)
    for p in pulses:
        tr.process_pulse(p)
    return tr


def _share_within(tr, xy, radius):
    f = tr.filter(0)
    d = np.hypot(f.particles[:, 0] - xy[0], f.particles[:, 1] - xy[1])
    return float(np.sum(f.weights[d <= radius]))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_parked_over_unheard_belief_moves_away(seed):
    """The vehicle hovers for 60 s over where the belief says the tag is and hears
    nothing: with the missed-detection likelihood the belief leaves; without it, it
    stays (the hovering failure of the issue)."""
    results = {}
    for silence in (False, True):
        tr = _parked_flyby_tracker(silence, seed)
        est = tr.estimate(0)
        park = (est["x"], est["y"])
        before = _share_within(tr, park, 100.0)
        assert before > 0.9   # the belief is tight about where the vehicle parks
        for k in range(600):   # 60 s of poses at 10 Hz, no pulse
            tr.note_pose({"time": 60.0 + 0.1 * k, "x": park[0], "y": park[1], "z": 80.0,
                          "yaw": 0.0})
        results[silence] = (_share_within(tr, park, 100.0), tr.estimate(0))
    share_without, _ = results[False]
    share_with, est_with = results[True]
    assert share_without > 0.9
    assert share_with < 0.2
    moved = math.hypot(est_with["x"] - park[0], est_with["y"] - park[1])
    assert moved > 100.0 or est_with["det_cov"] > 1e8


def test_a_tag_that_keeps_being_heard_is_not_pushed_away():
    """Poses interleaved with the pulses of a pass: the tag is heard every second, so
    no silence update fires and the filter is the one without the model."""
    rng = np.random.default_rng(5)
    times = np.arange(80, dtype=float)
    poses = gyrating_line_poses(times, (200.0, 400.0), (8.0, 0.0), yaw0=0.1)
    track = np.tile([500.0, 520.0], (len(times), 1))
    pulses = flyby_pulses(track, poses, times, PulseSynth(sigma_db=2.0, rng=rng))
    a = MultiTagTracker(n_particles=2000, area=AREA, seed=4, silence_range_m=None)
    b = MultiTagTracker(n_particles=2000, area=AREA, seed=4, silence_range_m=200.0)
    for p in pulses:
        a.process_pulse(p)
        b.process_pulse(p)
        assert b.note_pose({"time": p["time"], "x": p["x"], "y": p["y"], "z": p["z"],
                            "yaw": p["yaw"]}) == []
    assert b.filter(0).n_silences == 0
    np.testing.assert_array_equal(a.filter(0).particles, b.filter(0).particles)


def test_silence_model_bounds_and_shares():
    m = SilenceModel()
    assert m.detection_probability(0.0) == pytest.approx(0.7 / (1 + math.exp(-200 / 30)))
    assert m.detection_probability(200.0) == pytest.approx(0.35)
    assert m.detection_probability(1e6) < 1e-300
    pu = m.uniform_detection_probability(AREA)
    assert 0.0 < pu < 0.2
    assert m.wrong_share(0.0, pu) == 0.0          # a belief far away: nothing against it
    shares = [m.wrong_share(p, pu) for p in (0.2, 0.5, 0.69)]
    assert shares == sorted(shares) and shares[0] > 0.0
    with pytest.raises(ValueError, match="p_max"):
        SilenceModel(p_max=1.0)
    with pytest.raises(ValueError, match="silence_pd"):
        TrackerConfig(silence_range_m=200.0, silence_pd=1.5)
    with pytest.raises(ValueError, match="range_m"):
        TrackerConfig(silence_range_m=-1.0)


def test_particles_redrawn_after_a_silence_avoid_the_heard_region():
    rng = np.random.default_rng(6)
    m = SilenceModel()
    pts = draw_outside_heard(4000, AREA, m, 500.0, 500.0, rng)
    d = np.hypot(pts[:, 0] - 500.0, pts[:, 1] - 500.0)
    inside = np.mean(d < 100.0)
    # uniform: pi 100^2 / 1e6 = 3.1 %; thinned by 1 - P_d(<100 m) ~ 0.3 -> ~0.9 %
    assert inside < 0.02
    assert pts[:, 0].min() >= 0 and pts[:, 0].max() <= 1000


def test_pose_of_another_clock_or_malformed_changes_nothing():
    tr = _parked_flyby_tracker(True)
    before = tr.filter(0).particles.copy()
    assert tr.note_pose({"time": 1e7, "x": 500.0, "y": 500.0, "z": 80.0, "yaw": 0.0}) == []
    with pytest.raises(Exception, match="x"):
        tr.note_pose({"time": 61.0, "x": float("nan"), "y": 500.0, "z": 80.0, "yaw": 0.0})
    np.testing.assert_array_equal(tr.filter(0).particles, before)


def test_a_tag_whose_rssi_the_model_cannot_explain_is_suspect_not_localized():
    """The offset jumps +-12 dB at random between pulses (a terrain the model has no
    term for) while the vehicle circles the tag closely: the cloud gets tight, but the
    innovations are far wider than even the widened model allows, so the tag is
    suspect, never localized; the same pass with honest RSSI localizes."""
    def run(jumps, seed=7):
        rng = np.random.default_rng(seed)
        tr = MultiTagTracker(n_particles=3000, area=AREA, seed=seed, noise_scale_window=30,
                             noise_scale_max=4.0, consistency_window=20, localized_det=4e4)
        synth = PulseSynth(sigma_db=1.0, rng=rng)
        suspect_seen = False
        for k in range(150):
            t = float(k)
            ang = 2 * math.pi * k / 40.0
            x, y = 500.0 + 60.0 * math.sin(ang), 520.0 + 60.0 * math.cos(ang)
            yaw = math.atan2(math.sin(math.radians(40.0 * t)), math.cos(math.radians(40.0 * t)))
            pulse = synth.pulse(0, t, (500.0, 520.0), (x, y, 80.0, yaw))
            if jumps:
                pulse["rssi_db"] += 12.0 * rng.choice([-1.0, 1.0])
            est = tr.process_pulse(pulse)
            if est is not None:
                suspect_seen |= est["suspect"]
                if est["localized"]:
                    return "localized", suspect_seen
        return "suspect" if tr.estimate(0)["suspect"] else "tracking", suspect_seen
    status, seen = run(True)
    assert status != "localized" and seen
    assert run(False)[0] == "localized"


def test_a_replays_pose_track_is_judged_in_message_order():
    """set_pose_track: the silences a replay applies depend only on the messages'
    order, not on when its telemetry thread delivered the poses: two trackers fed
    the same pulses give identical particles; a bad track is refused."""
    rng = np.random.default_rng(8)
    times = np.arange(90, dtype=float)
    poses = gyrating_line_poses(times, (200.0, 400.0), (8.0, 0.0), yaw0=0.2)
    # tag 0 heard for the first 40 s, tag 1 throughout: tag 0's silence is judged at
    # tag 1's messages
    pulses = []
    for k, t in enumerate(times):
        pose = poses[k]
        if t < 40:
            pulses.append(PulseSynth(sigma_db=2.0, rng=rng).pulse(0, t, (420.0, 480.0), pose))
        pulses.append(PulseSynth(sigma_db=2.0, rng=rng).pulse(1, t + 0.5, (700.0, 600.0), pose))
    track_t = np.arange(0.0, 90.0, 0.1)
    xy = np.array([gyrating_line_poses([t], (200.0, 400.0), (8.0, 0.0), yaw0=0.2)[0][:2]
                   for t in track_t])
    runs = []
    for _ in range(2):
        tr = MultiTagTracker(n_particles=2000, area=AREA, seed=3, localized_det=1.0)
        tr.set_pose_track(track_t, xy[:, 0], xy[:, 1])
        for p in pulses:
            tr.process_pulse(p)
        runs.append(tr)
    assert runs[0].filter(0).n_silences > 10
    np.testing.assert_array_equal(runs[0].filter(0).particles, runs[1].filter(0).particles)
    with pytest.raises(ValueError, match="decrease"):
        runs[0].set_pose_track([0.0, 2.0, 1.0], [0.0] * 3, [0.0] * 3)
    with pytest.raises(ValueError, match="finite"):
        runs[0].set_pose_track([0.0, 1.0], [0.0, float("nan")], [0.0, 0.0])


def test_one_overwhelming_update_is_tempered_to_the_ess_floor():
    """ParticleFilter(min_ess_fraction): a measurement that would leave a handful of
    particles moves the cloud only as far as the cloud can represent (the rough-terrain
    collapse: one terrain null read as a bearing took a 25 m cloud to 5 m)."""
    from gnuradio.gyrocopter.estimation.particle_filter import ParticleFilter
    def cloud(frac):
        pf = ParticleFilter(4000, AREA, 0.0, np.random.default_rng(9), min_ess_fraction=frac,
                            resample_threshold=0.5)
        d2 = (pf.px - 300.0) ** 2 + (pf.py - 700.0) ** 2
        pf.update(-d2 / 2.0)      # a 1 m-sd "measurement": a few particles at most
        return pf
    sharp, floored = cloud(0.0), cloud(0.02)
    assert sharp.n_tempered == 0 and floored.n_tempered == 1
    assert 0.0 < floored.last_beta < 1.0
    # the ESS kept before resampling: at the floor (bisection to 2^-30 in beta)
    assert floored.last_ess == pytest.approx(0.02 * 4000, rel=0.05)
    assert sharp.last_ess < 5
    # an ordinary update is not touched
    calm = ParticleFilter(4000, AREA, 0.0, np.random.default_rng(9), min_ess_fraction=0.02)
    calm.update(-((calm.px - 300.0) ** 2) / (2 * 200.0 ** 2))
    assert calm.n_tempered == 0
    with pytest.raises(ValueError, match="min_ess_fraction"):
        ParticleFilter(100, AREA, min_ess_fraction=0.6, resample_threshold=0.5)


def test_a_tag_is_localized_only_on_a_full_tested_window():
    """ConsistencyTest.verdict: None until a window of scores is in, False as soon as
    the scores in exceed a full window's limit, else True."""
    t = ConsistencyTest(window=20, alpha=0.01)
    for _ in range(19):
        t.push(1.0)
    assert t.verdict is None
    t.push(1.0)
    assert t.verdict is True
    wild = ConsistencyTest(window=20, alpha=0.01)
    for _ in range(4):
        wild.push(4.0)                # 64 > chi2_0.99(20) = 37.6 after four pulses
    assert wild.verdict is False


def test_a_checkpoint_keeps_the_tags_judgement():
    """checkpoint_state / restore_state carry the noise scale's and the test's scores,
    suspect and the last silence, so a resumed flight judges a tag as it was judged."""
    tr = _parked_flyby_tracker(True)
    for k in range(50):
        tr.note_pose({"time": 60.0 + 0.1 * k, "x": 500.0, "y": 500.0, "z": 80.0, "yaw": 0.0})
    f = tr.filter(0)
    state = tr.checkpoint_state()
    back = MultiTagTracker(n_particles=3000, area=AREA, seed=0, localized_det=1.0)
    back.restore_state(state, time_shift_s=100.0)
    g = back.filter(0)
    assert g.noise_scale.state() == f.noise_scale.state() and len(f.noise_scale.state()) > 10
    assert g.test.statistic == f.test.statistic and f.test.statistic[1] > 10
    assert g.silence_time == pytest.approx(f.silence_time + 100.0)
    assert g.n_silences == f.n_silences > 0
