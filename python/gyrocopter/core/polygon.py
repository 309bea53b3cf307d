"""Polygon search areas (core.scenario ``area.polygon``): point tests, vectorised.

A polygon is a list of [x, y] vertices (ENU m) of a simple polygon, closed
implicitly; the scenario checks that its edges do not cross.
"""
from __future__ import annotations

import numpy as np


def point_in_polygon(x, y, polygon):
    """True where (x, y) lies inside the polygon [[x, y], ...] (even-odd rule), vectorised."""
    px = np.asarray(x, dtype=float)[..., None]
    py = np.asarray(y, dtype=float)[..., None]
    v = np.asarray(polygon, dtype=float)
    x0, y0 = v[:, 0], v[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(crosses & (px < xint), axis=-1) % 2 == 1


def distance_to_polygon_edge(x, y, polygon):
    """Distance (m) from (x, y) to the nearest edge of the polygon, vectorised."""
    px = np.asarray(x, dtype=float)[..., None]
    py = np.asarray(y, dtype=float)[..., None]
    v = np.asarray(polygon, dtype=float)
    ax, ay = v[:, 0], v[:, 1]
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    dx, dy = bx - ax, by - ay
    t = np.clip(((px - ax) * dx + (py - ay) * dy) / np.maximum(dx * dx + dy * dy, 1e-12), 0, 1)
    return np.min(np.hypot(px - (ax + t * dx), py - (ay + t * dy)), axis=-1)


def in_polygon_or_margin(x, y, polygon, margin_m=0.0):
    """True where (x, y) is inside the polygon or within margin_m of its edge."""
    inside = point_in_polygon(x, y, polygon)
    if margin_m > 0.0:
        inside = inside | (distance_to_polygon_edge(x, y, polygon) <= margin_m)
    return inside


def parse_polygons_enu(text, name):
    """Polygons from one option string (the flowgraphs' ``area_polygon_enu`` /
    ``no_fly_enu``, what ``format_polygons_enu`` writes): vertices ``x,y`` (ENU m)
    separated by ``;``, polygons by ``|``; [] for an empty string. ValueError naming
    ``name`` for a vertex that is not two finite numbers or a polygon of < 3 vertices."""
    polygons = []
    for j, part in enumerate(p for p in str(text).split("|") if p.strip()):
        poly = []
        for vertex in (v for v in part.split(";") if v.strip()):
            try:
                xy = [float(c) for c in vertex.split(",")]
            except ValueError:
                xy = []
            if len(xy) != 2 or not all(np.isfinite(xy)):
                raise ValueError(f"{name}: polygon {j}: vertex {vertex.strip()!r} is not 'x,y' "
                                 f"(two finite numbers, ENU m)")
            poly.append(xy)
        if len(poly) < 3:
            raise ValueError(f"{name}: polygon {j} has {len(poly)} vertices, needs at least 3")
        polygons.append(poly)
    return polygons


def format_polygons_enu(polygons):
    """The option string of polygons [[[x, y], ...], ...] (``parse_polygons_enu``), to 0.1 m."""
    return "|".join(";".join(f"{float(x):.1f},{float(y):.1f}" for x, y in poly)
                    for poly in polygons)
