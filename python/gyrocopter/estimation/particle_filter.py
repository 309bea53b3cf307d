"""Bootstrap particle filter for one tag's 2-D position (paper eqs. (bayesian_predict), (bayesian_update)).

* Initial particles uniform over the search area (or a given prior sample).
* Prediction: random walk x_k = x_{k-1} + v, v ~ N(0, Q dt) with
  Q = sigma_Q^2 diag(1, 1) per second (the paper's Q = sigma_Q^2 diag(1, 1, 0)
  per 1 s pulse step; estimation is 2-D).
* Update in the log domain: log w += log L, normalised by log-sum-exp, so
  likelihoods far below double precision still rank particles correctly.
* Recovery: if every log-likelihood is -inf or NaN (nothing survives) the
  update is skipped and counted (``n_rejected``); weights stay normalised and
  the filter never produces NaN.
* Systematic resampling when the effective sample size 1 / sum w^2 drops
  below ``resample_threshold * N``, followed by regularisation (roughening):
  a Gaussian kernel jitter with covariance (h_opt * regularization)^2 * Cov,
  h_opt = (4 / (N (d + 2)))^(1/(d + 4)) (the Gaussian-kernel optimal
  bandwidth), so the cloud cannot collapse onto a few copies.
* Auxiliary per-particle arrays (``aux``; e.g. the Rao-Blackwellised offset
  mean) are resampled with the particles.
* Static states (``add_state``; e.g. the boresight error of the tracker,
  docs/tracker.md "Boresight error"): further per-particle components that
  never move in prediction, drawn from their prior at reset and for every
  particle ``mix_in`` adds, roughened with the same kernel factor after a
  resample (so the cloud keeps exploring them), marginalised out of every
  summary (mean and covariance stay those of x, y).
* Snapshots: the arrays are never modified in place (every step builds new
  ones), so ``snapshot()`` keeps references, costs nothing, and ``restore()``
  returns the filter to that state exactly; ``is_finite()`` says whether the
  cloud, its aux arrays and its moments are all finite (the tracker reverts
  an update that breaks this, docs/tracker.md "Bad input").
"""
from __future__ import annotations

import math

import numpy as np

from ..core.validate import check_area

STATE_DIM = 2


def systematic_resample_indices(weights, rng, n=None):
    """Indices of ``n`` (default N) systematic-resampling draws (one uniform offset, n strata)."""
    n = weights.shape[0] if n is None else int(n)
    positions = (rng.random() + np.arange(n)) / n
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0  # guard against round-off below the last position
    return np.searchsorted(cumulative, positions, side="right")


def _ess_of(log_weights):
    """1 / sum w^2 of normalised log-weights."""
    w = np.exp(log_weights)
    return float(1.0 / np.dot(w, w))


def uniform_particles(n, area, rng):
    """N particles uniform over area = (xmin, xmax, ymin, ymax)."""
    xmin, xmax, ymin, ymax = area
    return np.column_stack((rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)))


