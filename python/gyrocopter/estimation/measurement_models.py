"""Measurement models and their log-likelihoods, vectorised over particles.

Every function takes particle positions ``px, py`` (arrays of shape (N,),
metres, ENU) and returns log-likelihoods of shape (N,). Estimation is 2-D:
the tag is at height ``tag_z`` (default 0 m, ground level) in distances.

Models (paper section "Measurement and Likelihood" and the baselines of
"Simulation Based Comparisons"):

* pseudo-bearing: differenced RSSI window Z (eq. (diff_norm)), prediction
  h_m = D g with g_k = G_r(Phi(x, u_k)) (eq. (meas_func)), Gaussian with the
  tridiagonal covariance Sigma = sigma^2 D D^T (eq. (norm_likelihood)).
  Evaluated exactly in closed form (``differenced_window_loglik``): with
  e = z - g the raw residuals, D^T (D D^T)^-1 D is the projector onto the
  complement of the all-ones vector, so
      (Z - h)^T Sigma^-1 (Z - h) = sum_k (e_k - mean(e))^2 / sigma^2,
  and det(D D^T) = m. No matrix is formed; the cost is O(N m).
* the same differences, innovation form (``OffsetInnovations``): the unknown
  offset b (transmit power - path loss + shadowing) is a per-particle Gaussian
  nuisance drifting as a random walk; a scalar Kalman filter per particle
  gives the exact likelihood of each new pulse given the earlier ones. With
  zero drift this is exactly the MA(1) innovations form of the differences
  (every pulse used once); the differencing of the paper is its limit.
* rssi: log-distance model, eq. (rssi_meas), with given P (dB at d0) and n.
* bearing: rotation-for-bearing baseline, von Mises or wrapped normal.
* dual_antenna: directional minus omni RSSI at one instant (PAOA baseline).
"""
from __future__ import annotations

import math

import numpy as np

from ..core.antenna import AntennaPattern
from ..core.frames import bearing_to, body_relative_bearing, wrap_pi

LOG_2PI = math.log(2.0 * math.pi)
GAIN_TABLE_BITS = 14  # 16384 bins: 0.022 deg, < 0.03 dB error on the H antenna's steepest slope


class GainTable:
    """G_r(Phi) on a power-of-two grid, nearest-bin lookup (speed).

    ``AntennaPattern.gain_db`` interpolates linearly with a modulo; the
    particle filter does 10^4 x m lookups per update, so this table is
    resampled from the pattern once (with the pattern's own interpolation)
    onto 2^14 bins and indexed with a bit mask. The rounding error is at most
    half a bin (0.011 deg) times the pattern slope.
    """

    def __init__(self, pattern=None, bits=GAIN_TABLE_BITS):
        self.pattern = AntennaPattern.load(pattern)
        self.n = 1 << bits
        self._mask = self.n - 1
        self._scale = self.n / (2.0 * math.pi)
        grid = np.arange(self.n) * (2.0 * math.pi / self.n)
        self.table = np.ascontiguousarray(self.pattern.gain_db(grid), dtype=float)
        # offset that makes every index positive before the mask (Phi >= -4 pi)
        self._bias = 2.0 * self.n + 0.5

    def gain_db(self, phi):
        """G_r(phi) for relative bearings phi (rad) in [-4 pi, inf)."""
        idx = (np.asarray(phi) * self._scale + self._bias).astype(np.intp)
        idx &= self._mask
        return self.table[idx]

    __call__ = gain_db

    def gain_from(self, px, py, ux, uy, yaw):
        """Gain (dB) of a source at each particle seen from one pose (ux, uy, yaw).

        Phi = atan2(p_x - u_x, p_y - u_y) - yaw (paper, after eq. (rssi_meas)),
        with ``yaw`` the antenna heading. The bias folds -yaw into the index.
        """
        # = frames.relative_bearing(px, py, ux, uy, yaw), in place and folded
        # into the table index (the hot loop of every update)
        bearing = np.arctan2(px - ux, py - uy)
        bearing *= self._scale
        bearing += self._bias - yaw * self._scale
        idx = bearing.astype(np.intp)
        idx &= self._mask
        return self.table[idx]


    def gain_from_attitude(self, px, py, pz, ux, uy, uz, yaw, roll, pitch):
        """Gain (dB) of a source at each particle (px, py, height pz) seen from a pose
        with the airframe tilted: the pattern at the source's azimuth in the
        antenna's tilted plane (core.frames.body_relative_bearing; docs/tracker.md
        "Attitude"). The pattern's elevation dependence is not modelled: over a
        rotation it changes little (the tilt follows the velocity, not the yaw) and
        the differenced or offset models absorb what is common."""
        return self.gain_db(body_relative_bearing(px, py, pz, ux, uy, uz, yaw, roll, pitch))


