"""The antenna's boresight error: an unknown heading offset common to a vehicle's pulses.

The pseudo-bearing likelihood (paper eq. (meas_func)) reads the antenna's
heading from the pose: Phi = atan2(p - u) - psi. Every error in psi that
persists over a pass moves every bearing by the same angle b, and no test on
the innovations can see it (the data stay consistent with a tag rotated about
the vehicle by b): a mount offset known to 10 deg, a compass biased by 4 deg,
a pose 0.25 s late at 40 deg/s of yaw (10 deg). docs/tracker.md "Boresight
error" measures what it does on the scenario suite.

Each tag's particles carry their own b (a static state of the particle filter),
drawn from a prior N(mu, s^2); the pulses then weigh b with the position. The
error is the vehicle's, so what one tag has learnt about it is shared, as a
random-effects model

    b_tag = b_vehicle + delta_tag,   delta_tag ~ N(0, tau^2),

(tau the part of the error that differs between tags: a pattern tilted with the
airframe, multipath). ``BoresightBelief`` keeps b_vehicle's Gaussian belief from
the tags that are localized (each contributes once, when it is localized: its
b's posterior divided by the prior it started from), and gives the prior of the
others: N(mu_v, s_v^2 + tau^2). A tag not localized yet keeps its particles;
its weights are multiplied by the ratio of the new prior to the old one
(``gaussian_log_ratio``), which replaces the prior under the data it has seen.
"""
from __future__ import annotations

import math

import numpy as np


def gaussian_log_ratio(b, new, old):
    """log N(b; new) - log N(b; old) per value; ``new``, ``old``: (mean, sd)."""
    (m1, s1), (m0, s0) = new, old
    return (math.log(s0 / s1) - 0.5 * ((b - m1) / s1) ** 2 + 0.5 * ((b - m0) / s0) ** 2)


def weighted_mean_var(values, weights):
    """(mean, variance) of per-particle values under normalised weights."""
    w = np.asarray(weights, dtype=float)
    v = np.asarray(values, dtype=float)
    mean = float(np.dot(w, v))
    return mean, max(float(np.dot(w, (v - mean) ** 2)), 0.0)


def likelihood_of_posterior(mean, var, prior_mean, prior_var):
    """The Gaussian likelihood (mean, var) a posterior N(mean, var) had under the
    prior N(prior_mean, prior_var) (Gaussian division), or None when the posterior
    is not at least twice as tight as the prior: the data said little about b,
    and the division of two nearly equal Gaussians is dominated by the particles'
    sampling noise (measured: a contribution of -68 deg +- 14 deg from a posterior
    of 5.9 deg sd under a 5 deg prior)."""
    precision = 1.0 / var - 1.0 / prior_var
    if not precision >= 1.0 / prior_var:
        return None
    return (mean / var - prior_mean / prior_var) / precision, 1.0 / precision


class BoresightBelief:
    """The vehicle's boresight error b_vehicle (rad), learnt from localized tags."""

    def __init__(self, prior_sd_rad, tag_sd_rad):
        if not (math.isfinite(prior_sd_rad) and prior_sd_rad > 0.0):
            raise ValueError(f"boresight prior sd must be > 0 rad, got {prior_sd_rad!r}")
        if not (math.isfinite(tag_sd_rad) and tag_sd_rad >= 0.0):
            raise ValueError(f"boresight tag sd must be >= 0 rad, got {tag_sd_rad!r}")
        self.prior_sd = float(prior_sd_rad)
        self.tag_sd = float(tag_sd_rad)
        self.contributions = {}       # tag -> (mean, var) of its likelihood of b_vehicle

    def vehicle(self):
        """(mean, sd) of b_vehicle: the prior N(0, prior_sd^2) times every contribution."""
        precision = 1.0 / self.prior_sd ** 2
        weighted = 0.0
        for mean, var in self.contributions.values():
            precision += 1.0 / var
            weighted += mean / var
        return weighted / precision, math.sqrt(1.0 / precision)

    def tag_prior(self):
        """(mean, sd) of a tag's b: b_vehicle's belief widened by tau. With no
        contribution yet it is N(0, prior_sd^2): the error one tag alone must learn."""
        if not self.contributions:
            return 0.0, self.prior_sd
        mean, sd = self.vehicle()
        return mean, math.sqrt(sd * sd + self.tag_sd ** 2)

    def contribute(self, tag, values, weights, started_from):
        """Tag ``tag`` is localized: its particles' b (``values``, ``weights``) drawn
        from ``started_from`` (mean, sd) become its contribution to b_vehicle (the
        likelihood of its own data, widened by tau: one tag sees b_vehicle + delta).
        Returns True if it said something about b."""
        mean, var = weighted_mean_var(values, weights)
        if not (math.isfinite(mean) and math.isfinite(var) and var > 0.0):
            return False
        lik = likelihood_of_posterior(mean, var, started_from[0], started_from[1] ** 2)
        if lik is None:
            return False
        self.contributions[int(tag)] = (lik[0], lik[1] + self.tag_sd ** 2)
        return True

    def forget(self, tag):
        self.contributions.pop(int(tag), None)

    def state(self):
        return {str(k): [m, v] for k, (m, v) in self.contributions.items()}

    def restore(self, state):
        self.contributions = {int(k): (float(m), float(v)) for k, (m, v) in (state or {}).items()
                              if math.isfinite(float(m)) and float(v) > 0.0}
