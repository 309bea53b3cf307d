"""Not hearing is information: the likelihood of a missed pulse, and the belief that moves away.

A tag emits a pulse every period. While the vehicle is where the tag's belief
says it would be heard, and no pulse of the tag comes, the belief is wrong
there (docs/tracker.md "Not hearing"). Per particle at horizontal distance d
from the vehicle, the probability that a pulse is heard is modelled as

    P_d(d) = p_max / (1 + exp((d - r) / w)),

a conservative link budget: near the vehicle, looking down at the collar from
the flight height, a pulse is heard with probability p_max < 1 (shadowing,
fading, a body over the collar), and beyond r (the half-detection range) the
probability falls off within a few w. The defaults (p_max 0.7, r 200 m,
w 30 m) lie below the detection rates the simulator gives in rough valleys
(0.9-1.0 within 200 m, docs/tracker.md), so a real tag is never pushed out
of where it is heard.

One silent period multiplies each particle's weight by 1 - P_d (Bayes). That
moves a belief only where the cloud is partly inside the heard region; a tight
cloud wholly under the vehicle keeps its relative weights. So the update also
weighs the hypothesis "the belief is wrong, the tag is anywhere in the area",
with prior probability ``wrong_prior`` per silent period. Its posterior is

    pi = e (1 - pbar_u) / (e (1 - pbar_u) + (1 - e)(1 - pbar)),

pbar the probability the belief gave to hearing the pulse, pbar_u the same for
a tag uniform over the area. The excess pi - e is the share of particles
re-drawn from the area outside the heard region: the belief leaves where it
was not heard, in proportion to how sure it was that it would be.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core import validate as checks


@dataclass(frozen=True)
class SilenceModel:
    """Missed-detection model (module docstring). ``period_s``: how often the
    tag pulses (one silence update per period at most); ``delay_s``: how long
    after a pose its pulses may still arrive (detector latency); a tag is
    silent at a pose when no pulse of it came within ``window_periods``
    periods before."""
    p_max: float = 0.7
    range_m: float = 200.0
    width_m: float = 30.0
    period_s: float = 1.0
    delay_s: float = 2.0
    window_periods: float = 1.5
    wrong_prior: float = 0.01

    def __post_init__(self):
        p = checks.finite("silence p_max", self.p_max)
        if not 0.0 < p < 1.0:
            raise ValueError(f"silence p_max must be in (0, 1), got {self.p_max!r}")
        checks.positive("silence range_m", self.range_m)
        checks.positive("silence width_m", self.width_m)
        checks.positive("silence period_s", self.period_s)
        checks.non_negative("silence delay_s", self.delay_s)
        checks.positive("silence window_periods", self.window_periods)
        e = checks.finite("silence wrong_prior", self.wrong_prior)
        if not 0.0 <= e < 1.0:
            raise ValueError(f"silence wrong_prior must be in [0, 1), got {self.wrong_prior!r}")

    def detection_probability(self, distance_m):
        """P_d(d) per particle (module docstring)."""
        z = (np.asarray(distance_m, dtype=float) - self.range_m) / self.width_m
        return self.p_max / (1.0 + np.exp(np.minimum(z, 700.0)))

    def uniform_detection_probability(self, area):
        """pbar_u: P_d averaged over a tag uniform in ``area`` (xmin, xmax, ymin,
        ymax), for a vehicle inside it: p_max times the share of the area within
        r (the logistic's mean area is pi r^2 (1 + pi^2 w^2 / (3 r^2)))."""
        xmin, xmax, ymin, ymax = area
        heard = math.pi * (self.range_m ** 2 + (math.pi * self.width_m) ** 2 / 3.0)
        return self.p_max * min(1.0, heard / ((xmax - xmin) * (ymax - ymin)))

    def wrong_share(self, p_belief, p_uniform):
        """pi - e: the share of the belief re-drawn elsewhere after one silent
        period (module docstring), 0 when the silence says nothing against it."""
        e = self.wrong_prior
        if e <= 0.0:
            return 0.0
        elsewhere = e * (1.0 - p_uniform)
        pi = elsewhere / (elsewhere + (1.0 - e) * (1.0 - p_belief))
        return max(0.0, pi - e)


def draw_outside_heard(n, area, model, x, y, rng, max_rounds=50):
    """``n`` particles uniform over ``area`` thinned by 1 - P_d about (x, y):
    where a tag would lie if it is not where the belief was (rejection sampling;
    after ``max_rounds`` the remaining draws are taken unthinned)."""
    xmin, xmax, ymin, ymax = area
    out = np.empty((0, 2))
    for _ in range(max_rounds):
        if len(out) >= n:
            break
        k = max(2 * (n - len(out)), 16)
        cand = np.column_stack([rng.uniform(xmin, xmax, k), rng.uniform(ymin, ymax, k)])
        keep = rng.random(k) >= model.detection_probability(np.hypot(cand[:, 0] - x, cand[:, 1] - y))
        out = np.vstack([out, cand[keep]])
    if len(out) < n:
        k = n - len(out)
        out = np.vstack([out, np.column_stack([rng.uniform(xmin, xmax, k),
                                               rng.uniform(ymin, ymax, k)])])
    return out[:n]