def pulse_is_tilted(pulse, config):
    """True when the pulse's antenna was tilted (``roll`` or ``pitch`` not 0) and the
    tracker reads the attitude (``config["use_attitude"]``). A level attitude, as a
    simulated level airframe's tlog reports it, gives the paper's bearing exactly:
    the level path is then taken, and the bearing needs no tag height."""
    return bool(config.get("use_attitude", True) and (pulse.get("roll") or pulse.get("pitch")))


def pulse_gain_function(gain, pulse, config, tag_z=None):
    """f(px, py, yaw) -> the antenna gain (dB) of each particle for one pulse: with
    the tilted airframe's bearing when the pulse carries ``roll`` and ``pitch`` and
    ``config["use_attitude"]`` holds (the tag at height ``config["tag_z"]``), the
    paper's level bearing otherwise. ``yaw`` is an argument so that a per-particle
    boresight error can be added to it."""
    ux, uy = pulse["x"], pulse["y"]
    if pulse_is_tilted(pulse, config):
        uz, roll, pitch = pulse["z"], pulse["roll"], pulse["pitch"]
        tag_z = config["tag_z"] if tag_z is None else tag_z
        return lambda px, py, yaw: gain.gain_from_attitude(px, py, tag_z, ux, uy, uz, yaw,
                                                           roll, pitch)
    return lambda px, py, yaw: gain.gain_from(px, py, ux, uy, yaw)


def window_gains(table, px, py, x, y, yaw):
    """g[k, i] = G_r(Phi(particle i, pose k)) for the m poses of a window, shape (m, N)."""
    m = len(x)
    out = np.empty((m, px.shape[0]))
    for k in range(m):  # one contiguous row per pose: faster than (N, m) broadcasting
        out[k] = table.gain_from(px, py, x[k], y[k], yaw[k])
    return out


# --- pseudo-bearing: the differenced window ------------------------------

def differenced_loglik_constant(m, sigma_db):
    """-1/2 log det(2 pi Sigma) for Sigma = sigma^2 tridiag(-1, 2, -1) of size m-1.

    det tridiag(-1, 2, -1)_{m-1} = m, so log det(2 pi Sigma) =
    (m-1) log(2 pi sigma^2) + log m.
    """
    return -0.5 * ((m - 1) * (LOG_2PI + 2.0 * math.log(sigma_db)) + math.log(m))


def centered_sum_of_squares(e):
    """sum_k (e[k] - mean_k e)^2 over axis 0 (e of shape (m, N)).

    As sum e^2 - (sum e)^2 / m: residuals are tens of dB, so the cancellation
    costs about 1e-12 relative, and it is one pass over the rows.
    """
    m = e.shape[0]
    s1 = e[0].copy()
    s2 = e[0] * e[0]
    for k in range(1, m):
        row = e[k]
        s1 += row
        s2 += row * row
    s1 *= s1
    s1 *= 1.0 / m
    s2 -= s1
    return s2


