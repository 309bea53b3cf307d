"""Measurement models: the closed-form differenced likelihood against dense and banded
evaluations, the innovation form against the whole-segment likelihood, the baselines'
normalisation."""
import math

import numpy as np
import pytest
from scipy import integrate, stats

from gnuradio.gyrocopter.core.antenna import AntennaPattern
from gnuradio.gyrocopter.estimation.measurement_models import (
    GainTable, OffsetInnovations, OffsetTrendInnovations, bearing_loglik, differenced_window_loglik,
    log_distance_rssi, rssi_loglik, tridiagonal_precision_loglik, window_gains)


def paper_covariance(m, sigma):
    """Sigma_ij = 2 sigma^2 (i = j), -sigma^2 (|i - j| = 1), paper eq. (norm_likelihood)."""
    k = m - 1
    return sigma ** 2 * (2.0 * np.eye(k) - np.eye(k, k=1) - np.eye(k, k=-1))


@pytest.mark.parametrize("m", [2, 3, 4, 8])
def test_differenced_loglik_equals_dense_multivariate_normal(m):
    rng = np.random.default_rng(m)
    sigma = 2.0
    n = 50
    gains = rng.uniform(-20, 6, size=(m, n))          # g_k at each particle
    diff = rng.normal(0, 4, size=m - 1)               # measured Z
    ours = differenced_window_loglik(diff, gains, sigma)
    h = np.diff(gains, axis=0)                         # h_m = D g, eq. (meas_func)
    dense = np.array([stats.multivariate_normal(h[:, i], paper_covariance(m, sigma)).logpdf(diff)
                      for i in range(n)])
    np.testing.assert_allclose(ours, dense, rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("m", [2, 5])
def test_banded_cholesky_reference_agrees(m):
    rng = np.random.default_rng(10 + m)
    gains = rng.uniform(-20, 6, size=(m, 30))
    diff = rng.normal(0, 3, size=m - 1)
    residual = diff[:, None] - np.diff(gains, axis=0)
    np.testing.assert_allclose(differenced_window_loglik(diff, gains, 1.5),
                               tridiagonal_precision_loglik(residual, 1.5), rtol=1e-10)


def test_gain_table_matches_pattern_and_geometry():
    pattern = AntennaPattern.load()
    table = GainTable(pattern)
    phi = np.linspace(-4 * np.pi, 4 * np.pi, 20001)
    # nearest bin of 2^14: error below half a bin times the steepest slope
    slope = np.abs(pattern.dgain_db(np.linspace(0, 2 * np.pi, 20001))).max()
    bound = 0.5 * (2 * np.pi / table.n) * slope + 1e-9
    assert np.max(np.abs(table(phi) - pattern.gain_db(phi))) <= bound + 0.02
    # boresight: a source due north of a vehicle heading north has Phi = 0
    g = table.gain_from(np.array([0.0, 100.0]), np.array([100.0, 0.0]), 0.0, 0.0, 0.0)
    np.testing.assert_allclose(g, pattern.gain_db(np.array([0.0, np.pi / 2])), atol=0.05)


def test_window_gains_shape_and_rows():
    table = GainTable()
    px, py = np.array([10.0, -5.0, 3.0]), np.array([1.0, 2.0, -8.0])
    x, y, yaw = np.array([0.0, 1.0]), np.array([0.0, 2.0]), np.array([0.3, 1.0])
    g = window_gains(table, px, py, x, y, yaw)
    assert g.shape == (2, 3)
    np.testing.assert_allclose(g[1], table.gain_from(px, py, 1.0, 2.0, 1.0))


def test_offset_innovations_sum_to_whole_segment_differenced_likelihood():
    """Zero drift: the innovations of K pulses are the exact MA(1) factorisation of the
    differenced likelihood of the K-pulse segment (every pulse used once)."""
    rng = np.random.default_rng(3)
    sigma, k, n = 2.0, 9, 40
    gains = rng.uniform(-20, 6, size=(k, n))
    rssi = rng.normal(-60, 5, size=k)
    model = OffsetInnovations(sigma, 0.0)
    total, offset = np.zeros(n), None
    for j in range(k):
        ll, offset = model.update(rssi[j] - gains[j], offset, float(j))
        total += ll
    np.testing.assert_allclose(total, differenced_window_loglik(np.diff(rssi), gains, sigma), rtol=1e-10)


def test_offset_drift_inflates_innovation_variance():
    sigma = 2.0
    a, b = OffsetInnovations(sigma, 0.0), OffsetInnovations(sigma, 1.0)
    e = np.array([0.0])
    for model in (a, b):
        off = None
        for t in range(20):
            _, off = model.update(e, off, float(t))
    # steady state: s^2 solves s^2 = (s^2 + q^2)(sigma^2)/(s^2 + q^2 + sigma^2)
    q2, s2 = 1.0, sigma ** 2
    p = (-q2 + math.sqrt(q2 * q2 + 4 * q2 * s2)) / 2  # posterior variance fixed point
    assert b.var == pytest.approx(p, rel=1e-3)
    assert a.var == pytest.approx(s2 / 20, rel=1e-9)


def test_offset_trend_without_a_rate_is_the_random_walk():
    """A rate known to be 0 (prior sd and drift ~0): the same log-likelihoods and
    offsets as the random-walk filter, pulse by pulse."""
    rng = np.random.default_rng(5)
    walk = OffsetInnovations(2.0, 1.3)
    trend = OffsetTrendInnovations(2.0, 1.3, 1e-9, 0.0)
    gains = rng.uniform(-20, 6, size=(12, 30))
    rssi = rng.normal(-60, 5, size=12)
    off, means = None, None
    for j, t in enumerate(np.cumsum(rng.uniform(0.5, 2.0, size=12))):
        ll_w, off = walk.update(rssi[j] - gains[j], off, float(t), pulse_var=0.3)
        ll_t, means = trend.update(rssi[j] - gains[j], means, float(t), pulse_var=0.3)
        np.testing.assert_allclose(ll_t, ll_w, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(means[:, 0], off, rtol=1e-9)
    assert trend.cov[0, 0] == pytest.approx(walk.var, rel=1e-9)


def _innovations(model, z, times):
    out, means = [], None

    def keep(v, s):
        out.append(float(v[0]) / math.sqrt(s))
    for zk, t in zip(z, times):
        _, means = model.update(np.array([zk]), means, float(t), on_innovation=keep)
    return np.array(out)


def test_offset_trend_follows_a_ramp_that_the_random_walk_lags():
    """An offset rising 1 dB/s (the vehicle closing in, docs/tracker.md "Offset
    trend") on top of the random walk both filters expect (1.3 dB per sqrt(s)),
    sigma 2 dB, a pulse a second. The random walk's standardized innovations
    settle at +a / (K sqrt(s)) ~ +0.8 (steady-state gain K = 0.47, s = 7.6 dB^2);
    the trend filter's have mean 0 and unit variance. 400 pulses: the mean's sd
    is 0.05, so the margins (0.2 and 0.3) are 4 and 6 sd."""
    rng = np.random.default_rng(11)
    t = np.arange(400.0)
    z = 1.0 * t + np.cumsum(rng.normal(0.0, 1.3, t.size)) + rng.normal(0.0, 2.0, t.size)
    walk = _innovations(OffsetInnovations(2.0, 1.3), z, t)[50:]
    trend = _innovations(OffsetTrendInnovations(2.0, 1.3, 1.0, 0.3), z, t)[50:]
    assert walk.mean() > 0.5
    assert abs(trend.mean()) < 0.2
    assert 0.8 < np.mean(trend ** 2) < 1.25


def test_offset_trend_state_restores():
    model = OffsetTrendInnovations(2.0, 1.3, 1.0, 0.3)
    _, means = model.update(np.array([1.0, 2.0]), None, 0.0)
    _, means = model.update(np.array([1.5, 2.5]), means, 1.0)
    saved = model.state()
    ll1, m1 = model.update(np.array([2.0, 3.5]), means, 2.0)
    model.restore(saved)
    ll2, m2 = model.update(np.array([2.0, 3.5]), means, 2.0)
    np.testing.assert_array_equal(ll1, ll2)
    np.testing.assert_array_equal(m1, m2)
    assert m1.shape == (2, 2)


def test_rssi_model_is_log_distance_plus_gain():
    px, py = np.array([100.0]), np.array([0.0])
    level = log_distance_rssi(px, py, 0.0, 0.0, 0.0, 20.0, 3.0)
    assert level[0] == pytest.approx(20.0 - 30.0 * 2.0)
    ll = rssi_loglik(-40.0, level, 2.0)
    assert ll[0] == pytest.approx(stats.norm(-40.0, 2.0).logpdf(-40.0))


@pytest.mark.parametrize("distribution", ["von_mises", "wrapped_normal"])
def test_bearing_density_normalised_and_peaked(distribution):
    # density over the measured bearing for a source due east of the vehicle
    px, py = np.array([100.0]), np.array([0.0])

    def density(b):
        return math.exp(bearing_loglik(b, px, py, 0.0, 0.0, math.radians(9), distribution)[0])

    total, _ = integrate.quad(density, -math.pi, math.pi, points=[math.pi / 2], limit=200)
    assert total == pytest.approx(1.0, abs=1e-6)
    assert density(math.pi / 2) > density(math.pi / 2 + 0.3)


@pytest.mark.parametrize("eps", [0.0, 0.01, 0.2])
def test_robust_innovation_density_is_normalised_and_heavier_tailed(eps):
    from gnuradio.gyrocopter.estimation.measurement_models import robust_gaussian_loglik
    s = 6.0
    total, _ = integrate.quad(lambda v: math.exp(robust_gaussian_loglik(np.array([v]), s, eps)[0]),
                              -200, 200, points=[0.0], limit=400)
    assert total == pytest.approx(1.0, abs=1e-7)
    far = robust_gaussian_loglik(np.array([8 * math.sqrt(s)]), s, eps)[0]
    gauss = stats.norm(0, math.sqrt(s)).logpdf(8 * math.sqrt(s))
    if eps == 0.0:
        assert far == pytest.approx(gauss)
    else:
        assert far > gauss + 10  # an 8-sigma innovation costs far less: no collapse


@pytest.mark.parametrize("m", [2, 4, 6])
def test_differenced_loglik_with_pulse_variances_equals_dense_normal(m):
    # each pulse's own RSSI variance (rssi_sigma_db^2) added to sigma^2: Z = D r
    # with r ~ N(g + c, diag(v)) has covariance D diag(v) D^T (docs/tracker.md)
    rng = np.random.default_rng(40 + m)
    sigma, n = 2.0, 30
    gains = rng.uniform(-20, 6, size=(m, n))
    diff = rng.normal(0, 4, size=m - 1)
    var = rng.uniform(0.0, 9.0, size=m)
    ours = differenced_window_loglik(diff, gains, sigma, var)
    D = np.diff(np.eye(m), axis=0)
    cov = D @ np.diag(sigma ** 2 + var) @ D.T
    h = np.diff(gains, axis=0)
    dense = np.array([stats.multivariate_normal(h[:, i], cov).logpdf(diff) for i in range(n)])
    np.testing.assert_allclose(ours, dense, rtol=1e-10, atol=1e-9)
    # zero variances: the paper's form exactly
    np.testing.assert_allclose(differenced_window_loglik(diff, gains, sigma, np.zeros(m)),
                               differenced_window_loglik(diff, gains, sigma), rtol=1e-12)
