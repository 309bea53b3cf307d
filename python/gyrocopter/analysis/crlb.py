"""Cramer-Rao lower bound for the rotation-speed study (paper section
"Deriving the Optimal Rotation Speed").

Setup (paper): a stationary source at the origin; the vehicle circles it at
radius r = 50 m with angular speed V_r = 3.6 deg/s while self-rotating;
one RSSI sample every Delta t = 1 s; windows of m = 2 samples, i.e. one
finite difference per window (paper eq. diff_norm_eqn); 2-D state
x = [p_x, p_y]; F = I; sigma = 4 dB.

The bound is the inverse of the Fisher information matrix (FIM), built with
the recursion of the paper, J_t = F^-T J_{t-1} F^-1 + H_t^T R_t^-1 H_t,
which for F = I is a running sum. H_t is the Jacobian of the differenced
gain with respect to the source position (paper eq. jacobian_h):

    H_t = d/dp [G_r(Phi_t) - G_r(Phi_{t-1})] = a_t - a_{t-1},
    a_k = dG_r/dPhi(Phi_k) * dPhi_k/dp,
    dPhi/dp_x = (p_y - u_y) / rho^2,  dPhi/dp_y = -(p_x - u_x) / rho^2,

from Phi = atan2(p_x - u_x, p_y - u_y) - theta (chain rule; rho the range).

Two ways of counting the information of the differences are computed:

``paper`` (default)
    Every rolling window is one measurement with the tridiagonal covariance
    of paper eq. (norm_likelihood) (2 sigma^2 on the diagonal, -sigma^2 off
    it) and windows are added as if independent -- the recursion as the
    paper writes it, and exactly the likelihood product the rolling-window
    particle filter forms. Consecutive windows share samples, so this is not
    the true information of the data; it is the information the filter
    *uses*, and it is what makes the rotation speed matter.

``exact``
    The true FIM of all consecutive differences, with the correlation
    between windows that share a sample (-sigma^2). Differencing a sequence
    loses exactly one direction, the common offset, so per unbroken run of
    samples the FIM is (1/sigma^2) * sum_k (a_k - mean a)(a_k - mean a)^T
    (the projection D^T (D D^T)^-1 D = I - 11^T/n). It does not depend on m,
    and it hardly depends on the rotation speed once the pattern is swept.
    It assumes the offset (transmit power - path loss + shadowing) stays
    constant for the whole run, which is what differencing was meant not to
    assume; it is the optimistic limit.

``offset_walk``
    The exact FIM when the offset drifts as a random walk of
    ``offset_drift_db`` dB per sqrt(s) -- the model of the tracker's default
    ``pseudo_bearing`` formulation (estimation/measurement_models.py,
    OffsetInnovations, default 0.5 dB/sqrt(s)). The differences then have
    covariance sigma^2 D D^T + q^2 dt I (tridiagonal), whitened by its LDL^T
    factorisation sample by sample. q = 0 is ``exact``; q -> infinity leaves
    nothing.

Deep pattern nulls: the dB gradient of a null grows like 8.7/|Phi - Phi_null|
dB/rad, so an ideal pattern (-120 dB nulls) puts almost all the "information"
in the few samples taken a fraction of a degree from a null -- where the
received power is far below the noise and no RSSI would be measured at all.
The bound then only says how deep the null is. Samples whose gain is more
than ``null_floor_db`` below the pattern's peak are therefore handled
explicitly (``null_handling``): ``missing`` (default) drops them as
undetected pulses (a difference needs both its samples; a run of samples
is broken), ``clip`` clamps the gain at the floor (zero gradient there),
``none`` keeps the raw pattern (degenerate for deep nulls).

Steady state and the start phase: with exactly periodic sampling, a rotation
per sample of 360 p/q degrees revisits only q relative bearings for ever
(90 deg: four), and the bound at such speeds depends on where the pattern
happens to be sampled -- spikes in the curve that any timing jitter removes.
The steady-state curve therefore averages the information over ``n_phases``
start bearings spread over the circle by a golden-ratio sequence (the
expected FIM for a random start), measured over one orbit (360 / V_r
samples, so the line-of-sight directions average out) and scaled to
``n_steady`` samples: J = n_steady * (mean information per sample). With F = I and no process noise J grows
linearly, so det(CRLB) falls like 1/n^2; only comparisons at the same n mean
anything. ``n_phases = 1`` gives the literal single trajectory of n_steady
samples (the paper's "after 100,000 time steps").

The antenna data used by default is the H antenna of
AdelaideAuto-IDLab/ConservationBots, MIT, (c) 2023 Fei Chen.
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

import numpy as np

from ..core.antenna import AntennaPattern
from ..core.frames import heading_to_unit, relative_bearing
from ..core.paths import DEFAULT_PATTERN, data_path
from ..core.validate import non_negative, positive

DIFFERENCING = ("paper", "exact", "offset_walk")
NULL_HANDLING = ("missing", "clip", "none")
ROTATION_FRAMES = ("line_of_sight", "inertial")


@dataclass
class CrlbSetup:
    """The paper's CRLB scenario; every field can be changed.

    ``rotation_frame``: ``line_of_sight`` (default) measures the rotation per
    sample as the change of the relative bearing Phi between samples, the
    paper's x-axis ("the change in relative bearing over a measurement
    sampling period"); ``inertial`` measures the yaw rate against north, so
    the relative bearing changes by (V_r - zeta) per second.
    """
    radius_m: float = 50.0
    orbit_rate_deg_s: float = 3.6
    sample_period_s: float = 1.0
    sigma_db: float = 4.0
    m: int = 2
    differencing: str = "paper"
    null_handling: str = "missing"
    null_floor_db: float = 30.0
    rotation_frame: str = "line_of_sight"
    offset_drift_db: float = 0.5       # offset_walk: dB per sqrt(s)
    initial_bearing_deg: float = 0.0   # relative bearing Phi at t = 0
    n_phases: int = 360                # start bearings averaged in the steady state
    source_xy: tuple = field(default=(0.0, 0.0))

    def validate(self):
        positive("radius_m", self.radius_m)
        positive("sample_period_s", self.sample_period_s)
        positive("sigma_db", self.sigma_db)
        if int(self.m) != self.m or self.m < 2:
            raise ValueError(f"m (samples per window) must be an integer >= 2, got {self.m}")
        if self.differencing not in DIFFERENCING:
            raise ValueError(f"differencing must be one of {DIFFERENCING}, got {self.differencing!r}")
        if self.null_handling not in NULL_HANDLING:
            raise ValueError(f"null_handling must be one of {NULL_HANDLING}, got {self.null_handling!r}")
        if self.null_handling != "none":
            positive("null_floor_db (dB below the peak)", self.null_floor_db)
        if int(self.n_phases) != self.n_phases or self.n_phases < 1:
            raise ValueError(f"n_phases must be an integer >= 1, got {self.n_phases}")
        non_negative("offset_drift_db", self.offset_drift_db)
        if self.rotation_frame not in ROTATION_FRAMES:
            raise ValueError(f"rotation_frame must be one of {ROTATION_FRAMES}, got {self.rotation_frame!r}")
        return self

    def to_dict(self):
        d = asdict(self)
        d["source_xy"] = list(self.source_xy)
        return d


# --- geometry ------------------------------------------------------------

def orbit_track(setup, rotation_deg_per_sample, n_samples, initial_bearings_deg=None):
    """Vehicle positions and headings at the sample times, for one or more
    start bearings.

    The vehicle starts north of the source and circles it clockwise at V_r;
    the heading is set so that the relative bearing starts at each of
    ``initial_bearings_deg`` (default: the setup's) and then changes per
    sample as ``rotation_frame`` says. Returns (ux, uy, heading), each of
    shape (K, n) for K start bearings; metres and radians (heading
    clockwise from north, the project's convention).
    """
    if initial_bearings_deg is None:
        initial_bearings_deg = [setup.initial_bearing_deg]
    phi0 = np.radians(np.atleast_1d(np.asarray(initial_bearings_deg, float)))[:, None]
    k = np.arange(n_samples, dtype=float)[None, :]
    sx, sy = setup.source_xy
    alpha = np.radians(setup.orbit_rate_deg_s) * setup.sample_period_s * k
    # alpha is the compass bearing of the vehicle seen from the source
    east, north = np.moveaxis(heading_to_unit(alpha), -1, 0)
    ux = np.broadcast_to(sx + setup.radius_m * east, (phi0.shape[0], n_samples))
    uy = np.broadcast_to(sy + setup.radius_m * north, (phi0.shape[0], n_samples))
    bearing_to_source = alpha + np.pi                    # compass bearing from the vehicle
    step = np.radians(rotation_deg_per_sample)
    if setup.rotation_frame == "line_of_sight":
        # Phi_k = Phi_0 - step * k: the vehicle turns `step` clockwise
        # relative to the line of sight every sample.
        heading = bearing_to_source - phi0 + step * k
    else:
        heading = np.pi - phi0 + step * k                # Phi_0 at alpha = 0
    return ux, uy, heading


def bearing_and_gradient(ux, uy, heading, source_xy):
    """Phi and dPhi/dp (..., 2) by the chain rule through
    Phi = atan2(p_x - u_x, p_y - u_y) - theta."""
    dx = source_xy[0] - ux
    dy = source_xy[1] - uy
    rho2 = dx * dx + dy * dy
    phi = relative_bearing(source_xy[0], source_xy[1], ux, uy, heading)
    dphi_dp = np.stack([dy / rho2, -dx / rho2], axis=-1)
    return phi, dphi_dp


def gain_samples(pattern, setup, phi):
    """Gains the receiver can measure, their dB/rad slopes and a validity mask
    after the explicit null handling (module docstring)."""
    gain = pattern.gain_db(phi)
    slope = pattern.dgain_db(phi)
    valid = np.ones(gain.shape, dtype=bool)
    if setup.null_handling != "none":
        floor = pattern.max_gain_db - setup.null_floor_db
        below = gain < floor
        if setup.null_handling == "missing":
            valid = ~below
        else:  # clip: G_eff = max(G, floor), flat (no information) below it
            gain = np.where(below, floor, gain)
            slope = np.where(below, 0.0, slope)
    return gain, slope, valid


def gain_gradients(pattern, setup, rotation_deg_per_sample, n_samples,
                   initial_bearings_deg=None):
    """a_k = dG_r(Phi_k)/dp, shape (K, n, 2), and the detected-sample mask (K, n)."""
    ux, uy, heading = orbit_track(setup, rotation_deg_per_sample, n_samples,
                                  initial_bearings_deg)
    phi, dphi_dp = bearing_and_gradient(ux, uy, heading, setup.source_xy)
    _, slope, valid = gain_samples(pattern, setup, phi)
    a = slope[..., None] * dphi_dp
    a[~valid] = 0.0
    return a, valid


# --- information -------------------------------------------------------------

def difference_covariance(m, sigma_db):
    """Covariance of the m-1 differences of one window, paper eq.
    (norm_likelihood): 2 sigma^2 on the diagonal, -sigma^2 next to it."""
    n = m - 1
    cov = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    return sigma_db ** 2 * cov


def paper_information_increments(a, valid, m, sigma_db):
    """H_t^T R^-1 H_t for every rolling window of m samples ending at t,
    windows counted as independent (the paper's recursion).

    H_t's rows are a_k - a_{k-1}, k = t-m+2..t (paper eq. jacobian_h); a
    window with an undetected sample carries no information. a: (K, n, 2),
    valid: (K, n). Returns (K, n, 2, 2), zero where no window ends.
    """
    kk, n, _ = a.shape
    out = np.zeros((kk, n, 2, 2))
    if n < m:
        return out
    d = a[:, 1:] - a[:, :-1]                              # one row of H per difference
    rinv = np.linalg.inv(difference_covariance(m, sigma_db))
    idx = np.arange(n - m + 1)[:, None] + np.arange(m - 1)[None, :]
    h = d[:, idx]                                         # (K, windows, m-1, 2)
    info = np.einsum("kwia,ij,kwjb->kwab", h, rinv, h)
    csum = np.concatenate([np.zeros((kk, 1), np.int64),
                           np.cumsum(valid, axis=1, dtype=np.int64)], axis=1)
    window_ok = (csum[:, m:] - csum[:, :-m]) == m
    info[~window_ok] = 0.0
    out[:, m - 1:] = info
    return out


def _run_cumsum(x, new_run):
    """Cumulative sum along axis 0 that restarts wherever new_run is True."""
    c = np.cumsum(x, axis=0)
    before = np.concatenate([np.zeros((1,) + x.shape[1:]), c[:-1]])
    run = np.cumsum(new_run) - 1
    return c - before[np.flatnonzero(new_run)][run]


def exact_cumulative_information(a, valid, sigma_db):
    """True FIM of all consecutive differences of samples 0..t, for every t.

    Per unbroken run of detected samples the differences lose only the common
    offset: J = (1/sigma^2) sum_k (a_k - mean)(a_k - mean)^T; runs separated
    by an undetected sample are independent and add. a: (K, n, 2), valid:
    (K, n); each of the K trajectories is separate. Returns (K, n, 2, 2).
    """
    kk, n, _ = a.shape
    a_flat = (a * valid[..., None]).reshape(kk * n, 2)
    v_flat = valid.reshape(kk * n)
    new_run = np.ones(kk * n, dtype=bool)
    new_run[1:] = ~v_flat[:-1] | ~v_flat[1:]
    new_run[::n] = True                                   # trajectories never join
    cnt = _run_cumsum(v_flat.astype(float), new_run)
    s1 = _run_cumsum(a_flat, new_run)
    s2 = _run_cumsum(np.einsum("ka,kb->kab", a_flat, a_flat), new_run)
    mean_part = np.einsum("ka,kb->kab", s1, s1) / np.maximum(cnt, 1.0)[:, None, None]
    run_info = ((s2 - mean_part) / sigma_db ** 2).reshape(kk, n, 2, 2)
    last_of_run = np.ones(kk * n, dtype=bool)
    last_of_run[:-1] = new_run[1:]
    last_of_run = last_of_run.reshape(kk, n)
    completed = np.where(last_of_run[..., None, None], run_info, 0.0)
    completed_before = np.cumsum(completed, axis=1) - completed
    return completed_before + run_info


def offset_walk_cumulative_information(a, valid, sigma_db, drift_db_per_sqrt_s, dt):
    """Exact FIM of consecutive differences when the offset random-walks.

    y_j = z_{j+1} - z_j = (g_{j+1} - g_j) + nu_j + (w_{j+1} - w_j): covariance
    C = sigma^2 D D^T + q^2 dt I, tridiagonal with alpha = 2 sigma^2 + q^2 dt
    on the diagonal and beta = -sigma^2 beside it. With C = L D L^T (L unit
    lower bidiagonal: l_j = beta / d_{j-1}, d_j = alpha - beta l_j) the
    whitened Jacobian rows b_j = h_j - l_j b_{j-1} add b_j b_j^T / d_j; the
    factor of a leading block is the leading part of the factor, so the sum
    up to j is the FIM of the first j differences. A missing sample breaks
    the run (restart with a diffuse offset). Returns (K, n, 2, 2).
    """
    kk, n, _ = a.shape
    h = a[:, 1:] - a[:, :-1]
    ok = valid[:, 1:] & valid[:, :-1]
    alpha = 2.0 * sigma_db ** 2 + drift_db_per_sqrt_s ** 2 * dt
    beta = -sigma_db ** 2
    out = np.zeros((kk, n, 2, 2))
    fim = np.zeros((kk, 2, 2))
    d = np.full(kk, alpha)
    b = np.zeros((kk, 2))
    prev_ok = np.zeros(kk, dtype=bool)
    for j in range(n - 1):
        l = np.where(prev_ok, beta / d, 0.0)
        dj = alpha - beta * l
        bj = h[:, j] - l[:, None] * b
        okj = ok[:, j]
        fim = fim + np.where(okj[:, None, None],
                             np.einsum("ka,kb->kab", bj, bj) / dj[:, None, None], 0.0)
        out[:, j + 1] = fim
        d = np.where(okj, dj, alpha)
        b = np.where(okj[:, None], bj, 0.0)
        prev_ok = okj
    return out


def _cumulative(a, valid, setup):
    """Cumulative FIM (K, n, 2, 2) of the setup's differencing."""
    if setup.differencing == "paper":
        return np.cumsum(paper_information_increments(a, valid, setup.m, setup.sigma_db), axis=1)
    if setup.differencing == "exact":
        return exact_cumulative_information(a, valid, setup.sigma_db)
    return offset_walk_cumulative_information(a, valid, setup.sigma_db, setup.offset_drift_db,
                                              setup.sample_period_s)


def cumulative_information(pattern, setup, rotation_deg_per_sample, n_samples):
    """J_t for t = 0..n-1 along the setup's single trajectory (F = I, no
    prior: J_{-1} = 0). Shape (n, 2, 2)."""
    setup.validate()
    a, valid = gain_gradients(pattern, setup, rotation_deg_per_sample, n_samples)
    return _cumulative(a, valid, setup)[0]


def det_crlb(fim, rel_tol=1e-12):
    """det(J^-1) = 1/det(J) of 2x2 FIMs (any leading shape); inf where J is
    singular (no information in some direction: no finite bound)."""
    fim = np.asarray(fim, dtype=float)
    det = fim[..., 0, 0] * fim[..., 1, 1] - fim[..., 0, 1] * fim[..., 1, 0]
    scale = np.abs(fim[..., 0, 0] * fim[..., 1, 1])
    singular = (det <= rel_tol * scale) | (det <= 0)
    return np.where(singular, np.inf, 1.0 / np.where(singular, 1.0, det))


# --- the study -------------------------------------------------------------

def det_crlb_over_time(pattern, setup, rotation_deg_per_s, n_samples):
    """det(CRLB) after each sample for one rotation speed (deg/s), along the
    trajectory that starts at the setup's initial bearing."""
    per_sample = rotation_deg_per_s * setup.sample_period_s
    return det_crlb(cumulative_information(pattern, setup, per_sample, n_samples))


def samples_per_orbit(setup):
    """Samples in one full orbit (at least 100 if the vehicle does not orbit)."""
    per_sample = abs(setup.orbit_rate_deg_s) * setup.sample_period_s
    if per_sample <= 0:
        return 100
    return max(setup.m + 1, int(np.ceil(360.0 / per_sample)))


GOLDEN_FRACTION = (np.sqrt(5.0) - 1.0) / 2.0


def start_bearings(setup):
    """The n_phases start bearings (deg) from the setup's: a golden-ratio
    (Weyl) sequence, not an even grid. At a resonant rotation (360 p/q deg
    per sample) each trajectory sees only q bearings; an even 1-deg grid of
    starts would put them all back on the same 1-deg grid, while the Weyl
    sequence spreads the q * n_phases bearings over the circle."""
    k = np.arange(setup.n_phases)
    return setup.initial_bearing_deg + 360.0 * np.mod(k * GOLDEN_FRACTION, 1.0)


def mean_information_per_sample(pattern, setup, rotation_deg_per_sample, n_samples=None):
    """Average FIM contributed per sample, over the setup's start bearings
    and n_samples (default one orbit) per start."""
    setup.validate()
    n = samples_per_orbit(setup) if n_samples is None else int(n_samples)
    a, valid = gain_gradients(pattern, setup, rotation_deg_per_sample, n, start_bearings(setup))
    if setup.differencing == "paper":
        total = paper_information_increments(a, valid, setup.m, setup.sigma_db).sum(axis=(0, 1))
        per_trajectory = n - setup.m + 1                 # windows per trajectory
    else:
        total = _cumulative(a, valid, setup)[:, -1].sum(axis=0)
        per_trajectory = n - 1                            # differences per trajectory
    return total / (setup.n_phases * per_trajectory)


def steady_state_det_crlb(pattern, setup, rotation_deg_per_sample, n_steady=100_000):
    """det(CRLB) after n_steady samples (the paper uses 100,000 steps): the
    literal trajectory if n_phases == 1, else n_steady times the
    phase-averaged information per sample (module docstring)."""
    if setup.n_phases == 1:
        rate = mean_information_per_sample(pattern, setup, rotation_deg_per_sample, n_steady)
    else:
        rate = mean_information_per_sample(pattern, setup, rotation_deg_per_sample)
    return float(det_crlb(n_steady * rate))


def rotation_sweep(pattern, setup, degrees_per_sample, n_steady=100_000, progress=None):
    """Steady-state det(CRLB) for each rotation per sample."""
    out = np.empty(len(degrees_per_sample))
    for i, deg in enumerate(degrees_per_sample):
        out[i] = steady_state_det_crlb(pattern, setup, float(deg), n_steady)
        if progress is not None:
            progress(1)
    return out


def dual_antenna_information_per_sample(pattern, setup, n_samples=None):
    """The dual-antenna (PAOA) baseline's average FIM per sample.

    One difference per sample, directional minus omni at the same instant:
    H_t = a_t (the omni gain has no gradient), R = 2 sigma^2 (the noise of
    two receivers) and samples are independent. The vehicle does not need to
    rotate: its heading is fixed against north, so the relative bearing
    drifts with the orbit (V_r per second). An undetected directional sample
    (null handling) gives no measurement.
    """
    setup.validate()
    n = samples_per_orbit(setup) if n_samples is None else int(n_samples)
    fixed = CrlbSetup(**{**setup.to_dict(), "rotation_frame": "inertial",
                         "source_xy": tuple(setup.source_xy)})
    a, valid = gain_gradients(pattern, fixed, 0.0, n, start_bearings(setup))
    a = a * valid[..., None]
    total = np.einsum("kna,knb->ab", a, a) / (2.0 * setup.sigma_db ** 2)
    return total / (setup.n_phases * n)


def dual_antenna_det_crlb(pattern, setup, n_steady=100_000):
    """det(CRLB) of the dual-antenna baseline after n_steady samples."""
    if setup.n_phases == 1:
        rate = dual_antenna_information_per_sample(pattern, setup, n_steady)
    else:
        rate = dual_antenna_information_per_sample(pattern, setup)
    return float(det_crlb(n_steady * rate))


def optimum(degrees, curve):
    """(rotation per sample, det) at the sweep's minimum, refined by a
    parabola in log det through the neighbours."""
    degrees = np.asarray(degrees, float)
    curve = np.asarray(curve, float)
    finite = np.isfinite(curve)
    if not finite.any():
        raise ValueError("det(CRLB) is infinite at every rotation speed: no information")
    i = int(np.argmin(np.where(finite, curve, np.inf)))
    if 0 < i < len(curve) - 1 and np.all(np.isfinite(curve[i - 1:i + 2])):
        y0, y1, y2 = np.log(curve[i - 1:i + 2])
        denom = y0 - 2.0 * y1 + y2
        if denom > 0:
            shift = 0.5 * (y0 - y2) / denom
            step = degrees[i + 1] - degrees[i]
            return float(degrees[i] + shift * step), float(np.exp(y1 - 0.25 * (y0 - y2) * shift))
    return float(degrees[i]), float(curve[i])


def crossings(degrees, curve, level):
    """Rotations per sample where the curve crosses `level` (log-linear
    interpolation), as (deg, direction): -1 going below it, +1 above."""
    degrees = np.asarray(degrees, float)
    with np.errstate(divide="ignore"):
        ly = np.log(np.asarray(curve, float)) - np.log(level)
    out = []
    for i in range(len(degrees) - 1):
        a, b = ly[i], ly[i + 1]
        if (a > 0) == (b > 0):
            continue
        if np.isfinite(a) and np.isfinite(b):
            x = degrees[i] + (degrees[i + 1] - degrees[i]) * a / (a - b)
        else:
            x = degrees[i + 1] if not np.isfinite(a) else degrees[i]
        out.append((float(x), -1 if b <= 0 else 1))
    return out


def mirror_symmetric(pattern, tol_db=0.1):
    """True if G(Phi) == G(-Phi) within tol_db at 95% of the bearings (the
    rest: table resolution inside deep nulls). Then rotating x per sample
    and 360 - x (= -x, the other way round) give the same bound."""
    phi = np.linspace(0.0, np.pi, 1801)
    asym = np.abs(pattern.gain_db(phi) - pattern.gain_db(-phi))
    return bool(np.percentile(asym, 95) <= tol_db)


def near_optimum_range(degrees, curve, opt_deg, opt_det, tolerance=0.10):
    """[lo, hi]: the contiguous sweep interval around the optimum whose
    det(CRLB) is within `tolerance` (10%) of the optimum's."""
    degrees = np.asarray(degrees, float)
    ok = np.asarray(curve, float) <= (1.0 + tolerance) * opt_det
    i = int(np.argmin(np.abs(degrees - opt_deg)))
    if not ok[i]:
        return [opt_deg, opt_deg]
    lo = hi = i
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(ok) - 1 and ok[hi + 1]:
        hi += 1
    return [float(degrees[lo]), float(degrees[hi])]


def dual_crossing(degrees, curve, dual_det):
    """Lowest rotation per sample above which gyration beats the dual-antenna
    bound (the first downward crossing); None if it never does."""
    for x, direction in crossings(degrees, curve, dual_det):
        if direction < 0:
            return x
    return None


def pattern_source(spec):
    """The file a pattern spec resolves to (as AntennaPattern.load does), or
    the analytic pattern's name."""
    if spec is None or spec in ("", "default"):
        return DEFAULT_PATTERN
    if spec in ("omni", "cardioid"):
        return spec
    bundled = data_path("antenna", f"{spec}.csv")
    return bundled if os.path.isfile(bundled) else os.path.abspath(spec)


def null_statistics(pattern, setup, n=3600):
    """Fraction of relative bearings whose samples the null handling affects."""
    phi = np.arange(n) * 2.0 * np.pi / n
    gain = pattern.gain_db(phi)
    floor = pattern.max_gain_db - setup.null_floor_db
    return {
        "pattern_min_db_below_peak": float(pattern.max_gain_db - gain.min()),
        "fraction_of_bearings_below_floor": float(np.mean(gain < floor))
        if setup.null_handling != "none" else 0.0,
    }


def _with(setup, **changes):
    """A copy of a setup with some fields changed."""
    return CrlbSetup(**{**setup.to_dict(), "source_xy": tuple(setup.source_xy), **changes})


def run_study(pattern_spec=None, setup=None, degrees=None, n_steady=100_000,
              time_speeds_deg_s=(0.0, 10.0, 20.0, 40.0, 75.0), n_time=600,
              refine=True, progress=None):
    """The whole study as a dict (the CLI's JSON; infinities are kept as
    float('inf') here and written as null by the CLI).

    ``degrees``: rotations per sample of the steady-state sweep (default
    0..360 in 1 deg steps); the optimum is refined on a 0.1 deg grid around
    the sweep's minimum. The other differencings are swept too, for
    comparison (``curve_<name>``).
    """
    setup = (setup or CrlbSetup()).validate()
    pattern = AntennaPattern.load(pattern_spec)
    degrees = np.arange(0.0, 361.0, 1.0) if degrees is None else np.asarray(degrees, float)
    if degrees.ndim != 1 or degrees.size < 3:
        raise ValueError("degrees: need at least 3 rotations per sample to sweep")
    curve = rotation_sweep(pattern, setup, degrees, n_steady, progress)
    dual = dual_antenna_det_crlb(pattern, setup, n_steady)
    # A rotation of x per sample and one of 360 - x (= -x) differ only in
    # direction; for a mirror-symmetric pattern the curve is symmetric and
    # the optimum is reported as the clockwise one in [0, 180].
    symmetric = mirror_symmetric(pattern)
    search = degrees <= 180.0 if symmetric else np.ones(degrees.size, bool)
    opt_deg, opt_det = optimum(degrees[search], curve[search])
    if refine and np.isfinite(opt_det):
        step = float(np.min(np.diff(degrees)))
        fine = np.arange(opt_deg - step, opt_deg + step + 1e-9, min(0.1, step / 4.0))
        fine_curve = rotation_sweep(pattern, setup, fine, n_steady, progress)
        opt_deg, opt_det = optimum(fine, fine_curve)
    others = {d: rotation_sweep(pattern, _with(setup, differencing=d), degrees, n_steady,
                                progress)
              for d in DIFFERENCING if d != setup.differencing}
    time_curves = {float(s): det_crlb_over_time(pattern, setup, float(s), n_time)
                   for s in time_speeds_deg_s}
    return {
        "pattern": pattern.name,
        "setup": setup.to_dict(),
        "n_steady_samples": int(n_steady),
        "optimum_deg_per_sample": opt_deg,
        "optimum_deg_per_s": opt_deg / setup.sample_period_s,
        "optimum_det_crlb": opt_det,
        "pattern_mirror_symmetric": symmetric,
        "near_optimum_deg_per_sample": near_optimum_range(degrees, curve, opt_deg, opt_det),
        "det_crlb_at_deg_per_sample": {f"{d:g}": steady_state_det_crlb(pattern, setup, d, n_steady)
                                       for d in (20.0, 40.0, 75.0)},
        "dual_crossing_deg_per_sample": dual_crossing(degrees, curve, dual),
        "dual_crossings": crossings(degrees, curve, dual),
        "dual_det_crlb": dual,
        "curve": [[float(d), float(c)] for d, c in zip(degrees, curve)],
        **{"curve_" + name: [[float(d), float(c)] for d, c in zip(degrees, other)]
           for name, other in others.items()},
        "time_speeds_deg_s": [float(s) for s in time_speeds_deg_s],
        "time_curves": {str(k): v.tolist() for k, v in time_curves.items()},
        "null_handling": {"mode": setup.null_handling,
                          "floor_db_below_peak": setup.null_floor_db,
                          **null_statistics(pattern, setup)},
    }


# --- what the information-driven planner needs (planning/informative.py) -------------

def bearing_information_per_sample(pattern, sigma_db=2.0, rotation_deg_per_sample=40.0,
                                   offset_drift_db=1.3, sample_period_s=1.0, n_phases=36):
    """kappa (rad^-2): the Fisher information one pulse carries about the relative bearing
    of a far source, for the tracker's default formulation (offset random walk,
    ``offset_walk`` differencing) at this rotation per sample.

    The per-sample FIM of a source at range rho is then kappa / rho^2 across the line of
    sight (dPhi/dp has norm 1/rho, module docstring): it is measured here on the paper's
    orbit (r = 50 m, V_r = 3.6 deg/s, where the line of sight turns slowly and every
    direction is averaged, J = kappa / (2 r^2) I) as kappa = r^2 trace(J).
    """
    setup = CrlbSetup(sigma_db=sigma_db, differencing="offset_walk",
                      offset_drift_db=offset_drift_db, sample_period_s=sample_period_s,
                      n_phases=n_phases).validate()
    pattern = pattern if isinstance(pattern, AntennaPattern) else AntennaPattern.load(pattern)
    rate = mean_information_per_sample(pattern, setup, float(rotation_deg_per_sample))
    return float(setup.radius_m ** 2 * np.trace(rate))


def most_informative_rotation(pattern, max_deg_per_sample, sigma_db=2.0, offset_drift_db=1.3,
                              min_deg_per_sample=10.0, step_deg=5.0):
    """(rotation per sample, kappa) maximising ``bearing_information_per_sample`` within
    [min, max] deg per sample (e.g. the airframe's yaw-rate limit times the pulse period).
    The curve is flat from about 20 to 150 deg for the bundled H antenna (docs/analysis.md),
    so the gain over the paper's 40 deg/s is a few per cent at most."""
    grid = np.arange(float(min_deg_per_sample), float(max_deg_per_sample) + 1e-9, step_deg)
    if grid.size == 0:
        raise ValueError(f"max_deg_per_sample ({max_deg_per_sample}) is below "
                         f"min_deg_per_sample ({min_deg_per_sample})")
    kappas = [bearing_information_per_sample(pattern, sigma_db, d, offset_drift_db) for d in grid]
    i = int(np.argmax(kappas))
    return float(grid[i]), float(kappas[i])


def standoff_bearing_information(kappa, dx, dy, spread_m):
    """FIMs (..., 2, 2) of one pulse of a source believed at (dx, dy) from the vehicle
    (metres, ENU) with belief spread ``spread_m`` (the belief's major-axis sd):

        J = kappa d_perp d_perp^T / (rho^2 + s^2)^2,   d_perp = (dy, -dx),

    i.e. the bearing FIM kappa / rho^2 across the line of sight, attenuated by
    (rho^2 / (rho^2 + s^2))^2. The attenuation is where the linearised bound stops
    holding: within a few belief sds of the vehicle the belief subtends a wide angle and
    one bearing cuts a wedge out of it rather than a thin strip. Its form was fitted to
    the information the tracker really gains per pulse in the closed loop against rho / s
    (docs/planner.md "Informative planner"): 4 % of kappa / rho^2 below 0.5 s, 10 %
    at 0.75 s, 40 % at 1.25 s, 55 % at 1.75 s, full beyond 2-3 s. The information per
    pulse, kappa rho^2 / (rho^2 + s^2)^2, is largest at rho = s: the most informative
    stand-off distance is the belief's own spread.
    """
    dx = np.asarray(dx, float)
    dy = np.asarray(dy, float)
    s2 = np.asarray(spread_m, float) ** 2
    scale = kappa / (dx * dx + dy * dy + s2) ** 2
    out = np.empty(np.broadcast(dx, dy, s2).shape + (2, 2))
    out[..., 0, 0] = scale * dy * dy
    out[..., 0, 1] = out[..., 1, 0] = -scale * dx * dy
    out[..., 1, 1] = scale * dx * dx
    return out


def most_informative_standoff_m(spread_m, min_radius_m=0.0):
    """The stand-off distance maximising ``standoff_bearing_information``'s information
    per pulse: the belief's spread, at least ``min_radius_m`` (e.g. the turn radius
    v^2 / a_max the vehicle can circle at cruise speed)."""
    return max(float(spread_m), float(min_radius_m))


def standoff_bearing_boresight_information(kappa, dx, dy, spread_m):
    """FIMs (..., 3, 3) of one pulse about (p_x, p_y, b): the source's position and a
    boresight (heading) error b (rad) that turns every bearing the filter sees by the
    same angle (docs/tracker.md "Boresight error"). The measurement is the relative
    bearing, whose gradient is d_perp / rho^2 in position and 1 in b, with the same
    information kappa (rho^2 / (rho^2 + s^2))^2 as ``standoff_bearing_information``:

        J = w h h^T,  h = (dy, -dx, rho^2),  w = kappa / (rho^2 + s^2)^2,

    whose position block is ``standoff_bearing_information``. One view cannot tell b
    from a shift across the line of sight of rho b; views from other sides, or from
    another range, can (``marginal_position_information``)."""
    dx = np.asarray(dx, float)
    dy = np.asarray(dy, float)
    s2 = np.asarray(spread_m, float) ** 2
    rho2 = dx * dx + dy * dy
    w = kappa / (rho2 + s2) ** 2
    h = np.stack(np.broadcast_arrays(dy, -dx, rho2), axis=-1)
    return w[..., None, None] * h[..., :, None] * h[..., None, :]


def marginal_position_information(fim3, boresight_sd_rad):
    """(..., 2, 2) the position information of summed (p_x, p_y, b) FIMs (..., 3, 3) once
    the boresight error b (prior N(0, sd^2), independent of the position) is
    marginalised: the Schur complement J_pp - J_pb J_bp / (J_bb + 1 / sd^2). sd 0 (b
    known) gives the position block; the larger sd, the less a view that cannot tell b
    from position is worth."""
    fim3 = np.asarray(fim3, float)
    j_pp = fim3[..., :2, :2]
    if not boresight_sd_rad > 0.0:
        return j_pp.copy()
    j_pb = fim3[..., :2, 2]
    j_bb = fim3[..., 2, 2] + 1.0 / float(boresight_sd_rad) ** 2
    return j_pp - j_pb[..., :, None] * j_pb[..., None, :] / j_bb[..., None, None]