class ParticleFilter:
    """Weighted particle cloud over (x, y) with log-weights.

    Parameters
    ----------
    n_particles : number of particles N.
    area : (xmin, xmax, ymin, ymax) metres, for the uniform initial cloud.
    sigma_q : random-walk standard deviation, metres per sqrt(second).
    rng : numpy Generator.
    prior : optional (N, 2) array of initial particles (replaces the uniform cloud).
    resample_threshold : resample when ESS < threshold * N (0..1].
    min_ess_fraction : an update that would leave an ESS below this fraction of N is
        tempered to it (``_tempered``; 0 = never).
    regularization : roughening kernel width as a fraction of the optimal
        Gaussian-kernel bandwidth (0 disables it).
    """

    def __init__(self, n_particles, area, sigma_q=2.0, rng=None, prior=None,
                 resample_threshold=0.5, regularization=0.5, min_ess_fraction=0.0):
        if isinstance(n_particles, bool) or int(n_particles) != n_particles or n_particles < 2:
            raise ValueError(f"n_particles must be an integer >= 2, got {n_particles!r}")
        if not (math.isfinite(sigma_q) and sigma_q >= 0):
            raise ValueError(f"sigma_q must be >= 0 (m per sqrt(s)), got {sigma_q!r}")
        if not 0.0 < resample_threshold <= 1.0:
            raise ValueError(f"resample_threshold must be in (0, 1], got {resample_threshold!r}")
        if not (math.isfinite(regularization) and regularization >= 0):
            raise ValueError(f"regularization must be >= 0, got {regularization!r}")
        self.n = int(n_particles)
        self.area = check_area(area)
        self.sigma_q = float(sigma_q)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.resample_threshold = float(resample_threshold)
        self.regularization = float(regularization)
        if not (math.isfinite(min_ess_fraction) and 0.0 <= min_ess_fraction < resample_threshold):
            raise ValueError(f"min_ess_fraction must be in [0, resample_threshold), got "
                             f"{min_ess_fraction!r}")
        self.min_ess_fraction = float(min_ess_fraction)
        self.n_tempered = 0      # updates tempered to keep min_ess_fraction N (``_tempered``)
        self.last_beta = 1.0
        # optimal Gaussian-kernel bandwidth factor for d = 2
        self._h_opt = (4.0 / (self.n * (STATE_DIM + 2))) ** (1.0 / (STATE_DIM + 4))
        self.state_draws = {}    # static state name -> draw(k, rng), see add_state
        self.state_drifts = {}   # state name -> random-walk sd per sqrt(s), see add_state
        self.reset(prior)

    # -- state ----------------------------------------------------------
    @property
    def particles(self):
        """Particle positions, shape (N, 2) (a view of the (2, N) row storage)."""
        return self._xy.T

    @particles.setter
    def particles(self, value):
        value = np.asarray(value, dtype=float)
        if value.shape != (self.n, STATE_DIM):
            raise ValueError(f"particles must have shape ({self.n}, 2), got {value.shape}")
        # rows x and y contiguous: every per-particle operation is 1-D and vectorised
        self._xy = np.ascontiguousarray(value.T)
        self._summary = None

    @property
    def px(self):
        return self._xy[0]

    @property
    def py(self):
        return self._xy[1]

    def reset(self, prior=None):
        if prior is None:
            self.particles = uniform_particles(self.n, self.area, self.rng)
        else:
            p = np.array(prior, dtype=float)
            if p.shape != (self.n, STATE_DIM) or not np.all(np.isfinite(p)):
                raise ValueError(f"prior must be a finite ({self.n}, 2) array of particles")
            self.particles = p
        self.log_weights = np.full(self.n, -math.log(self.n))
        self._weights = None
        self._summary = None
        self.aux = {name: draw(self.n, self.rng) for name, draw in self.state_draws.items()}
        self.time = None
        self.n_updates = 0
        self.n_rejected = 0
        self.n_resamples = 0
        self.last_ess = float(self.n)

    @property
    def log_weights(self):
        return self._log_weights

    @log_weights.setter
    def log_weights(self, value):
        self._log_weights = value
        self._weights = None
        self._summary = None

    @property
    def weights(self):
        """Normalised weights (they sum to 1); cached until the next change."""
        if self._weights is None:
            self._weights = np.exp(self._log_weights)
        return self._weights

    def ess(self):
        """Effective sample size 1 / sum w^2, in [1, N]."""
        w = self.weights
        return float(1.0 / np.dot(w, w))

    def add_state(self, name, draw, drift=0.0):
        """A per-particle state ``aux[name]``, drawn now by ``draw(k, rng)`` (k values
        from its prior) and again at reset and for new particles: static, or with
        ``drift`` > 0 a random walk of that sd per sqrt(s), stepped by ``predict``."""
        self.state_draws[name] = draw
        if drift > 0.0:
            self.state_drifts[name] = float(drift)
        self.aux[name] = np.asarray(draw(self.n, self.rng), dtype=float)

    # -- prediction (paper eq. (bayesian_predict)) ------------------------
    def predict(self, dt):
        """Random-walk step over dt seconds: x += N(0, sigma_Q^2 dt I)."""
        if dt > 0.0 and self.sigma_q > 0.0:
            step = self.rng.standard_normal((STATE_DIM, self.n))
            step *= self.sigma_q * math.sqrt(dt)
            self._xy = self._xy + step  # a new array: snapshots keep the old one
            self._summary = None
        if dt > 0.0:
            for name, drift in self.state_drifts.items():
                if name in self.aux:   # (a new array: snapshots keep the old one)
                    self.aux[name] = self.aux[name] + self.rng.normal(0.0, drift * math.sqrt(dt),
                                                                      self.n)

    def predict_to(self, time):
        """Predict to an absolute time (no-op if the filter has no time yet or time is older)."""
        if self.time is not None and time > self.time:
            self.predict(time - self.time)
        if self.time is None or time > self.time:
            self.time = float(time)

    def predicted_particles(self, dt, rng=None):
        """A copy of the particles propagated dt seconds ahead (the filter is unchanged)."""
        rng = rng if rng is not None else self.rng
        if dt <= 0.0 or self.sigma_q == 0.0:
            return self.particles.copy()
        return self.particles + rng.standard_normal((self.n, STATE_DIM)) * (self.sigma_q * math.sqrt(dt))

    # -- update (paper eq. (bayesian_update)) ------------------------------
    def update(self, loglik):
        """log w += loglik; normalise; resample if ESS is low.

        Returns False (and leaves the filter unchanged) when no particle has a
        finite log-likelihood.
        """
        loglik = np.asarray(loglik, dtype=float)
        if loglik.shape != (self.n,):
            raise ValueError(f"loglik must have shape ({self.n},), got {loglik.shape}")
        lw = self.log_weights + loglik
        lw[np.isnan(lw)] = -np.inf
        top = lw.max()
        if not np.isfinite(top):
            self.n_rejected += 1
            return False
        lw -= top
        lw -= math.log(np.exp(lw).sum())
        if self.min_ess_fraction > 0.0 and _ess_of(lw) < self.min_ess_fraction * self.n:
            lw = self._tempered(loglik)
        self.log_weights = lw
        self.n_updates += 1
        self.last_ess = self.ess()
        if self.last_ess < self.resample_threshold * self.n:
            self.resample()
        return True

    def _tempered(self, loglik):
        """log w + beta loglik, normalised, with the largest beta in (0, 1) whose ESS is
        ``min_ess_fraction`` N (bisection): one measurement that would leave a handful
        of particles (a terrain null read as a bearing) moves the cloud only as far as
        the cloud can represent; the rest of its information is not used (a
        conservative likelihood tempering, docs/tracker.md "Honest in rough terrain")."""
        base = self.log_weights
        ll = np.where(np.isnan(loglik), -np.inf, loglik)
        possible = np.isfinite(ll)   # an impossible particle stays impossible
        target = self.min_ess_fraction * self.n

        def weights_at(beta):
            lw = np.where(possible, base + beta * np.where(possible, ll, 0.0), -np.inf)
            lw = lw - lw.max()
            return lw - math.log(np.exp(lw).sum())

        lo, hi = 0.0, 1.0
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if _ess_of(weights_at(mid)) >= target:
                lo = mid
            else:
                hi = mid
        self.n_tempered += 1
        self.last_beta = lo
        return weights_at(lo)

    def resample(self):
        """Systematic resampling to equal weights, then roughening."""
        idx = systematic_resample_indices(self.weights, self.rng)
        cov = self.covariance() if self.regularization > 0 else None
        self._xy = self._xy[:, idx]
        for key, value in self.aux.items():
            self.aux[key] = value[idx]
        self.log_weights = np.full(self.n, -math.log(self.n))
        self.n_resamples += 1
        if cov is not None:
            self.roughen(cov)
            self._roughen_states()

    def _roughen_states(self):
        """The kernel jitter of ``roughen`` on each static state, scaled by its own
        spread and shrunk towards the mean by sqrt(1 - h^2) (Liu and West's kernel):
        the jitter keeps the values diverse without widening their spread, so a
        static state does not become a random walk over many resamplings."""
        h = min(self._h_opt * self.regularization, 1.0)
        shrink = math.sqrt(1.0 - h * h)
        for name in self.state_draws:
            value = self.aux[name]
            mean, sd = float(np.mean(value)), float(np.std(value))
            if sd > 0.0 and math.isfinite(sd):
                self.aux[name] = (mean + shrink * (value - mean)
                                  + (h * sd) * self.rng.standard_normal(self.n))

    def mix_in(self, new_particles):
        """Keep N - k particles of the cloud (systematic resampling) and add the k
        ``new_particles`` (k, 2), every weight 1/N: the cloud then gives the
        share k / N to where the new particles are (estimation/silence.py).
        Static states are kept for the kept particles and drawn from their prior
        for the new ones; other auxiliary arrays are dropped (the new particles
        have no values)."""
        new = np.asarray(new_particles, dtype=float).reshape(-1, STATE_DIM)
        k = len(new)
        if k == 0:
            return
        if k >= self.n:
            raise ValueError(f"mix_in: {k} new particles for a cloud of {self.n}")
        idx = systematic_resample_indices(self.weights, self.rng, self.n - k)
        self._xy = np.concatenate([self._xy[:, idx], new.T], axis=1)
        self.aux = {name: np.concatenate([self.aux[name][idx], draw(k, self.rng)])
                    for name, draw in self.state_draws.items()}
        self.log_weights = np.full(self.n, -math.log(self.n))
        self.n_resamples += 1

    def roughen(self, cov):
        """Kernel jitter N(0, (h_opt * regularization)^2 cov) on every particle."""
        h = self._h_opt * self.regularization
        if not np.all(np.isfinite(cov)):
            return  # (the tracker reverts such an update: nothing to roughen)
        try:
            chol = np.linalg.cholesky(cov + 1e-9 * np.eye(STATE_DIM))
        except np.linalg.LinAlgError:
            return
        jitter = chol @ self.rng.standard_normal((STATE_DIM, self.n))
        jitter *= h
        self._xy = self._xy + jitter  # a new array: snapshots keep the old one
        self._summary = None

    # -- snapshots (no array is modified in place, so references suffice) ----
    def snapshot(self):
        """The filter's state, for ``restore``: references, no copy."""
        return (self._xy, self._log_weights, self._weights, self._summary, dict(self.aux),
                self.time, self.n_updates, self.n_rejected, self.n_resamples, self.last_ess)

    def restore(self, state):
        (self._xy, self._log_weights, self._weights, self._summary, aux, self.time,
         self.n_updates, self.n_rejected, self.n_resamples, self.last_ess) = state
        self.aux = dict(aux)

    def changed_since(self, state):
        """True unless particles, weights, aux arrays and time are those of ``state``."""
        return not (self._xy is state[0] and self._log_weights is state[1]
                    and self.time == state[5] and self.aux.keys() == state[4].keys()
                    and all(self.aux[k] is v for k, v in state[4].items()))

    def is_finite(self):
        """Particles, aux arrays, mean and covariance all finite (weights may be 0)."""
        if not np.all(np.isfinite(self._xy)):
            return False
        if not all(np.all(np.isfinite(v)) for v in self.aux.values()):
            return False
        mean, cov = self._moments()
        return bool(np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
                    and math.isfinite(self.det_cov()) and math.isfinite(self.last_ess))

    # -- summaries ----------------------------------------------------------
    def _moments(self):
        """Weighted mean and covariance, cached until particles or weights change."""
        if self._summary is None:
            w = self.weights
            mx, my = float(np.dot(w, self._xy[0])), float(np.dot(w, self._xy[1]))
            dx, dy = self._xy[0] - mx, self._xy[1] - my
            wdx = w * dx
            cxx, cxy, cyy = float(np.dot(wdx, dx)), float(np.dot(wdx, dy)), float(np.dot(w * dy, dy))
            self._summary = (np.array([mx, my]), np.array([[cxx, cxy], [cxy, cyy]]))
        return self._summary

    def mean(self):
        return self._moments()[0].copy()

    def covariance(self):
        return self._moments()[1].copy()

    def det_cov(self):
        c = self._moments()[1]
        return float(c[0, 0] * c[1, 1] - c[0, 1] * c[1, 0])

    def bimodality(self):
        """Sarle's bimodality coefficient (g^2 + 1) / k of the weighted cloud projected on
        its major axis (g skewness, k kurtosis): 1/3 for a Gaussian, 5/9 for a uniform
        distribution and for an exponential one, towards 1 for two separated modes. The
        tracker's localization test uses it (docs/tracker.md "Localization")."""
        mean, cov = self._moments()
        _, vectors = np.linalg.eigh(cov)
        axis = vectors[:, 1]
        u = axis[0] * (self._xy[0] - mean[0]) + axis[1] * (self._xy[1] - mean[1])
        w = self.weights
        u2 = u * u
        m2 = float(np.dot(w, u2))
        # a point: no second mode. Copies of one particle (resampled without roughening)
        # still spread by the round-off of the mean, ~1e-16 of the coordinates, into a
        # "cloud" of one value: g^2 = k = 1 there, a coefficient of 2.
        scale = 1.0 + float(np.max(np.abs(mean)))
        if not m2 > (1e-9 * scale) ** 2:
            return 1.0 / 3.0
        m3 = float(np.dot(w, u2 * u))
        m4 = float(np.dot(w, u2 * u2))
        return (m3 * m3 / m2 ** 3 + 1.0) / (m4 / m2 ** 2)
