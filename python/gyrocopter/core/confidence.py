"""The one confidence level of every table, export and map: 95 % ellipses.

A tag estimate is a Gaussian summary (mean, 2x2 covariance P of x-y in ENU
metres; docs/architecture.md "Messages"). For a 2-D Gaussian the squared
Mahalanobis distance d^2 = e^T P^-1 e is chi-square with 2 degrees of
freedom, whose quantile has the closed form -2 ln(1 - p). The region
d^2 <= CHI2_2DOF_95 holds the tag with probability CONFIDENCE_LEVEL; its
semi-axes are sqrt(CHI2_2DOF_95 * lambda_i) for the eigenvalues lambda_i of P
(2.448 sigma, not the 2 sigma = 86 % drawn before).
"""
from __future__ import annotations

import math

import numpy as np

CONFIDENCE_LEVEL = 0.95


def chi2_2dof_quantile(p):
    """The chi-square quantile with 2 degrees of freedom at probability p: -2 ln(1 - p)."""
    return -2.0 * math.log(1.0 - p)


# at CONFIDENCE_LEVEL: -2 ln(0.05) = 5.991
CHI2_2DOF_95 = chi2_2dof_quantile(CONFIDENCE_LEVEL)
# at 99.9 %: -2 ln(0.001) = 13.816, above which a NEES is a confident miss (the bench)
CHI2_2DOF_999 = chi2_2dof_quantile(0.999)
# the same as a number of standard deviations along each principal axis
N_SIGMA_95 = math.sqrt(CHI2_2DOF_95)


def ellipse_axes(cov, n_sigma=N_SIGMA_95):
    """Semi-axes and orientation of the confidence ellipse of a 2x2 ENU covariance.

    ``cov`` is [xx, xy, yx, yy] or a 2x2 array (m^2). Returns
    (semi_major_m, semi_minor_m, orientation_rad): the semi-axes as
    core.ellipse.ellipse_semi_axes gives them at ``n_sigma`` (95 % by
    default), and the major axis as a heading (radians clockwise from north,
    the project's convention, core/frames.py) folded to [-pi/2, pi/2) since
    an axis has no sign. Raises ValueError for a non-finite covariance.
    """
    from .ellipse import ellipse_semi_axes     # core.ellipse takes its default from here

    c = np.asarray(cov, dtype=float).reshape(2, 2)
    if not np.all(np.isfinite(c)):
        raise ValueError(f"covariance must be finite, got {c.tolist()!r}")
    major, minor = ellipse_semi_axes(c, n_sigma)
    _, vecs = np.linalg.eigh(0.5 * (c + c.T))
    east, north = vecs[0, 1], vecs[1, 1]            # major axis (largest eigenvalue)
    heading = (math.atan2(east, north) + math.pi / 2) % math.pi - math.pi / 2
    return major, minor, heading


def grown_covariance(cov, sigma_q_m, age_s):
    """The covariance of an estimate ``age_s`` seconds old at the time it is shown:
    the tag's random walk (``sigma_q_m`` m per sqrt(s), paper eq. bayesian_predict)
    adds sigma_q^2 * age to each axis (docs/architecture.md "Uncertainty"). A
    negative age (shown before the estimate's time) grows nothing. Returns a 2x2
    array."""
    c = np.array(cov, dtype=float).reshape(2, 2)
    q = float(sigma_q_m)
    if not (math.isfinite(q) and q >= 0.0):
        raise ValueError(f"sigma_q_m must be finite and >= 0, got {sigma_q_m!r}")
    age = float(age_s)
    if not math.isfinite(age):
        raise ValueError(f"age_s must be finite, got {age_s!r}")
    if age > 0.0:
        c += (q * q * age) * np.eye(2)
    return c
