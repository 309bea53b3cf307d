"""Which tags one sortie works on: those it can reach, localize and come back from.

A sortie has a budget of flight seconds (the flight time left less the reserve,
planning.planner.Planner ``_plan_reserve``). ``choose_sortie_tags`` picks the
tags of the best tour that fits in it: from the vehicle to within ``reach_m``
of each chosen tag (``work_s`` seconds of localization there), then home, every
leg straight at cruise speed and shortened by the reach at each tag (a tag is
localized from a distance, not at its mean); the most tags, then the shortest
such flight (docs/planner.md "Endurance"). Exact over every subset up to ``EXACT_SUBSETS_MAX`` tags (a
Held-Karp table over subsets and last tags, 2^T T^2 operations), greedy
cheapest insertion beyond.
"""
from __future__ import annotations

import numpy as np

EXACT_SUBSETS_MAX = 8


def sortie_flight_s(start, home, points, work_s, speed, reach_m=0.0):
    """Seconds of the flight start -> points in the given order -> home at ``speed``,
    with ``work_s`` (scalar or one per point) at each point, every leg shortened by
    ``reach_m`` (scalar or one per point) at each point's end (never below 0)."""
    path = np.vstack([np.asarray(start, float).reshape(1, 2),
                      np.asarray(points, float).reshape(-1, 2),
                      np.asarray(home, float).reshape(1, 2)])
    n = len(path) - 2
    reach = np.concatenate([[0.0], np.broadcast_to(np.asarray(reach_m, float), (n,)), [0.0]])
    legs = np.maximum(np.hypot(*np.diff(path, axis=0).T) - reach[:-1] - reach[1:], 0.0)
    work = np.broadcast_to(np.asarray(work_s, float), (n,))
    return float(legs.sum() / speed + work.sum())


def choose_sortie_tags(start, home, points, work_s, budget_s, speed, reach_m=0.0):
    """Indices (sorted) of the points of the best sortie within ``budget_s`` seconds
    (module docstring) and that sortie's seconds; ``([], seconds home)`` when no
    point fits. ``work_s``: seconds at each point, scalar or one per point;
    ``reach_m``: how near each point the flight must come (every leg shortened by
    it at the point's end, ``sortie_flight_s``), scalar or one per point."""
    points = np.asarray(points, float).reshape(-1, 2)
    n = len(points)
    start = np.asarray(start, float)
    home = np.asarray(home, float)
    home_s = float(np.hypot(*(home - start))) / speed
    if n == 0:
        return [], home_s
    work = np.broadcast_to(np.asarray(work_s, float), (n,)).astype(float)
    reach = np.broadcast_to(np.asarray(reach_m, float), (n,))
    # start -> i (work at i), i -> home, i -> j (work at j), each leg shortened by the reach
    out = np.maximum(np.hypot(*(points - start).T) - reach, 0.0) / speed + work
    back = np.maximum(np.hypot(*(points - home).T) - reach, 0.0) / speed
    gaps = np.hypot(points[:, None, 0] - points[None, :, 0], points[:, None, 1] - points[None, :, 1])
    between = np.maximum(gaps - reach[:, None] - reach[None, :], 0.0) / speed + work[None, :]
    if n <= EXACT_SUBSETS_MAX:
        return _exact(out, back, between, budget_s, home_s)
    return _greedy(out, back, between, budget_s, home_s)


def _exact(out, back, between, budget_s, home_s):
    """Held-Karp: cost[mask, j] = quickest flight from the start over ``mask`` ending
    (worked) at j; the best mask by (count, cost + back[j]) within the budget."""
    n = len(out)
    cost = np.full((1 << n, n), np.inf)
    for j in range(n):
        cost[1 << j, j] = out[j]
    for mask in range(1, 1 << n):
        row = cost[mask]
        if not np.isfinite(row).any():
            continue
        free = [k for k in range(n) if not (mask >> k) & 1]
        for k in free:
            cand = float(np.min(row + between[:, k]))
            nxt = mask | (1 << k)
            if cand < cost[nxt, k]:
                cost[nxt, k] = cand
    total = np.min(cost + back[None, :], axis=1)            # (2^n,)
    counts = np.array([bin(m).count("1") for m in range(1 << n)])
    fits = np.flatnonzero(total <= budget_s)
    fits = fits[fits > 0]
    if fits.size == 0:
        return [], home_s
    best_count = counts[fits].max()
    best = fits[counts[fits] == best_count]
    mask = int(best[np.argmin(total[best])])
    return [k for k in range(n) if (mask >> k) & 1], float(total[mask])


def _greedy(out, back, between, budget_s, home_s):
    """Cheapest insertion while the tour fits (many tags)."""
    n = len(out)
    order = []
    total = home_s
    while True:
        best = None
        for k in set(range(n)) - set(order):
            for pos in range(len(order) + 1):
                cand = order[:pos] + [k] + order[pos:]
                t = out[cand[0]] + sum(between[a, b] for a, b in zip(cand, cand[1:])) + back[cand[-1]]
                if t <= budget_s and (best is None or t < best[0]):
                    best = (t, cand)
        if best is None:
            break
        total, order = best
    return sorted(order), float(total)