def differenced_window_loglik(diff_db, gains, sigma_db, pulse_var_db2=None):
    """Exact log N(Z; D g, D V D^T) per particle (paper eq. (norm_likelihood)).

    ``diff_db``: Z, shape (m-1,); ``gains``: g, shape (m, N). The cumulative
    sums c_k = sum_{j<=k} Z_j rebuild the RSSI up to a constant, the residuals
    e = c - g then give the quadratic form as their centered sum of squares
    (module docstring), and the determinant is m sigma^(2(m-1)): V = sigma^2 I.

    ``pulse_var_db2`` (shape (m,), dB^2; None or all zero: the paper's form):
    each pulse's own RSSI variance (its rssi_sigma_db squared, from its SNR,
    docs/detector.md "RSSI at low SNR") added to sigma^2, V = diag(v). The
    differences are then those of RSSI values with independent errors of
    variance v_k about g_k plus an unknown constant, and with w = 1 / v
        (Z - h)^T (D V D^T)^-1 (Z - h) = sum_k w_k (e_k - ebar_w)^2,
        ebar_w = sum_k w_k e_k / sum_k w_k,
        det(D V D^T) = prod_k v_k sum_k w_k
    (the constant's flat-prior marginal; V = sigma^2 I gives the form above):
    a pulse too weak to tell its RSSI weighs in by how little it says
    (docs/tracker.md "Models").
    """
    m = gains.shape[0]
    cum = np.concatenate(([0.0], np.cumsum(diff_db)))
    e = np.subtract(cum[:, None], gains, out=np.empty_like(gains))
    if pulse_var_db2 is None or not np.any(np.asarray(pulse_var_db2) > 0.0):
        ss = centered_sum_of_squares(e)
        ss *= -0.5 / sigma_db ** 2
        ss += differenced_loglik_constant(m, sigma_db)
        return ss
    v = sigma_db ** 2 + np.asarray(pulse_var_db2, dtype=float)
    if v.shape != (m,):
        raise ValueError(f"pulse_var_db2 must have shape ({m},), got {v.shape}")
    w = 1.0 / v
    sw = float(np.sum(w))
    s1 = w[0] * e[0]
    s2 = s1 * e[0]
    for k in range(1, m):
        we = w[k] * e[k]
        s1 += we
        s2 += we * e[k]
    s2 -= s1 * s1 / sw
    s2 *= -0.5
    s2 -= 0.5 * ((m - 1) * LOG_2PI + float(np.sum(np.log(v))) + math.log(sw))
    return s2


def tridiagonal_precision_loglik(residual, sigma_db):
    """Reference evaluation of log N(r; 0, sigma^2 tridiag(-1, 2, -1)) by a banded Cholesky.

    ``residual``: Z - h, shape (m-1, N). Used by the tests and the benchmark
    to check ``differenced_window_loglik``; O(N m) as well, but slower.
    """
    from scipy.linalg import cho_solve_banded, cholesky_banded
    k = residual.shape[0]
    ab = np.zeros((2, k))
    ab[0, 1:] = -sigma_db ** 2
    ab[1, :] = 2.0 * sigma_db ** 2
    chol = cholesky_banded(ab, lower=False)  # upper banded factor U, Sigma = U^T U
    quad = np.sum(residual * cho_solve_banded((chol, False), residual), axis=0)
    logdet = 2.0 * np.sum(np.log(chol[1, :]))
    return -0.5 * (k * LOG_2PI + logdet + quad)


def robust_gaussian_loglik(innovation, s, outlier_prob, outlier_scale=5.0):
    """log[(1 - eps) N(v; 0, s) + eps N(v; 0, k^2 s)] per particle (s scalar or per particle)."""
    log_s = np.log(s)  # s: innovation variance (scalar or per particle)
    core = -0.5 * (LOG_2PI + log_s) - 0.5 * innovation * innovation / s
    if outlier_prob <= 0.0:
        return core
    k2 = outlier_scale ** 2
    wide = -0.5 * (LOG_2PI + log_s + math.log(k2)) - 0.5 * innovation * innovation / (s * k2)
    return np.logaddexp(core + math.log1p(-outlier_prob), wide + math.log(outlier_prob))


