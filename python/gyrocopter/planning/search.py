"""Search patterns flown before any tag has been heard.

A pattern is a list of ENU waypoints (x, y) inside the search area; the
planner flies them in order at its cruise speed (still gyrating, so every
pulse heard on the way is a useful pseudo-bearing measurement) and starts
again from the first when the list is exhausted.

* ``lawnmower``: parallel north-south lanes ``spacing_m`` apart, covering the
  area from the lane nearest the start.  Spacing should be below twice the
  detection range so that no tag falls between lanes.
* ``expanding_square``: the classic search-and-rescue pattern, legs of
  1, 1, 2, 2, 3, 3, ... times ``spacing_m`` turning clockwise about the start,
  clipped to the area.  Best when the tags are believed to be near launch.
"""
from __future__ import annotations

import math

SEARCH_PATTERNS = ("lawnmower", "expanding_square")


def _clip_to_area(x, y, area):
    xmin, xmax, ymin, ymax = area
    return min(max(x, xmin), xmax), min(max(y, ymin), ymax)


def lawnmower(area, start, spacing_m):
    """Boustrophedon lanes along y (north-south), ``spacing_m`` apart.

    Lanes are inset by half a spacing from the area edge (each lane covers
    +-spacing/2 on either side) and ordered from the side nearer ``start``.
    """
    xmin, xmax, ymin, ymax = area
    width = xmax - xmin
    n_lanes = max(1, int(math.ceil(width / spacing_m)))
    step = width / n_lanes
    lanes = [xmin + (k + 0.5) * step for k in range(n_lanes)]
    if abs(start[0] - lanes[-1]) < abs(start[0] - lanes[0]):
        lanes.reverse()
    y_near, y_far = (ymin, ymax) if abs(start[1] - ymin) <= abs(start[1] - ymax) else (ymax, ymin)
    inset = min(step / 2.0, (ymax - ymin) / 4.0)
    y_near += inset if y_near < y_far else -inset
    y_far += -inset if y_near < y_far else inset
    waypoints = []
    for k, x in enumerate(lanes):
        a, b = (y_near, y_far) if k % 2 == 0 else (y_far, y_near)
        waypoints.append((x, a))
        waypoints.append((x, b))
    return waypoints


def expanding_square(area, start, spacing_m):
    """Legs of 1, 1, 2, 2, 3, 3, ... x spacing, turning clockwise (N, E, S, W).

    Stops once the square encloses the area; waypoints are clipped to the
    area so the geofence never has to intervene.
    """
    xmin, xmax, ymin, ymax = (float(v) for v in area)
    x, y = _clip_to_area(float(start[0]), float(start[1]), (xmin, xmax, ymin, ymax))
    directions = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))  # N, E, S, W
    lo_x = hi_x = x
    lo_y = hi_y = y
    waypoints = []
    leg = 0
    # Stop once the unclipped square encloses the whole area: every point
    # of it has then been passed within spacing_m / 2.
    while not (lo_x <= xmin and hi_x >= xmax and lo_y <= ymin and hi_y >= ymax):
        length = (leg // 2 + 1) * spacing_m
        dx, dy = directions[leg % 4]
        x, y = x + dx * length, y + dy * length
        lo_x, hi_x, lo_y, hi_y = min(lo_x, x), max(hi_x, x), min(lo_y, y), max(hi_y, y)
        wp = _clip_to_area(x, y, (xmin, xmax, ymin, ymax))
        if not waypoints or waypoints[-1] != wp:
            waypoints.append(wp)
        leg += 1
    return waypoints


def search_waypoints(pattern, area, start, spacing_m):
    """Waypoints of the named pattern; ValueError naming ``search`` otherwise."""
    if spacing_m <= 0:
        raise ValueError(f"search_spacing_m must be > 0, got {spacing_m}")
    if pattern == "lawnmower":
        return lawnmower(area, start, spacing_m)
    if pattern == "expanding_square":
        return expanding_square(area, start, spacing_m)
    raise ValueError(f"search must be one of {SEARCH_PATTERNS}, got {pattern!r}")
