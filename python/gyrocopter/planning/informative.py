"""Information-driven planner: fly where the next seconds say most about the tags still
unlocalized, in the order of a short tour, standing off at the most informative distance.

Beside the paper's Algorithm 1 (planning/planner.py, modes ``continuous`` and
``discretized``), which flies straight at the nearest mean, this is mode
``informative`` (docs/planner.md "Informative planner"). Every ``replan_s`` (and at once
when a tag is heard or localized) it:

1. predicts every heard, unlocalized tag's Gaussian summary to now (eq.
   bayesian_predict, ``predict_gaussian``) and gives it a stand-off radius, the distance
   at which one pulse says most about it (analysis.crlb.most_informative_standoff_m: the
   belief's major-axis sd, at least the turn radius v^2 / a_max);
2. orders the tags by the shortest open tour from the vehicle over their stand-off
   circles (every order for up to ``EXACT_TOUR_MAX`` tags, nearest-neighbour + 2-opt
   beyond), and weights them ``tour_discount^k`` by their place k in it;
3. scores a few candidate velocities (``n_headings`` headings at v and v / 2, the
   direct heading to the first tag of the tour and the two tangents to its circle):
   for each, the vehicle's path over ``horizon_s`` (with the acceleration limit and
   the geofence), one pulse every ``sample_period_s``, the Fisher information of those
   pulses for each tag (analysis.crlb.standoff_bearing_information: kappa / rho^2 across
   the line of sight, kappa from the CRLB machinery for this antenna, noise, offset
   drift and rotation, attenuated within the belief's spread), the EKF-style posterior
   (P^-1 + J)^-1, and the reduction of max(0, log det P - log N_th) it buys, summed
   with the tour weights, minus ``time_value`` per second the tour gets longer;
4. flies the best for ``replan_s``.

The safety layer, the search pattern, the mission end, the yaw rate and the setpoint
stream are the base planner's (planning/planner.py): speed, acceleration and
geofence limits on every setpoint, a constant gyration rate. ``choose_yaw_rate=True``
takes instead the rotation the CRLB finds most informative within ``max_yaw_rate_deg``
(analysis.crlb.most_informative_rotation; the curve is flat, docs/analysis.md).
Every decision's wall time is kept (``decision_ms``).
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..analysis import crlb
from ..core.validate import finite, integer, non_negative, positive
from .planner import ALGORITHM1_MODES, Planner, continuous_action, predict_gaussian

INFORMATIVE_MODE = "informative"
OBJECTIVES = ("logdet", "trace", "maxeig")
EXACT_TOUR_MAX = 7          # tags: every order is tried up to this many (7! = 5040 orders)


class SubsetTours:
    """Shortest open tours over every subset of T stand-off circles (Held-Karp).

    ``table[mask, j]`` is the length of the shortest path that starts on circle j and
    visits every circle of ``mask`` (bit k = circle k), inf when j is not in ``mask``;
    exact up to EXACT_TOUR_MAX circles (2^T T^2 operations), nearest-neighbour + 2-opt
    order beyond (``cost`` then skips the circles not asked for).
    """

    def __init__(self, between):
        self.between = np.asarray(between, float)
        n = self.n = len(self.between)
        self.exact = n <= EXACT_TOUR_MAX
        if not self.exact:
            self.order = heuristic_order(np.zeros(n), self.between)
            return
        table = np.full((1 << n, n), np.inf)
        for j in range(n):
            table[1 << j, j] = 0.0
        members = [np.flatnonzero([(mask >> k) & 1 for k in range(n)]) for mask in range(1 << n)]
        for mask in range(1, 1 << n):
            ks = members[mask]
            if ks.size < 2:
                continue
            for j in ks:
                rest = mask & ~(1 << j)
                others = members[rest]
                table[mask, j] = np.min(self.between[j, others] + table[rest, others])
        self.table = table

    def cost(self, start, masks):
        """Shortest open tour from points (start: (P, T) distances to the circles) over
        the circles of each mask (P,): (P,) lengths, 0 for an empty mask."""
        start = np.asarray(start, float)
        masks = np.asarray(masks, dtype=np.intp)
        if self.exact:
            out = np.min(start + self.table[masks], axis=1)
            return np.where(masks == 0, 0.0, out)
        out = np.zeros(len(masks))
        for i, mask in enumerate(masks):
            keep = self._heuristic_tour(start[i], mask)
            if keep:
                out[i] = start[i, keep[0]] + sum(self.between[a, b] for a, b in zip(keep, keep[1:]))
        return out

    def orders(self, start, masks):
        """(P, T) the circles of each mask in the order of the shortest open tour from
        each start point (start: (P, T) distances), padded with -1."""
        start = np.asarray(start, float)
        masks = np.array(masks, dtype=np.intp)
        p = len(masks)
        out = np.full((p, self.n), -1, dtype=np.intp)
        if not self.exact:
            for i, mask in enumerate(masks):
                keep = self._heuristic_tour(start[i], mask)
                out[i, :len(keep)] = keep
            return out
        cost = start
        for k in range(self.n):
            active = masks != 0
            if not active.any():
                break
            j = np.argmin(cost + self.table[masks], axis=1)
            out[active, k] = j[active]
            masks = np.where(active, masks & ~(1 << j), 0)
            cost = self.between[j]
        return out

    def first(self, start, mask):
        """The circle a shortest tour from ``start`` (T distances) over ``mask`` begins with."""
        start = np.asarray(start, float)
        if self.exact:
            return int(np.argmin(start + self.table[mask]))
        keep = self._heuristic_tour(start, mask)
        return int(keep[0]) if keep else 0

    def _heuristic_tour(self, start, mask):
        """Beyond EXACT_TOUR_MAX: the circles of ``mask`` in the heuristic order, begun at
        the one nearest ``start`` (T distances), on to the end, then back through the
        ones before it. ``cost``, ``orders`` and ``first`` all describe this tour."""
        keep = [int(j) for j in self.order if (mask >> j) & 1]
        if not keep:
            return keep
        k0 = int(np.argmin(start[keep]))
        return keep[k0:] + keep[:k0][::-1]


def heuristic_order(start_cost, between):
    """Nearest-neighbour open tour improved by 2-opt, for many tags."""
    n = len(start_cost)
    order = [int(np.argmin(start_cost))]
    left = set(range(n)) - {order[0]}
    while left:
        last = order[-1]
        nxt = min(left, key=lambda j: between[last, j])
        order.append(nxt)
        left.remove(nxt)

    def cost(o):
        return start_cost[o[0]] + sum(between[o[k], o[k + 1]] for k in range(n - 1))
    best = cost(order)
    improved = True
    while improved:
        improved = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                cand = order[:i] + order[i:j + 1][::-1] + order[j + 1:]
                c = cost(cand)
                if c < best - 1e-9:
                    order, best, improved = cand, c, True
    return np.array(order, dtype=np.intp)


def lambda_max2(m):
    """Largest eigenvalue of (..., 2, 2) symmetric matrices."""
    a, b, c = m[..., 0, 0], m[..., 1, 1], m[..., 0, 1]
    return 0.5 * (a + b) + np.sqrt(0.25 * (a - b) ** 2 + c * c)


def orbit_directions(positions, centres, radii, sides=1.0):
    """(P, 2) unit vectors of planning.planner.orbit_action for many vehicles at once:
    the line of sight to each centre turned right by asin(r / d) (the tangent to the
    circle of radius r), steering outward inside the circle; ``sides`` -1 turns left
    instead (circling clockwise)."""
    d_vec = centres - positions
    d = np.maximum(np.hypot(d_vec[:, 0], d_vec[:, 1]), 1e-9)
    los = d_vec / d[:, None]
    ratio = np.minimum(radii / d, 1.0)
    alpha = np.where(d >= radii, np.arcsin(ratio),
                     0.5 * math.pi + 0.25 * math.pi * (1.0 - d / np.maximum(radii, 1e-9)))
    alpha = alpha * sides
    c, s_ = np.cos(alpha), np.sin(alpha)
    return np.column_stack((c * los[:, 0] + s_ * los[:, 1], -s_ * los[:, 0] + c * los[:, 1]))


def circle_distance(points, centres, radii):
    """Distance from each point (P, 2) to each circle (T centres, T radii): (P, T), 0 inside."""
    d = np.hypot(points[:, None, 0] - centres[None, :, 0], points[:, None, 1] - centres[None, :, 1])
    return np.maximum(d - radii[None, :], 0.0)


def tour_lower_bound_m(start, centres, radius_m):
    """A lower bound (m) on any flight from ``start`` (x, y) that comes within
    ``radius_m`` of every centre (T, 2), in any order: the exact shortest
    open tour (Held-Karp) over legs shortened by the radius at each end (by
    the triangle inequality no leg between two such points is shorter). With
    radius 0 it is the shortest tour through the centres."""
    centres = np.asarray(centres, float).reshape(-1, 2)
    n = len(centres)
    if n > EXACT_TOUR_MAX:
        raise ValueError(f"tour_lower_bound_m: at most {EXACT_TOUR_MAX} centres, got {n}")
    if n == 0:
        return 0.0
    radius = np.full(n, float(radius_m))
    start_d = circle_distance(np.asarray(start, float).reshape(1, 2), centres, radius)
    between = np.maximum(circle_distance(centres, centres, radius) - radius[None, :], 0.0)
    np.fill_diagonal(between, 0.0)
    return float(SubsetTours(between).cost(start_d, [(1 << n) - 1])[0])


def log_det2(m):
    """log det of (..., 2, 2) symmetric positive-definite matrices."""
    return np.log(m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0])


def inv2(m):
    """Inverse of (..., 2, 2) matrices."""
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]
    out = np.empty_like(m)
    out[..., 0, 0] = m[..., 1, 1] / det
    out[..., 1, 1] = m[..., 0, 0] / det
    out[..., 0, 1] = -m[..., 0, 1] / det
    out[..., 1, 0] = -m[..., 1, 0] / det
    return out


class InformativePlanner(Planner):
    """Information-driven planner (module docstring); the base Planner's safety layer.

    Parameters beyond Planner's (units in the name or below)
    ----------
    localized_det : the tracker's N_th (m^4): information beyond it is worth nothing
    horizon_s : look-ahead of each candidate (s)
    sample_period_s : one pulse per tag this often (s; the paper's 1 Hz tags)
    n_headings : candidate headings, evenly spaced, each at v and v / 2
    time_value : nats of log det worth one second of tour (the exchange rate of
        information and travel)
    tour_discount : weight factor per place in the tour (1 = all tags equal)
    standoff_min_m : smallest stand-off radius (m); default v^2 / max_accel, the
        tightest circle the vehicle flies at cruise speed
    pattern, sigma_db, offset_drift_db : the tracker's antenna pattern, RSSI noise (dB)
        and offset drift (dB per sqrt(s)), for kappa (analysis.crlb)
    bearing_kappa : kappa (rad^-2 per pulse) to use instead of the CRLB's
    boresight_sd_deg : prior sd (deg) of a per-tag boresight error b the tracker
        estimates beside the position (its ``boresight_sd_deg``); > 0 scores the
        position information left once b is marginalised (docs/planner.md
        "Boresight error"), 0 the position information alone
    choose_yaw_rate, max_yaw_rate_deg : gyrate at the CRLB's most informative rate
        within the airframe's limit instead of ``yaw_rate_deg``
    """

    MODES = (INFORMATIVE_MODE,)

    def __init__(self, mode=INFORMATIVE_MODE, localized_det=2e4, horizon_s=20.0,
                 sample_period_s=1.0, n_headings=16, time_value=3.0, tour_discount=0.5,
                 standoff_min_m=None, pattern=None, sigma_db=2.0, offset_drift_db=1.3,
                 bearing_kappa=None, choose_yaw_rate=False, max_yaw_rate_deg=200.0,
                 objective="maxeig", standoff_sigmas=1.0, done_nats=0.05,
                 rollout_s=120.0, rollout_step_s=2.0, rollout_done="trace", rollout_done_scale=0.8,
                 shape_weight_s=1.0, stall_s=60.0, boresight_sd_deg=0.0, **base):
        super().__init__(mode=mode, **base)
        self.boresight_sd = math.radians(non_negative("boresight_sd_deg", boresight_sd_deg))
        self.stall_s = None if stall_s is None else positive("stall_s", stall_s)
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
        self.objective = objective
        self.standoff_sigmas = non_negative("standoff_sigmas", standoff_sigmas)
        self.done_nats = non_negative("done_nats", done_nats)
        self.rollout_s = non_negative("rollout_s", rollout_s)
        self.rollout_step_s = positive("rollout_step_s", rollout_step_s)
        if rollout_done not in OBJECTIVES:
            raise ValueError(f"rollout_done must be one of {OBJECTIVES}, got {rollout_done!r}")
        self.rollout_done = rollout_done
        self.shape_weight_s = non_negative("shape_weight_s", shape_weight_s)
        self.rollout_done_scale = positive("rollout_done_scale", rollout_done_scale)
        self.localized_det = positive("localized_det", localized_det)
        self.horizon_s = positive("horizon_s", horizon_s)
        self.sample_period_s = positive("sample_period_s", sample_period_s)
        self.n_headings = integer("n_headings", n_headings, 4)
        self.time_value = non_negative("time_value", time_value)
        self.tour_discount = finite("tour_discount", tour_discount)
        if not 0.0 < self.tour_discount <= 1.0:
            raise ValueError(f"tour_discount must be in (0, 1], got {tour_discount!r}")
        self.standoff_min_m = (self.speed ** 2 / self.max_accel if standoff_min_m is None
                               else non_negative("standoff_min_m", standoff_min_m))
        rotation = abs(math.degrees(self.yaw_rate)) * self.sample_period_s
        if choose_yaw_rate:
            limit = positive("max_yaw_rate_deg", max_yaw_rate_deg) * self.sample_period_s
            best, kappa = crlb.most_informative_rotation(pattern, min(limit, 180.0), sigma_db,
                                                         offset_drift_db)
            self.yaw_rate = math.copysign(math.radians(best / self.sample_period_s),
                                          self.yaw_rate or 1.0)
        else:
            kappa = crlb.bearing_information_per_sample(pattern, sigma_db, rotation,
                                                        offset_drift_db, self.sample_period_s)
        self.kappa = positive("bearing_kappa", kappa if bearing_kappa is None else bearing_kappa)
        self._log_threshold = math.log(self.localized_det)
        k = np.arange(1, int(round(self.horizon_s / self.sample_period_s)) + 1)
        self._sample_times = k * self.sample_period_s
        angles = np.arange(self.n_headings) * (2.0 * math.pi / self.n_headings)
        self._unit_headings = np.column_stack((np.sin(angles), np.cos(angles)))
        self.decision_ms = []       # wall time of every informative decision (ms)
        self.n_unscored = 0         # decisions where no candidate had a finite score

    def reset(self):
        super().reset()
        self._task = None
        self._first_since = (None, 0.0)   # (tour's first tag, since when it has been first)
        self.n_stalled = 0                # decisions that flew at a stalled tag's mean
        self.n_routed = 0                 # decisions that flew a route around the region's edge

    def stalled(self, tag, now):
        """The tour's first tag has been first for ``stall_s`` without being localized:
        the model's information is not reaching the tracker (a fast tag, terrain), so
        the planner flies Algorithm 1's action at its mean, where one pass says most
        (docs/planner.md "Stalled tags")."""
        if self._first_since[0] != tag:
            self._first_since = (tag, now)
        return self.stall_s is not None and now - self._first_since[1] >= self.stall_s

    # -- decisions ---------------------------------------------------------------
    def _track(self, position, now):
        """The informative action over every candidate, or None without one (the base
        planner's ``_decide`` then searches); replanned every ``replan_s`` and at once
        when the set of candidates changes."""
        candidates = sorted(self._candidates(), key=lambda b: b.tag)
        if not candidates:
            return None
        current = self._action
        task = tuple(b.tag for b in candidates)
        if (current is not None and current[0] == INFORMATIVE_MODE and now < current[3]
                and task == self._task):
            return current
        self._task = task
        wall0 = time.perf_counter()
        action = self._plan_informative(position, now, candidates)
        self.decision_ms.append(1e3 * (time.perf_counter() - wall0))
        return action

    def _beliefs_now(self, beliefs, now):
        means = np.empty((len(beliefs), 2))
        covs = np.empty((len(beliefs), 2, 2))
        for i, b in enumerate(beliefs):
            means[i], covs[i] = predict_gaussian(b.mean, b.cov, now - b.time, self.sigma_q)
        return means, covs

    def candidate_velocities(self, position, first_mean, first_radius):
        """(C, 2) candidate velocities at v: the ``n_headings`` headings, straight at the
        first tag of the tour and the two tangents to its stand-off circle. (Half speed
        was a candidate too and won 5 of 599 decisions: dropped.)"""
        v = self.speed
        out = [self._unit_headings * v, continuous_action(position, first_mean, v)[None, :]]
        d_vec = np.asarray(first_mean, float) - np.asarray(position, float)
        d = float(np.hypot(*d_vec))
        if d > first_radius > 0.0:
            alpha = math.asin(first_radius / d)
            los = d_vec / d
            for a in (alpha, -alpha):
                c, s_ = math.cos(a), math.sin(a)
                out.append((v * np.array([c * los[0] + s_ * los[1], -s_ * los[0] + c * los[1]]))[None, :])
        return np.concatenate(out, axis=0)

    def predicted_paths(self, position, velocities):
        """(C, K, 2) vehicle positions at the sample times for each candidate velocity,
        reaching it at ``max_accel`` from the last command and kept inside the geofence."""
        v0 = np.zeros(2) if self._last_cmd is None else self._last_cmd[1]
        t = self._sample_times[None, :, None]
        dv = velocities - v0                                    # (C, 2)
        dv_norm = np.hypot(dv[:, 0], dv[:, 1])[:, None, None]
        ramp = np.where(dv_norm > 0, dv_norm / self.max_accel, 0.0)   # time to reach it
        # position = p0 + v0 t + dv * (t - ramp/2) once the ramp is over, dv t^2/(2 ramp) during it
        during = np.divide(t * t, 2.0 * ramp, out=np.zeros_like(t * ramp), where=ramp > 0)
        frac = np.where(t >= ramp, t - 0.5 * ramp, during)
        paths = position[None, None, :] + v0[None, None, :] * t + dv[:, None, :] * frac
        xmin, xmax, ymin, ymax = self.fence
        paths[..., 0] = np.clip(paths[..., 0], xmin, xmax)
        paths[..., 1] = np.clip(paths[..., 1], ymin, ymax)
        return paths

    def information(self, paths, means, spreads):
        """(C, T, 2, 2): Fisher information of the pulses along each path for each tag
        about its position; with ``boresight_sd_deg`` > 0, what is left of it once the
        tag's boresight error is marginalised (analysis.crlb.marginal_position_information)."""
        dx = means[None, None, :, 0] - paths[:, :, None, 0]     # (C, K, T)
        dy = means[None, None, :, 1] - paths[:, :, None, 1]
        if self.boresight_sd > 0.0:
            fim3 = crlb.standoff_bearing_boresight_information(self.kappa, dx, dy,
                                                               spreads[None, None, :])
            return crlb.marginal_position_information(fim3.sum(axis=1), self.boresight_sd)
        fim = crlb.standoff_bearing_information(self.kappa, dx, dy, spreads[None, None, :])
        return fim.sum(axis=1)

    def deficit(self, covs, objective=None):
        """How far beliefs (..., 2, 2) are from localized, in nats: log det P - log N_th
        (``logdet``), or the same for a round belief of the same trace (``trace``) or
        major axis (``maxeig``); 0 once there."""
        objective = self.objective if objective is None else objective
        if objective == "logdet":
            level = log_det2(covs)
        elif objective == "maxeig":
            level = 2.0 * np.log(lambda_max2(covs))
        else:
            level = 2.0 * np.log(0.5 * (covs[..., 0, 0] + covs[..., 1, 1]))
        return np.maximum(level - self._log_threshold, 0.0)

    def standoff(self, covs):
        """(spreads, stand-off radii) of beliefs with covariances (T, 2, 2): the major-axis
        sd, and the radius of the circle the tour visits: the most informative distance
        for one pulse (analysis.crlb.most_informative_standoff_m: the spread, times
        ``standoff_sigmas``), at least ``standoff_min_m``."""
        values, vectors = np.linalg.eigh(covs)
        spreads = np.sqrt(np.maximum(values[:, 1], 0.0))
        radii = np.maximum(self.standoff_sigmas * spreads, self.standoff_min_m)
        return spreads, radii

    def situation(self, position, means, covs):
        """What every candidate is scored against: stand-off spreads and radii, the
        subset tours, the beliefs predicted over the horizon without a measurement, their
        deficits, the tags still to localize, the distances from here to their circles
        and the first tag of the shortest tour over them."""
        horizon = self._sample_times[-1]
        spreads, radii = self.standoff(covs)
        tours = SubsetTours(circle_distance(means, means, radii))
        bits = 1 << np.arange(len(means))
        prior = covs + (self.sigma_q ** 2) * horizon * np.eye(2)  # no measurement: diffusion
        deficit0 = self.deficit(prior)
        open_now = int(np.sum(bits[deficit0 > self.done_nats])) or int(bits.sum())
        here = circle_distance(np.asarray(position, float)[None, :], means, radii)
        first = tours.first(here[0], open_now)
        return {"means": means, "covs": covs, "spreads": spreads, "radii": radii, "tours": tours,
                "bits": bits, "prior": prior, "deficit0": deficit0, "open_now": open_now,
                "here": here, "first": first,
                "tour_now": tours.cost(here, [open_now])[0]}

    def score(self, position, velocities, situation):
        """Score of each candidate velocity (module docstring, step 3)."""
        sit = situation
        weights = np.full(len(sit["means"]), self.tour_discount)
        weights[sit["first"]] = 1.0
        paths = self.predicted_paths(np.asarray(position, float), velocities)
        fim = self.information(paths, sit["means"], sit["spreads"])   # (C, T, 2, 2)
        posterior = inv2(inv2(sit["prior"])[None] + fim)
        deficit1 = self.deficit(posterior)
        gain = ((sit["deficit0"][None, :] - deficit1) * weights[None, :]).sum(axis=1)
        # a tag the candidate leaves (nearly) localized needs no visit any more
        still_open = (deficit1 > self.done_nats) @ sit["bits"]
        ends = circle_distance(paths[:, -1, :], sit["means"], sit["radii"])   # (C, T)
        travel_s = (sit["tours"].cost(ends, still_open) - sit["tour_now"]) / self.speed
        return gain - self.time_value * travel_s

    def rollout(self, position, velocities, sit):
        """(C,) predicted seconds until every open tag is localized when each candidate
        velocity is flown for ``horizon_s`` and then the base policy: the shortest tour
        over the stand-off circles of the tags not yet (predicted) localized, orbiting
        each circle (orbit_directions) until its tag is. Steps of ``rollout_step_s``
        (pulses of every tag at ``sample_period_s``, the information of
        ``information``, the belief's diffusion, the acceleration limit and the
        geofence), up to ``rollout_s``; a candidate not done by then is charged the
        rest of its tour at v. A tag is done when ``rollout_done`` says so."""
        means, radii, tours, bits = sit["means"], sit["radii"], sit["tours"], sit["bits"]
        n_c = len(velocities)
        xmin, xmax, ymin, ymax = self.fence
        px = np.full(n_c, float(position[0]))
        py = np.full(n_c, float(position[1]))
        v0 = np.zeros(2) if self._last_cmd is None else self._last_cmd[1]
        vx = np.full(n_c, v0[0])
        vy = np.full(n_c, v0[1])
        # beliefs as components (C, T): xx, yy, xy (2x2 algebra written out: the hot loop)
        cxx = np.repeat(sit["covs"][None, :, 0, 0], n_c, axis=0)
        cyy = np.repeat(sit["covs"][None, :, 1, 1], n_c, axis=0)
        cxy = np.repeat(sit["covs"][None, :, 0, 1], n_c, axis=0)
        mx, my = means[:, 0], means[:, 1]
        nuisance = self.boresight_sd > 0.0
        if nuisance:
            # the boresight error b as a third state, independent of the position at
            # first: its variance and its covariances with x and y (C, T)
            cbb = np.full_like(cxx, self.boresight_sd ** 2)
            cxb = np.zeros_like(cxx)
            cyb = np.zeros_like(cxx)
        done = np.repeat((sit["deficit0"] <= self.done_nats)[None, :], n_c, axis=0)
        if done.all():
            done[:] = False
        done_at = np.where(done, 0.0, np.inf)
        rows = np.arange(n_c)
        # the candidate's own segment in steps of rollout_step_s, the base policy after
        # it in steps twice as long (it is a coarse guess of the future anyway)
        h_steps = max(1, int(round(self.horizon_s / self.rollout_step_s)))
        base_dt = 2.0 * self.rollout_step_s
        n_base = max(0, int(round((self.rollout_s - h_steps * self.rollout_step_s) / base_dt)))
        steps = [self.rollout_step_s] * h_steps + [base_dt] * n_base
        order = None
        t_end = 0.0
        spread_now = np.repeat(sit["spreads"][None, :] ** 2, n_c, axis=0)
        level = self.rollout_done_scale * (self.localized_det if self.rollout_done == "logdet"
                                           else math.sqrt(self.localized_det))
        for k, dt in enumerate(steps):
            kappa = self.kappa * dt / self.sample_period_s
            q = (self.sigma_q ** 2) * dt
            max_dv = self.max_accel * dt
            t_end += dt
            if k < h_steps:
                cx, cy = velocities[:, 0], velocities[:, 1]
            else:
                if order is None:
                    masks = (~done) @ bits
                    pos = np.column_stack((px, py))
                    order = tours.orders(circle_distance(pos, means, radii), masks)
                pending = (order >= 0) & ~done[rows[:, None], np.maximum(order, 0)]
                target = order[rows, np.argmax(pending, axis=1)]
                # the circle shrinks with the predicted belief (standoff)
                live = np.maximum(self.standoff_sigmas * np.sqrt(spread_now[rows, target]),
                                  self.standoff_min_m)
                direction = orbit_directions(np.column_stack((px, py)), means[target], live)
                cx, cy = self.speed * direction[:, 0], self.speed * direction[:, 1]
            dvx, dvy = cx - vx, cy - vy
            scale = np.minimum(1.0, max_dv / np.maximum(np.hypot(dvx, dvy), 1e-12))
            vx = vx + dvx * scale
            vy = vy + dvy * scale
            midx = px + (0.5 * dt) * vx
            midy = py + (0.5 * dt) * vy
            px = np.minimum(np.maximum(px + dt * vx, xmin), xmax)
            py = np.minimum(np.maximum(py + dt * vy, ymin), ymax)
            # prediction (diffusion), then the information of this step's pulses
            # (analysis.crlb.standoff_bearing_information written out)
            axx, ayy = cxx + q, cyy + q
            half = 0.5 * (axx + ayy)
            spread2 = half + np.sqrt(0.25 * (axx - ayy) ** 2 + cxy * cxy)
            spread_now = spread2
            dx = mx[None, :] - midx[:, None]
            dy = my[None, :] - midy[:, None]
            rho2 = dx * dx + dy * dy
            w = kappa / (rho2 + spread2) ** 2
            if nuisance:
                # the rank-one update of (x, y, b) by J = w h h^T, h = (dy, -dx, rho^2)
                # (analysis.crlb.standoff_bearing_boresight_information): P - u u^T / S
                ux = axx * dy - cxy * dx + cxb * rho2
                uy = cxy * dy - ayy * dx + cyb * rho2
                ub = cxb * dy - cyb * dx + cbb * rho2
                inv_s = 1.0 / (1.0 / w + ux * dy - uy * dx + ub * rho2)
                cxx, cyy, cxy = axx - ux * ux * inv_s, ayy - uy * uy * inv_s, cxy - ux * uy * inv_s
                cxb, cyb, cbb = cxb - ux * ub * inv_s, cyb - uy * ub * inv_s, cbb - ub * ub * inv_s
            else:
                det = axx * ayy - cxy * cxy
                ixx = ayy / det + w * dy * dy           # inverse of the prior plus J
                iyy = axx / det + w * dx * dx
                ixy = -cxy / det - w * dx * dy
                idet = ixx * iyy - ixy * ixy
                cxx, cyy, cxy = iyy / idet, ixx / idet, -ixy / idet
            if self.rollout_done == "logdet":
                below = cxx * cyy - cxy * cxy <= level
            elif self.rollout_done == "trace":
                below = 0.5 * (cxx + cyy) <= level
            else:
                below = (0.5 * (cxx + cyy) + np.sqrt(0.25 * (cxx - cyy) ** 2 + cxy * cxy)
                         <= level)
            now_done = below & ~done
            if now_done.any():
                done_at[now_done] = t_end
                done |= now_done
                if done.all():
                    break
        finish = done_at.max(axis=1)
        late = ~np.isfinite(finish)
        if late.any():
            masks = (~done[late]) @ bits
            pos = np.column_stack((px[late], py[late]))
            rest = tours.cost(circle_distance(pos, means, radii), masks)
            finish[late] = t_end + rest / self.speed
        return finish

    def keep_in_region(self, position, velocities, scores):
        """Scores with the candidates the region's setpoint guard would change (their
        flight over the look-ahead comes too near the polygon's edge or a no-fly zone)
        set to -inf, unless that leaves none (the guard then turns the best)."""
        if self.region is None:
            return scores
        p = np.asarray(position, float)
        ends = p[None, :] + velocities * self.fence_lookahead_s
        need = min(self.region.hard_m, float(self.region.clearance(p))) - 1e-6
        ok = self.region.segment_clearance(np.repeat(p[None], len(ends), 0), ends) >= need
        if not np.any(ok & np.isfinite(scores)):
            return scores
        return np.where(ok, scores, -np.inf)

    def _plan_informative(self, position, now, beliefs):
        means, covs = self._beliefs_now(beliefs, now)
        sit = self.situation(position, means, covs)
        first = sit["first"]
        # with a polygon / no-fly zones: the scores know nothing of the boundary, so
        # while the tour's first tag is out of sight (behind a zone or a concave
        # corner) fly the route to it; score candidates once the way is clear
        goal = self.via(position, means[first])
        if self.region is not None and not np.allclose(goal, self.reachable(means[first])):
            self.n_routed += 1
            return (INFORMATIVE_MODE, beliefs[first].tag,
                    continuous_action(position, goal, self.speed), now + self.replan_s)
        velocities = self.candidate_velocities(position, goal, sit["radii"][first])
        if self.rollout_s > 0:
            # fastest predicted completion; the one-horizon score breaks ties
            finish = self.rollout(position, velocities, sit)
            scores = -finish + self.shape_weight_s * self.score(position, velocities, sit)
        else:
            scores = self.score(position, velocities, sit)
        with np.errstate(invalid="ignore"):
            scores = np.where(np.isfinite(scores), scores, -np.inf)
        scores = self.keep_in_region(position, velocities, scores)
        if not np.isfinite(scores).any():
            # beliefs too extreme to score (e.g. a schema-valid 1e308 covariance): fly
            # Algorithm 1's action toward the tour's first tag rather than an arbitrary
            # candidate (np.argmax of NaNs is candidate 0)
            self.n_unscored += 1
            return (INFORMATIVE_MODE, beliefs[first].tag,
                    continuous_action(position, goal, self.speed), now + self.replan_s)
        if self.stalled(beliefs[first].tag, now):
            self.n_stalled += 1
            return (INFORMATIVE_MODE, beliefs[first].tag,
                    continuous_action(position, goal, self.speed), now + self.replan_s)
        best = int(np.argmax(scores))
        return (INFORMATIVE_MODE, beliefs[first].tag, velocities[best], now + self.replan_s)


def make_planner(mode="continuous", **kwargs):
    """The planner of a mode: Algorithm 1 (``continuous``, ``discretized``; Planner) or the
    information-driven one (``informative``; InformativePlanner). Keyword arguments that
    only the informative planner takes are refused for Algorithm 1 by Planner itself."""
    if mode == INFORMATIVE_MODE:
        return InformativePlanner(mode=mode, **kwargs)
    if mode not in ALGORITHM1_MODES:
        raise ValueError(f"mode must be one of {ALGORITHM1_MODES + (INFORMATIVE_MODE,)}, "
                         f"got {mode!r}")
    return Planner(mode=mode, **kwargs)
