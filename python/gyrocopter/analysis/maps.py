"""Map drawing shared by every map the module makes (matplotlib, no GNU Radio).

The mission map, the replay map, `gyrocopter monitor --map` and the QT
monitor panel draw the same things the same way:

* ENU metres, east to the right and north up, equal aspect;
* tag ``k`` in colour ``C{k mod 10}`` everywhere (pulses, track, estimate);
* an estimate as its n-sigma covariance ellipse (``core.ellipse``, 2 sigma
  by default) and a marker: solid and thick once localized, thin and dashed
  while tracking;
* the vehicle path in grey, the search area dotted.

The functions draw into a matplotlib ``Axes`` the caller owns (a figure
saved as PNG, an interactive window, a QT canvas); ``agg_pyplot`` gives
pyplot on the Agg backend for files written without a display.
"""
from __future__ import annotations

import numpy as np

from ..core.ellipse import DEFAULT_N_SIGMA, covariance_ellipse

LOCALIZED_STYLE = {"ls": "-", "lw": 2.0}
TRACKING_STYLE = {"ls": "--", "lw": 1.0}
VEHICLE_COLOR = "0.6"
AREA_STYLE = {"ls": ":", "color": "0.5", "lw": 0.8}


def agg_pyplot():
    """matplotlib.pyplot on the Agg backend (PNG files, no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def tag_color(tag):
    """The colour of tag ``tag`` on every map."""
    return f"C{int(tag) % 10}"


def estimate_style(localized):
    """Line style of an estimate's ellipse: localized or still tracking."""
    return dict(LOCALIZED_STYLE if localized else TRACKING_STYLE)


def draw_search_area(ax, area, label="search area"):
    """The search area (xmin, xmax, ymin, ymax) as a dotted rectangle."""
    xmin, xmax, ymin, ymax = area
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], label=label,
            **AREA_STYLE)


def draw_terrain(ax, terrain):
    """The DEM's ground height (core.terrain.Terrain) under the map, with a colour bar."""
    x0, x1, y0, y1 = terrain.extent
    im = ax.imshow(terrain.heights, origin="lower", extent=(x0, x1, y0, y1), cmap="terrain",
                   alpha=0.75)
    ax.figure.colorbar(im, ax=ax, shrink=0.8, label="ground height (m)")
    return im


def draw_vehicle_path(ax, x, y, label="vehicle", mark_start=False, mark_end=False):
    """The vehicle's path; ``mark_start`` a square at the launch point,
    ``mark_end`` a triangle where it is now."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size == 0:
        return
    ax.plot(x, y, color=VEHICLE_COLOR, lw=0.8, label=label)
    if mark_start:
        ax.plot(x[:1], y[:1], "ks", ms=7, mfc="none", label="launch")
    if mark_end:
        ax.plot(x[-1:], y[-1:], "k^", ms=8)


def draw_pulses(ax, tags, x, y, size=4):
    """Pulses heard, at the vehicle's position, in their tag's colour."""
    tags = np.asarray(tags, dtype=int)
    if tags.size == 0:
        return
    ax.scatter(x, y, s=size, c=[tag_color(t) for t in tags], alpha=0.5)


def draw_true_track(ax, tag, x, y, mark="end"):
    """A tag's true track (simulation), dashed; ``mark`` "start" (circle) or "end" (cross)."""
    c = tag_color(tag)
    ax.plot(x, y, color=c, lw=1.0, ls="--")
    if mark == "start":
        ax.plot(x[:1], y[:1], "o", color=c, ms=5, mfc="none")
    elif mark == "end":
        ax.plot(x[-1:], y[-1:], "x", color=c, ms=8)


def draw_estimate(ax, tag, estimate, label=None, n_sigma=DEFAULT_N_SIGMA, annotate=False):
    """An estimate dict (x, y, cov, localized): its ellipse and a marker."""
    c = tag_color(tag)
    ell = covariance_ellipse(estimate["cov"], n_sigma, closed=True)
    ax.plot(estimate["x"] + ell[0], estimate["y"] + ell[1], color=c,
            **estimate_style(estimate["localized"]))
    ax.plot(estimate["x"], estimate["y"], "o", color=c, ms=6, label=label)
    if annotate:
        ax.annotate(str(tag), (estimate["x"], estimate["y"]))


def legend_entries(ax, truth_label=None, n_sigma=DEFAULT_N_SIGMA):
    """Legend entries (no data) explaining the ellipse styles and, with a
    ``truth_label`` (e.g. "true track (x: end)"), the true tracks."""
    if truth_label:
        ax.plot([], [], color="0.3", lw=1.0, ls="--", label=truth_label)
    ax.plot([], [], color="0.3", label=f"{n_sigma:g}-sigma, localized", **LOCALIZED_STYLE)
    ax.plot([], [], color="0.3", label=f"{n_sigma:g}-sigma, tracking", **TRACKING_STYLE)


def finish_map(ax, title=None, legend_loc="upper right", fontsize=8):
    """Axis labels, equal aspect (only once something is drawn: on empty axes
    matplotlib fails on NaN limits), title and legend (when there are entries)."""
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    if np.isfinite(ax.dataLim.get_points()).all():
        ax.set_aspect("equal", adjustable="box")
    if title is not None:
        ax.set_title(title, fontsize=10)
    if legend_loc and ax.get_legend_handles_labels()[0]:
        ax.legend(loc=legend_loc, fontsize=fontsize, framealpha=0.8)


def draw_feed(ax, path, pulses, estimates, area=None, title=None, labels=True):
    """What a live monitor has seen (``monitor_state.MonitorState``): the
    vehicle path [(x, y)], pulses [(tag, x, y)], {tag: latest estimate}.
    ``labels``: a legend entry per tag, else the tag number beside its estimate."""
    ax.clear()
    if area is not None:
        draw_search_area(ax, area)
    if len(path):
        xy = np.asarray(path, dtype=float)
        draw_vehicle_path(ax, xy[:, 0], xy[:, 1], mark_end=True)
    if len(pulses):
        p = np.asarray(pulses, dtype=float)
        draw_pulses(ax, p[:, 0], p[:, 1], p[:, 2])
    for k, e in sorted(estimates.items()):
        label = f"tag {k}" + (" localized" if e["localized"] else "") if labels else None
        draw_estimate(ax, k, e, label=label, annotate=not labels)
    finish_map(ax, title, legend_loc="upper right" if labels else None)
