"""Where the vehicle may fly: a survey polygon less its no-fly zones.

The site file's area (core/site.py, docs/site.md) is a polygon with no-fly zones, and a
scenario's ``area.polygon`` / ``area.no_fly`` (core/scenario.py) the same in ENU metres.
The planner's rectangle (planning/planner.py ``area``, the commander's geofence) is the
polygon's bounding box; ``SurveyRegion`` is what keeps the flight inside the polygon
itself and out of the zones (docs/planner.md "Polygon areas and no-fly zones"):

* ``clearance``: the signed distance (m) from a point to the region's boundary, positive
  inside the polygon and outside every zone;
* ``segment_clearance``: the smallest clearance along straight segments (exact: the
  segment-to-edge distances, negative when a segment leaves the region);
* ``limit_velocity``: the setpoint guard: a commanded velocity whose straight flight over
  the planner's look-ahead time would come closer than ``hard_m`` to the boundary is
  replaced by the allowed one (turned and/or slowed) that keeps most of its progress;
  from outside that band, only velocities that do not bring the vehicle closer to the
  boundary pass, else it flies back to the nearest allowed point;
* ``project``: a goal (a tag's predicted mean, home) moved to the nearest point at least
  ``inset_m`` inside the region;
* ``route``: the next waypoint of the shortest path to a goal through the visibility
  graph of the region's corners (offset ``1.5 inset_m`` into the region), so the vehicle
  flies around a concave corner or a no-fly zone instead of into it;
* ``lawnmower``: the search pattern's north-south lanes clipped to the region (a lane a
  zone cuts becomes two runs; the flight between runs is routed).

No GNU Radio here; ENU metres throughout.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.polygon import point_in_polygon
from ..core.validate import positive

# Turns (deg) and speed fractions tried by limit_velocity for a velocity it cannot keep.
GUARD_TURNS_DEG = (0, 15, -15, 30, -30, 45, -45, 60, -60, 75, -75, 90, -90,
                   120, -120, 150, -150, 180)
GUARD_SCALES = (1.0, 0.5, 0.25)


def ring(points, name):
    """(N, 2) float array of a polygon's vertices ([[x, y], ...], closed or not);
    ValueError naming ``name`` unless >= 3 finite vertices."""
    try:
        v = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a list of [x, y] vertices (ENU m)") from None
    if v.ndim != 2 or v.shape[1] < 2:
        raise ValueError(f"{name}: must be a list of [x, y] vertices (ENU m)")
    v = v[:, :2]
    if len(v) > 1 and np.allclose(v[0], v[-1]):
        v = v[:-1]
    if len(v) < 3 or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: needs at least 3 finite [x, y] vertices, got {len(v)}")
    return v


def signed_area(v):
    """Signed area (m^2) of a polygon (N, 2): positive anticlockwise (x east, y north)."""
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def point_segment_distance(p, a, b):
    """Distance from points p (..., 2) to segments a-b (E, 2): (..., E)."""
    p = np.asarray(p, dtype=float)[..., None, :]
    d = b - a
    t = np.clip(np.sum((p - a) * d, axis=-1) / np.maximum(np.sum(d * d, axis=-1), 1e-12), 0.0, 1.0)
    return np.hypot(*np.moveaxis(p - (a + t[..., None] * d), -1, 0))


def _cross(o, p, q):
    return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])


def segments_distance(p0, p1, a, b):
    """Distance between segments p0-p1 (S, 2) and a-b (E, 2): (S, E); 0 where they cross."""
    p0 = np.asarray(p0, float)[:, None, :]
    p1 = np.asarray(p1, float)[:, None, :]
    a_, b_ = a[None, :, :], b[None, :, :]
    d1, d2 = _cross(p0, p1, a_), _cross(p0, p1, b_)
    d3, d4 = _cross(a_, b_, p0), _cross(a_, b_, p1)
    crossing = (d1 * d2 <= 0) & (d3 * d4 <= 0)
    ends = np.minimum(point_segment_distance(p0[:, 0], a, b), point_segment_distance(p1[:, 0], a, b))
    back = np.minimum(point_segment_distance(a, p0[:, 0], p1[:, 0]),
                      point_segment_distance(b, p0[:, 0], p1[:, 0])).T
    return np.where(crossing, 0.0, np.minimum(ends, back))


class SurveyRegion:
    """A polygon (ENU m) less no-fly polygons, for the planner (module docstring).

    Parameters
    ----------
    polygon : [[x, y], ...] the survey area's vertices (simple polygon)
    no_fly : list of such polygons the vehicle must not enter
    inset_m : planning margin (m): goals, search lanes and route corners are kept at
        least this far inside (GPS error, the vehicle's overshoot)
    hard_m : the setpoint guard's margin (m); default ``inset_m / 2``
    """

    def __init__(self, polygon, no_fly=(), inset_m=10.0, hard_m=None):
        self.outer = ring(polygon, "polygon")
        self.zones = [ring(z, f"no_fly[{j}]") for j, z in enumerate(no_fly or ())]
        self.inset_m = positive("inset_m", inset_m)
        self.hard_m = 0.5 * self.inset_m if hard_m is None else positive("hard_m", hard_m)
        if self.hard_m > self.inset_m:
            raise ValueError(f"hard_m must be <= inset_m ({self.inset_m}), got {hard_m!r}")
        rings = [self.outer] + self.zones
        self._a = np.concatenate(rings)
        self._b = np.concatenate([np.roll(r, -1, axis=0) for r in rings])
        xs, ys = self.outer[:, 0], self.outer[:, 1]
        self.box = (float(xs.min()), float(xs.max()), float(ys.min()), float(ys.max()))
        self.nodes = self._corner_nodes(rings)
        if len(self.nodes) == 0 and not self._any_allowed():
            raise ValueError(f"polygon: no point lies inset_m = {self.inset_m:g} m inside the "
                             f"area and outside the no-fly zones")
        self._graph = self._visibility(self.nodes)

    # -- geometry ------------------------------------------------------------
    def inside(self, x, y):
        """True where (x, y) is in the polygon and in no zone (no margin)."""
        ok = point_in_polygon(x, y, self.outer)
        for z in self.zones:
            ok = ok & ~point_in_polygon(x, y, z)
        return ok

    def clearance(self, points):
        """Signed distance (m) of points (..., 2) to the boundary: > 0 inside."""
        p = np.asarray(points, dtype=float)
        d = np.min(point_segment_distance(p, self._a, self._b), axis=-1)
        return np.where(self.inside(p[..., 0], p[..., 1]), d, -d)

    def segment_clearance(self, starts, ends):
        """(S,) the smallest clearance along each segment starts[i]-ends[i] ((S, 2) each):
        exact while both ends are inside and no edge is crossed, else the smaller
        endpoint clearance (<= 0) or 0."""
        s = np.atleast_2d(np.asarray(starts, float))
        e = np.atleast_2d(np.asarray(ends, float))
        s, e = np.broadcast_arrays(s, e)
        along = np.min(segments_distance(s, e, self._a, self._b), axis=1)
        cs, ce = self.clearance(s), self.clearance(e)
        return np.where((cs > 0) & (ce > 0), along, np.minimum(np.minimum(cs, ce), 0.0))

    def allowed(self, points):
        """True where points (..., 2) are at least ``inset_m`` inside."""
        return self.clearance(points) >= self.inset_m

    def _any_allowed(self):
        xmin, xmax, ymin, ymax = self.box
        gx, gy = np.meshgrid(np.linspace(xmin, xmax, 41), np.linspace(ymin, ymax, 41))
        return bool(np.any(self.allowed(np.stack((gx, gy), axis=-1))))

    def _corner_nodes(self, rings):
        """Every vertex moved 1.5 inset_m into the region along its bisector (kept where
        that point is allowed): the corners a shortest path bends around."""
        out = []
        for k, r in enumerate(rings):
            # the region lies left of an anticlockwise outer ring, right of a zone's
            sign = 1.0 if (signed_area(r) > 0) == (k == 0) else -1.0
            prev, nxt = np.roll(r, 1, axis=0), np.roll(r, -1, axis=0)
            for v, a, b in zip(r, prev, nxt):
                n1 = _left_normal(v - a) * sign
                n2 = _left_normal(b - v) * sign
                bis = n1 + n2
                norm = float(np.hypot(*bis))
                if norm < 1e-9:
                    continue
                bis /= norm
                dist = 1.5 * self.inset_m / max(float(bis @ n1), 0.25)
                out.append(v + dist * bis)
        nodes = np.array(out, dtype=float).reshape(-1, 2)
        return nodes[self.allowed(nodes)] if len(nodes) else nodes

    def _visibility(self, nodes):
        """(N, N) straight distances between mutually visible nodes, inf elsewhere."""
        n = len(nodes)
        graph = np.full((n, n), np.inf)
        if n < 2:
            return graph
        i, j = np.triu_indices(n, 1)
        ok = self.segment_clearance(nodes[i], nodes[j]) >= self.hard_m
        d = np.hypot(*(nodes[i] - nodes[j]).T)
        graph[i[ok], j[ok]] = d[ok]
        graph[j[ok], i[ok]] = d[ok]
        return graph

    # -- the planner's uses ---------------------------------------------------
    def project(self, point):
        """The nearest point at least ``inset_m`` inside (the point itself if it is)."""
        p = np.asarray(point, dtype=float)[:2]
        if self.allowed(p):
            return p.copy()
        d = self._b - self._a
        t = np.clip(np.sum((p - self._a) * d, axis=1) / np.maximum(np.sum(d * d, axis=1), 1e-12),
                    0.0, 1.0)
        feet = self._a + t[:, None] * d
        normals = np.array([_left_normal(e) for e in d])
        cands = [self.nodes]
        for scale in (1.5, -1.5, 3.0, -3.0):       # either side of each edge
            cands.append(feet + scale * self.inset_m * normals)
        c = np.concatenate(cands)
        c = c[self.allowed(c)]
        if len(c) == 0:
            return p.copy()
        return c[int(np.argmin(np.hypot(*(c - p).T)))].copy()

    def route(self, start, goal, capture_m=0.0):
        """Next waypoint from ``start`` toward ``goal`` (both (x, y)): the goal when the
        straight flight is clear, else the first corner node of the shortest clear path
        (nodes within ``capture_m`` of start skipped while the next is visible); the goal
        when no path exists (the setpoint guard still holds)."""
        a = np.asarray(start, float)[:2]
        b = np.asarray(goal, float)[:2]
        need = min(self.hard_m, float(self.clearance(a))) - 1e-6
        if self.segment_clearance(a, b)[0] >= need or len(self.nodes) == 0:
            return b.copy()
        n = len(self.nodes)
        from_a = self.segment_clearance(np.repeat(a[None], n, 0), self.nodes) >= need
        to_b = self.segment_clearance(self.nodes, np.repeat(b[None], n, 0)) >= self.hard_m - 1e-6
        dist_a = np.where(from_a, np.hypot(*(self.nodes - a).T), np.inf)
        dist_b = np.where(to_b, np.hypot(*(self.nodes - b).T), np.inf)
        path = _shortest_path(self._graph, dist_a, dist_b)
        if not path:
            return b.copy()
        k = 0
        while (k + 1 < len(path) and float(np.hypot(*(self.nodes[path[k]] - a))) <= capture_m
               and from_a[path[k + 1]]):
            k += 1
        if (k == len(path) - 1 and float(np.hypot(*(self.nodes[path[k]] - a))) <= capture_m
                and self.segment_clearance(a, b)[0] >= min(need, 0.0)):
            return b.copy()
        return self.nodes[path[k]].copy()

    def limit_velocity(self, position, velocity, lookahead_s):
        """The setpoint guard (module docstring): ``velocity`` if flying it straight for
        ``lookahead_s`` keeps ``hard_m`` from the boundary (or, from nearer than that,
        comes no nearer), else the allowed turn/slow-down of it with the most progress
        along it, else a flight back to ``project(position)``."""
        p = np.asarray(position, float)[:2]
        v = np.asarray(velocity, float)[:2]
        speed = float(np.hypot(*v))
        if speed < 1e-9:
            return v.copy()
        here = float(self.clearance(p))
        if here - speed * lookahead_s >= self.hard_m:
            return v.copy()          # the whole flight stays in the disc of clearance
        need = min(self.hard_m, here) - 1e-6
        if self.segment_clearance(p, p + v * lookahead_s)[0] >= need:
            return v.copy()
        angles = np.radians(GUARD_TURNS_DEG)
        c, s_ = np.cos(angles), np.sin(angles)
        turned = np.column_stack((c * v[0] + s_ * v[1], -s_ * v[0] + c * v[1]))
        cands = np.concatenate([turned * f for f in GUARD_SCALES])
        ok = self.segment_clearance(np.repeat(p[None], len(cands), 0),
                                    p + cands * lookahead_s) >= need
        if np.any(ok):
            progress = np.where(ok, cands @ (v / speed), -np.inf)
            best = int(np.argmax(progress))
            if progress[best] > 0.0 or need >= self.hard_m - 1e-6:
                return cands[best].copy()
        back = self.project(p) - p
        d = float(np.hypot(*back))
        if d < 1e-9:
            return np.zeros(2)
        return back * (min(speed, d / lookahead_s) / d)

    def lawnmower(self, spacing_m, start):
        """North-south lanes ``spacing_m`` apart over the bounding box (as
        planning.search.lawnmower), each cut to its runs at least ``inset_m`` inside and
        shortened at each end by half a spacing beyond that (at most a quarter of the
        run); lanes from the side nearer ``start``, alternating direction."""
        xmin, xmax, ymin, ymax = self.box
        n_lanes = max(1, int(math.ceil((xmax - xmin) / spacing_m)))
        step = (xmax - xmin) / n_lanes
        lanes = [xmin + (k + 0.5) * step for k in range(n_lanes)]
        if abs(start[0] - lanes[-1]) < abs(start[0] - lanes[0]):
            lanes.reverse()
        north_first = abs(start[1] - ymin) <= abs(start[1] - ymax)
        ys = np.arange(ymin, ymax + 1e-9, 0.25 * self.inset_m)
        waypoints = []
        for k, x in enumerate(lanes):
            ok = self.allowed(np.column_stack((np.full(len(ys), x), ys)))
            runs = _runs(ys, ok)
            trim = [min(max(0.5 * step - self.inset_m, 0.0), 0.25 * (hi - lo)) for lo, hi in runs]
            runs = [(lo + t, hi - t) for (lo, hi), t in zip(runs, trim)]
            upward = (k % 2 == 0) == north_first
            for lo, hi in (runs if upward else runs[::-1]):
                a, b = (lo, hi) if upward else (hi, lo)
                waypoints.append((float(x), float(a)))
                if hi > lo:
                    waypoints.append((float(x), float(b)))
        if not waypoints:
            waypoints.append(tuple(float(v) for v in self.project(start)))
        return waypoints


def _left_normal(edge):
    """Unit normal to the left of an edge vector (x east, y north)."""
    n = np.array([-edge[1], edge[0]], dtype=float)
    return n / max(float(np.hypot(*n)), 1e-12)


def _runs(ys, ok):
    """[(lo, hi)] of the consecutive stretches of ``ys`` where ``ok``."""
    runs, lo = [], None
    for y, good in zip(ys, ok):
        if good and lo is None:
            lo = y
        if good:
            hi = y
        elif lo is not None:
            runs.append((float(lo), float(hi)))
            lo = None
    if lo is not None:
        runs.append((float(lo), float(hi)))
    return runs


def _shortest_path(graph, dist_start, dist_goal):
    """Node indices of the shortest path start -> nodes -> goal (Dijkstra on a dense
    graph), [] when the goal cannot be reached."""
    n = len(dist_start)
    best = dist_start.astype(float).copy()
    prev = np.full(n, -1)
    done = np.zeros(n, dtype=bool)
    for _ in range(n):
        open_ = np.where(done, np.inf, best)
        u = int(np.argmin(open_))
        if not np.isfinite(open_[u]):
            break
        done[u] = True
        alt = best[u] + graph[u]
        better = (alt < best) & ~done
        best[better] = alt[better]
        prev[better] = u
    total = best + dist_goal
    end = int(np.argmin(total))
    if not np.isfinite(total[end]):
        return []
    path = [end]
    while prev[path[-1]] >= 0:
        path.append(int(prev[path[-1]]))
    return path[::-1]