class OffsetInnovations:
    """Per-particle Kalman filter over the unknown RSSI offset b (Rao-Blackwellised).

    Model per pulse k (paper eq. (full_rssi_meas) with h_d lumped into b):
        z_k = b_k + G_r(Phi(x, u_k)) + w_k,  w_k ~ N(0, sigma^2),
        b_k = b_{k-1} + nu_k,                nu_k ~ N(0, q^2 dt).
    b has a flat prior at the start of a segment, so the first pulse carries
    no position information (as with differencing) and sets b to z_1 - g_1.
    The variance s^2 of b does not depend on the particle, so it is a scalar;
    the mean is one number per particle (``offset`` in the particle filter's
    auxiliary arrays, resampled with the particles).

    With q = 0 the innovation e_k - mean(e_1..e_{k-1}) with variance
    sigma^2 k/(k-1) is the exact conditional density of the newest difference
    given all earlier ones (the differences are MA(1)); summed over a segment
    it equals the differenced likelihood of the whole segment, each pulse used
    once. q > 0 lets the offset follow the path-loss change as the vehicle
    moves (about 1 dB/s at 100 m and 10 m/s for n = 3).
    """

    OUTLIER_SCALE = 5.0  # sd of the outlier component, in innovation sds

    def __init__(self, sigma_db, drift_db_per_sqrt_s, outlier_prob=0.0):
        self.sigma2 = float(sigma_db) ** 2
        self.q2 = float(drift_db_per_sqrt_s) ** 2
        # optional robust likelihood: a fraction of innovations come from a 5x wider
        # Gaussian (offset jumps the random walk does not cover, e.g. a ridge line)
        self.outlier_prob = float(outlier_prob)
        self.var = math.inf  # s^2, shared by all particles
        self.time = None

    def restart(self):
        self.var = math.inf
        self.time = None

    def update(self, residual, offset, time, pulse_var=0.0, scale=1.0, on_innovation=None):
        """Log-likelihood per particle of residual e = z - g, and the new offset means.

        ``offset`` is None at the start of a segment. ``pulse_var``: the
        pulse's own RSSI variance (its rssi_sigma_db squared, from its SNR;
        docs/detector.md "RSSI at low SNR"), added to sigma^2 for this pulse.
        ``scale``: the noise scale lambda >= 1 (estimation/consistency.py) that
        widens the innovation variance in the likelihood; the offset's Kalman
        gain, the same for every lambda, is unchanged. ``on_innovation(v, s)``,
        if given, sees the innovations and their unscaled variance first.
        """
        r2 = self.sigma2 + pulse_var                    # this pulse's measurement variance
        if self.time is None or offset is None or not math.isfinite(self.var):
            self.var = r2
            self.time = time
            return np.zeros_like(residual), residual.copy()
        dt = max(time - self.time, 0.0)
        self.time = time
        prior_var = self.var + self.q2 * dt
        s = prior_var + r2                              # innovation variance
        innovation = residual - offset
        if on_innovation is not None:
            on_innovation(innovation, s)
        loglik = robust_gaussian_loglik(innovation, scale * s, self.outlier_prob,
                                        self.OUTLIER_SCALE)
        gain = prior_var / s
        self.var = (1.0 - gain) * prior_var
        return loglik, offset + gain * innovation

    def state(self):
        """The shared part of the filter (its variance and time), for a revert."""
        return (self.var, self.time)

    def restore(self, state):
        self.var, self.time = state


