"""Particle filter invariants: normalised weights, ESS bounds, systematic resampling,
prediction statistics, recovery from likelihoods that underflow (never NaN)."""
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.estimation.particle_filter import (ParticleFilter,
                                                             systematic_resample_indices)

AREA = (0.0, 1000.0, -500.0, 500.0)


def make_pf(n=2000, seed=0, **kw):
    return ParticleFilter(n, AREA, sigma_q=2.0, rng=np.random.default_rng(seed), **kw)


def test_initial_cloud_uniform_over_area_with_equal_weights():
    pf = make_pf(4000)
    x, y = pf.particles.T
    assert x.min() >= 0 and x.max() <= 1000 and y.min() >= -500 and y.max() <= 500
    # uniform: mean at the centre within 4 standard errors (sd = 1000/sqrt(12))
    se = 1000 / math.sqrt(12) / math.sqrt(4000)
    np.testing.assert_allclose(pf.mean(), [500, 0], atol=4 * se)
    assert pf.weights.sum() == pytest.approx(1.0)
    assert pf.ess() == pytest.approx(4000)


def test_weights_stay_normalised_and_ess_within_bounds():
    pf = make_pf(1000, resample_threshold=0.01)
    rng = np.random.default_rng(1)
    for _ in range(50):
        pf.update(rng.normal(0, 3, pf.n))
        w = pf.weights
        assert np.all(w >= 0) and w.sum() == pytest.approx(1.0, abs=1e-12)
        assert 1.0 - 1e-9 <= pf.ess() <= pf.n + 1e-9


def test_ess_drops_to_one_for_a_single_surviving_particle():
    pf = make_pf(500, resample_threshold=1e-6)
    ll = np.full(pf.n, -np.inf)
    ll[7] = 0.0
    assert pf.update(ll)
    assert pf.ess() == pytest.approx(1.0)


def test_no_nan_after_1e5_zero_likelihood_updates():
    pf = make_pf(200)
    before = pf.particles.copy()
    zero = np.full(pf.n, -np.inf)
    for _ in range(100_000):
        pf.update(zero)
    assert pf.n_rejected == 100_000 and pf.n_updates == 0
    assert np.all(np.isfinite(pf.log_weights)) and pf.weights.sum() == pytest.approx(1.0)
    np.testing.assert_array_equal(pf.particles, before)
    assert np.all(np.isfinite(pf.mean())) and np.all(np.isfinite(pf.covariance()))


def test_tiny_and_nan_likelihoods_do_not_produce_nan():
    pf = make_pf(300)
    ll = np.full(pf.n, -1e6)          # exp underflows; the log domain does not
    ll[:10] = -1e6 + np.arange(10)
    ll[10] = np.nan                    # a NaN likelihood is a zero likelihood
    assert pf.update(ll)
    assert np.all(np.isfinite(pf.particles)) and pf.weights.sum() == pytest.approx(1.0)
    assert pf.weights[10] == 0.0 or pf.n_resamples > 0


def test_systematic_resampling_counts_are_within_one_of_n_w():
    rng = np.random.default_rng(2)
    w = rng.dirichlet(np.ones(100))
    idx = systematic_resample_indices(w, rng)
    counts = np.bincount(idx, minlength=100)
    assert counts.sum() == 100
    assert np.all(np.abs(counts - 100 * w) < 1.0 + 1e-9)


def test_resampling_keeps_aux_with_particles():
    pf = make_pf(400, resample_threshold=1.0, regularization=0.0)
    pf.aux["tag_of_particle"] = np.arange(pf.n, dtype=float)
    start = pf.particles.copy()
    ll = -0.5 * ((pf.particles[:, 0] - 300) / 50) ** 2
    pf.update(ll)
    assert pf.n_resamples == 1
    np.testing.assert_array_equal(pf.particles, start[pf.aux["tag_of_particle"].astype(int)])


def test_prediction_spreads_as_sigma_q_squared_times_dt():
    pf = make_pf(20000, seed=3)
    before = pf.particles.copy()
    pf.predict(4.0)
    step = pf.particles - before
    # var of the step: sigma_q^2 dt = 16 m^2 per axis; sd of the sample variance ~ 16 sqrt(2/N)
    np.testing.assert_allclose(step.var(axis=0), [16.0, 16.0], atol=5 * 16 * math.sqrt(2 / 20000))


def test_roughening_inflates_covariance_by_the_kernel_width():
    pf = make_pf(20000, seed=4, resample_threshold=1.0, regularization=1.0)
    pf.particles = np.random.default_rng(5).normal(0.0, 10.0, (pf.n, 2))
    cov_before = pf.covariance()
    pf.resample()
    h = (4.0 / (pf.n * 4)) ** (1 / 6)
    ratio = np.diag(pf.covariance()) / np.diag(cov_before)
    np.testing.assert_allclose(ratio, 1 + h * h, atol=0.05)


def test_bad_parameters_name_the_parameter():
    with pytest.raises(ValueError, match="n_particles"):
        ParticleFilter(1, AREA)
    with pytest.raises(ValueError, match="area"):
        ParticleFilter(10, (0, -1, 0, 1))
    with pytest.raises(ValueError, match="sigma_q"):
        ParticleFilter(10, AREA, sigma_q=-1)
    with pytest.raises(ValueError, match="resample_threshold"):
        ParticleFilter(10, AREA, resample_threshold=0)
    with pytest.raises(ValueError, match="prior"):
        ParticleFilter(10, AREA, prior=np.zeros((3, 2)))


