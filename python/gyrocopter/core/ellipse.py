"""Covariance ellipses of the x-y tag estimates: outline and semi-axes.

One definition for every map, GeoJSON/KML export and table. For an
estimate's 2x2 covariance C the n-sigma ellipse is {p : p^T C^-1 p = n^2};
with two degrees of freedom it holds 1 - exp(-n^2 / 2) of the probability.
The default is the project's one confidence level, 95 % (n = 2.448,
core.confidence.N_SIGMA_95; the 2 sigma drawn before held only 86 %). The
outline is counter-clockwise in ENU (east, north), which is also
counter-clockwise in (lon, lat): RFC 7946 wants exterior rings that way.
"""
from __future__ import annotations

import numpy as np

from .confidence import N_SIGMA_95

# every map, export and table draws this ellipse (core/confidence.py)
DEFAULT_N_SIGMA = N_SIGMA_95


def _eig(cov):
    c = np.asarray(cov, dtype=float).reshape(2, 2)
    vals, vecs = np.linalg.eigh(0.5 * (c + c.T))
    return np.clip(vals, 0.0, None), vecs


def covariance_ellipse(cov, n_sigma=DEFAULT_N_SIGMA, n_points=72, closed=False):
    """(2, n) outline of the n-sigma ellipse of a 2x2 covariance about 0,
    counter-clockwise; n_points distinct points, and with ``closed`` the
    first repeated at the end (n = n_points + 1) for drawing and rings."""
    vals, vecs = _eig(cov)
    a = np.linspace(0.0, 2.0 * np.pi, n_points, endpoint=False)
    circle = np.vstack([np.cos(a), np.sin(a)])
    out = vecs @ (n_sigma * np.sqrt(vals)[:, None] * circle)
    # eigh may return a reflection (det -1), which would turn the ring clockwise
    if np.linalg.det(vecs) < 0:
        out = out[:, ::-1]
    if closed:
        out = np.hstack([out, out[:, :1]])
    return out


def ellipse_semi_axes(cov, n_sigma=DEFAULT_N_SIGMA):
    """(semi-major, semi-minor) of the n-sigma ellipse, in the covariance's
    length unit (metres for the estimates)."""
    vals, _ = _eig(cov)
    return float(n_sigma * np.sqrt(vals[-1])), float(n_sigma * np.sqrt(vals[0]))