class OffsetTrendInnovations:
    """Per-particle Kalman filter over the RSSI offset b and its rate r (a local
    linear trend), Rao-Blackwellised like ``OffsetInnovations``.

    Model per pulse k (paper eq. (full_rssi_meas) with h_d lumped into b):
        z_k = b_k + G_r(Phi(x, u_k)) + w_k,          w_k ~ N(0, sigma^2),
        b_k = b_{k-1} + r_{k-1} dt + nu_k,            nu_k ~ N(0, q^2 dt),
        r_k = r_{k-1} + mu_k,                         mu_k ~ N(0, q_r^2 dt).
    Why a rate (docs/tracker.md "Offset trend"): where a tag is heard only on the
    antenna's main lobe (a valley, a far tag), each turn gives two or three pulses
    and the random walk forgets the offset between turns. The offset's trend as the
    vehicle closes in (path loss, the terrain opening up) is then indistinguishable,
    within a turn, from a bearing shifted in the direction of rotation: a bias of
    several degrees whose sign follows the yaw direction (measured). The rate is
    learnt across turns and predicts the trend within one.

    The first pulse of a segment sets b = z_1 - g_1 (flat prior) and r ~ N(0,
    rate_sd^2). H = [1, 0] is the same for every particle, so the 2 x 2 covariance
    is shared; the means are an (N, 2) array [b, r] (``offset`` in the particle
    filter's auxiliary arrays, resampled with the particles).
    """

    OUTLIER_SCALE = OffsetInnovations.OUTLIER_SCALE

    def __init__(self, sigma_db, drift_db_per_sqrt_s, rate_sd_db_s, rate_drift,
                 outlier_prob=0.0):
        self.sigma2 = float(sigma_db) ** 2
        self.q2 = float(drift_db_per_sqrt_s) ** 2
        self.rate_var0 = float(rate_sd_db_s) ** 2
        self.qr2 = float(rate_drift) ** 2
        self.outlier_prob = float(outlier_prob)
        self.cov = None   # 2 x 2, shared by all particles
        self.time = None

    def restart(self):
        self.cov = None
        self.time = None

    def state(self):
        return (self.cov, self.time)

    def restore(self, state):
        self.cov, self.time = state

    def predicted_cov(self, dt):
        """F P F^T + Q over dt for the local linear trend (b, r)."""
        (pbb, pbr), (_, prr) = self.cov
        q, qr = self.q2, self.qr2
        return np.array([[pbb + 2.0 * dt * pbr + dt * dt * prr + q * dt + qr * dt ** 3 / 3.0,
                          pbr + dt * prr + qr * dt * dt / 2.0],
                         [pbr + dt * prr + qr * dt * dt / 2.0, prr + qr * dt]])

    def update(self, residual, means, time, pulse_var=0.0, scale=1.0, on_innovation=None):
        """Log-likelihood per particle of residual e = z - g, and the new (N, 2) means.
        Arguments as ``OffsetInnovations.update``; ``means`` is None at the start of
        a segment."""
        r2 = self.sigma2 + pulse_var
        if self.time is None or means is None or self.cov is None:
            self.cov = np.array([[r2, 0.0], [0.0, self.rate_var0]])
            self.time = time
            return np.zeros_like(residual), np.column_stack([residual, np.zeros_like(residual)])
        dt = max(time - self.time, 0.0)
        self.time = time
        pred = self.predicted_cov(dt)
        s = pred[0, 0] + r2
        b = means[:, 0] + dt * means[:, 1]
        innovation = residual - b
        if on_innovation is not None:
            on_innovation(innovation, s)
        loglik = robust_gaussian_loglik(innovation, scale * s, self.outlier_prob,
                                        self.OUTLIER_SCALE)
        gain = pred[:, 0] / s
        self.cov = pred - np.outer(gain, gain) * s
        return loglik, np.column_stack([b + gain[0] * innovation,
                                        means[:, 1] + gain[1] * innovation])


# --- baselines -------------------------------------------------------------

def log_distance_rssi(px, py, ux, uy, uz, power_db, pathloss_n, d0=1.0, tag_z=0.0):
    """P - 10 n log10(d / d0), paper eq. (rssi_meas) without the antenna term."""
    d2 = (px - ux) ** 2 + (py - uy) ** 2 + (uz - tag_z) ** 2
    d2 = np.maximum(d2, (0.1 * d0) ** 2)  # the model has no meaning inside d0/10
    return power_db - 5.0 * pathloss_n * np.log10(d2 / d0 ** 2)


def rssi_loglik(rssi_db, predicted_db, sigma_db):
    """log N(z; h(x, u), sigma^2) per particle."""
    r = (rssi_db - predicted_db) / sigma_db
    return -0.5 * (LOG_2PI + 2.0 * math.log(sigma_db)) - 0.5 * r * r


def dual_antenna_loglik(diff_db, gains_db, omni_gain_db, sigma_diff_db):
    """log N(z_dir - z_omni; G_r(Phi) - G_omni, sigma_diff^2) per particle."""
    return rssi_loglik(diff_db, gains_db - omni_gain_db, sigma_diff_db)


def bearing_loglik(bearing_rad, px, py, ux, uy, sigma_rad, distribution="von_mises"):
    """Log-density of a measured compass bearing (rad, clockwise from north) per particle.

    von Mises with kappa = 1/sigma^2 (normalised with the scaled Bessel
    function, exact for any kappa), or a wrapped normal summed over +-3 turns.
    """
    delta = bearing_rad - bearing_to(px, py, ux, uy)
    if distribution == "von_mises":
        from scipy.special import i0e
        kappa = 1.0 / sigma_rad ** 2
        # log I0(kappa) = log(i0e(kappa)) + kappa
        return kappa * (np.cos(delta) - 1.0) - LOG_2PI - math.log(i0e(kappa))
    if distribution == "wrapped_normal":
        delta = wrap_pi(delta)
        terms = [-0.5 * ((delta + 2.0 * math.pi * k) / sigma_rad) ** 2 for k in range(-3, 4)]
        return np.logaddexp.reduce(terms, axis=0) - 0.5 * LOG_2PI - math.log(sigma_rad)
    raise ValueError(f"distribution must be 'von_mises' or 'wrapped_normal', got {distribution!r}")