# --- Sarle's bimodality coefficient (the tracker's localization test) ---------------------
# Its sampling sd at N = 20000 (delta method): Gaussian sqrt(24 / N) / 9 = 0.004 (kurtosis
# sd sqrt(24 / N)); uniform 1.15 / sqrt(N) / 1.8^2 = 0.0025. Margins are 5 sd.
N_BC = 20000


def pf_with(cloud, log_weights=None):
    pf = make_pf(len(cloud))
    pf.particles = cloud
    if log_weights is not None:
        pf.log_weights = log_weights - np.logaddexp.reduce(log_weights)
    return pf


def test_bimodality_of_a_gaussian_cloud_is_one_third():
    cloud = np.random.default_rng(1).normal((300.0, -100.0), (40.0, 10.0), (N_BC, 2))
    assert pf_with(cloud).bimodality() == pytest.approx(1.0 / 3.0, abs=5 * 0.004)


def test_bimodality_of_a_uniform_cloud_is_five_ninths():
    rng = np.random.default_rng(2)
    cloud = np.column_stack((rng.uniform(0.0, 200.0, N_BC), rng.uniform(0.0, 20.0, N_BC)))
    assert pf_with(cloud).bimodality() == pytest.approx(5.0 / 9.0, abs=5 * 0.0025)


def test_bimodality_of_two_separated_lobes_is_near_one():
    """Equal lobes at +-a with sd s along the axis: kurtosis (a^4 + 6 a^2 s^2 + 3 s^4) /
    (a^2 + s^2)^2, skewness 0."""
    rng = np.random.default_rng(3)
    a, s = 100.0, 10.0
    half = N_BC // 2
    cloud = np.concatenate([rng.normal((500.0 - a, 0.0), (s, 5.0), (half, 2)),
                            rng.normal((500.0 + a, 0.0), (s, 5.0), (half, 2))])
    kurtosis = (a ** 4 + 6 * a * a * s * s + 3 * s ** 4) / (a * a + s * s) ** 2
    bc = pf_with(cloud).bimodality()
    assert bc == pytest.approx(1.0 / kurtosis, abs=0.01) and bc > 5.0 / 9.0 + 0.3
    # the coefficient is of the weighted cloud: a lobe of negligible weight is no mode
    lw = np.concatenate([np.zeros(half), np.full(half, -50.0)])
    assert pf_with(cloud, lw).bimodality() == pytest.approx(1.0 / 3.0, abs=0.03)
    # a cloud collapsed to a point has no second mode
    assert pf_with(np.full((100, 2), 7.0)).bimodality() == pytest.approx(1.0 / 3.0)
    assert pf_with(np.full((100, 2), 500.0 + 1.0 / 3.0)).bimodality() == pytest.approx(1.0 / 3.0)


def test_a_static_state_is_drawn_at_reset_kept_through_resampling_and_roughened():
    pf = make_pf(20000, seed=6, resample_threshold=1.0, regularization=1.0)
    pf.add_state("b", lambda k, rng: rng.normal(0.0, 0.1, k))
    assert pf.aux["b"].shape == (pf.n,)
    # a likelihood on x only: b stays its prior N(0, 0.1^2), roughened by h
    pf.update(-0.5 * ((pf.particles[:, 0] - 300.0) / 50.0) ** 2)
    assert pf.n_resamples == 1
    h = (4.0 / (pf.n * 4)) ** (1 / 6)
    sd_sample = 0.1 * math.sqrt(2.0 / pf.n)     # sd of a sample sd of N values
    assert abs(np.std(pf.aux["b"]) - 0.1 * math.sqrt(1 + h * h)) < 5 * sd_sample
    # prediction never moves it
    before = pf.aux["b"].copy()
    pf.predict(10.0)
    np.testing.assert_array_equal(pf.aux["b"], before)
    # a reset draws it again from its prior; other aux arrays go
    pf.aux["offset"] = np.zeros(pf.n)
    pf.reset()
    assert set(pf.aux) == {"b"} and not np.array_equal(pf.aux["b"], before)


def test_a_static_state_follows_its_particles_through_resampling():
    pf = make_pf(400, resample_threshold=1.0, regularization=0.0)
    pf.add_state("b", lambda k, rng: np.zeros(k))
    pf.aux["b"] = np.arange(pf.n, dtype=float)      # each particle's own label
    start = pf.particles.copy()
    pf.update(-0.5 * ((pf.particles[:, 0] - 300) / 50) ** 2)
    np.testing.assert_array_equal(pf.particles, start[pf.aux["b"].astype(int)])


def test_mix_in_keeps_the_static_state_of_kept_particles_and_draws_the_new_ones():
    pf = make_pf(1000, seed=7)
    pf.add_state("b", lambda k, rng: np.full(k, -1.0))
    pf.aux["b"] = np.arange(pf.n, dtype=float)
    pf.aux["offset"] = np.zeros(pf.n)
    start = pf.particles.copy()
    pf.mix_in(np.full((100, 2), 500.0))
    b = pf.aux["b"]
    assert set(pf.aux) == {"b"} and b.shape == (pf.n,)
    np.testing.assert_array_equal(b[900:], -1.0)                 # the new particles' prior
    np.testing.assert_array_equal(pf.particles[:900], start[b[:900].astype(int)])
