"""Does the model explain the data? Predictive scores, the noise scale they imply, a test.

The offset filter (measurement_models.OffsetInnovations) predicts each pulse's
RSSI before it sees it: under particle i the innovation e_i = z - b_i - G(Phi_i)
is N(0, s) (with a small outlier component). If the model is right, the
probability integral transform of the observation under the whole particle
mixture,

    u = sum_i w_i F(e_i / sqrt(s)),    F the innovation's CDF,

is uniform on (0, 1), and q = Phi^-1(u) is a standard normal score, independent
from pulse to pulse (the predictive of each pulse conditions on every earlier
one). Two things follow (docs/tracker.md "Consistency"):

* **Noise scale.** When the terrain loss changes faster than the offset's
  random walk allows (rough hills: ~4 dB per sqrt(s) between pulses, against
  the 1.3 the default drift expects), the innovations are wider than s and the
  scores' mean square over the last pulses estimates by how much. The filter
  then widens s by that factor lambda >= 1 (``NoiseScale``): the likelihood is
  tempered, so terrain jumps cannot pass as bearings and the cloud stays as
  wide as the data allow. Where the model holds (paper_sim) lambda stays near 1.
* **Consistency test.** The sum of the last n squared scores, computed with
  the lambda in use, is chi-square with n degrees of freedom if the (widened)
  model holds. ``ConsistencyTest`` rejects above its 1 - alpha point; a tag
  that meets the localization threshold while the test rejects is reported
  ``suspect``, never LOCALIZED (estimation/tracker.py).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np
from scipy.special import ndtr, ndtri
from scipy.stats import chi2

SCORE_CLIP = 1e-9  # u in [1e-9, 1 - 1e-9]: |q| <= 6, one wild pulse cannot dominate


def predictive_normal_score(innovation, s, weights, outlier_prob=0.0, outlier_scale=5.0):
    """Phi^-1 of the predictive CDF of one observation under a particle mixture.

    ``innovation``: observation minus each particle's prediction (N,);
    ``s``: innovation variance (scalar, or one per particle); ``weights``: normalised particle
    weights before the update; the innovation's law is (1 - eps) N(0, s) +
    eps N(0, k^2 s) as in measurement_models.robust_gaussian_loglik.
    """
    z = np.asarray(innovation, dtype=float) / np.sqrt(s)
    cdf = ndtr(z)
    if outlier_prob > 0.0:
        cdf = (1.0 - outlier_prob) * cdf + outlier_prob * ndtr(z / outlier_scale)
    u = float(np.dot(weights, cdf))
    return float(ndtri(min(max(u, SCORE_CLIP), 1.0 - SCORE_CLIP)))


class ScoreWindow:
    """The squares of the last ``window`` normal scores (push / state / restore)."""

    def __init__(self, window):
        self.window = int(window)
        self.scores2 = deque(maxlen=self.window)

    def push(self, score):
        self.scores2.append(score * score)

    def state(self):
        return tuple(self.scores2)

    def restore(self, state):
        self.scores2 = deque(state, maxlen=self.window)


class NoiseScale(ScoreWindow):
    """lambda: how much wider the innovations are than the model's s: the mean
    square of the last ``window`` normal scores taken at lambda = 1, with
    ``prior_scores`` pseudo-scores of 1 (so the first wild pulses widen s at
    once, and a few calm ones cannot sharpen it), clipped to [1, max_scale]."""

    def __init__(self, window=30, max_scale=25.0, prior_scores=3.0):
        if window < 2 or prior_scores < 0 or max_scale < 1.0:
            raise ValueError("NoiseScale: window >= 2, prior_scores >= 0, max_scale >= 1")
        super().__init__(window)
        self.max_scale = float(max_scale)
        self.prior_scores = float(prior_scores)

    @property
    def value(self):
        total = self.prior_scores + sum(self.scores2)
        n = self.prior_scores + len(self.scores2)
        return 1.0 if n <= 0 else min(max(total / n, 1.0), self.max_scale)


class ConsistencyTest(ScoreWindow):
    """Chi-square test on the sum of the last ``window`` squared normal scores."""

    def __init__(self, window=20, alpha=0.01):
        if window < 2 or not 0.0 < alpha < 1.0:
            raise ValueError("ConsistencyTest: window >= 2 and alpha in (0, 1)")
        super().__init__(window)
        self.alpha = float(alpha)
        self._limit = {}

    def limit(self, n):
        """The chi-square(n) 1 - alpha point."""
        if n not in self._limit:
            self._limit[n] = float(chi2.ppf(1.0 - self.alpha, n))
        return self._limit[n]

    @property
    def statistic(self):
        """(sum of squared scores, their number)."""
        return float(sum(self.scores2)), len(self.scores2)

    @property
    def consistent(self):
        """True while fewer than half a window of scores is in, or the sum is below the limit."""
        total, n = self.statistic
        if n < self.window // 2:
            return True
        return total <= self.limit(n)

    @property
    def verdict(self):
        """True (the last full window passes), False (the scores in so far already
        exceed the limit of a full window: no later pulse can lower the sum of these)
        or None (fewer than a window in, not yet rejected): a tag is localized only
        on a tested model (estimation/tracker.py)."""
        total, n = self.statistic
        if total > self.limit(self.window) or (n >= self.window // 2 and total > self.limit(n)):
            return False
        return True if n >= self.window else None
