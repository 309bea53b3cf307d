"""Map drawing shared by every map the module makes (matplotlib, no GNU Radio).

The mission map, the replay map, `gyrocopter monitor --map` and the QT
monitor panel draw the same things the same way:

* ENU metres, east to the right and north up, equal aspect;
* tag ``k`` in colour ``C{k mod 10}`` everywhere (pulses, track, estimate);
* an estimate as its 95 % covariance ellipse (``core.ellipse`` at the one
  confidence level, core.confidence) and a dot: solid and thick once
  localized, thin and dashed while tracking;
* the truth (simulation) as a thin dashed track with a cross;
* the vehicle path in grey, the search area dotted;
* with the geodetic origin of the ENU frame (``finish_map(origin=...)``):
  latitude/longitude ticks at round values (converted with
  core.frames.enu_to_geodetic), a scale bar, and a legend naming the truth,
  the estimate and the ellipse (95 %).

The functions draw into a matplotlib ``Axes`` the caller owns (a figure
saved as PNG, an interactive window, a QT canvas); ``agg_pyplot`` gives
pyplot on the Agg backend for files written without a display.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.confidence import CONFIDENCE_LEVEL
from ..core.ellipse import DEFAULT_N_SIGMA, covariance_ellipse
from ..core.frames import enu_to_geodetic, geodetic_to_enu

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


def draw_terrain(ax, terrain, alpha=0.6):
    """The DEM's ground height (core.terrain.Terrain) under the map, with a colour bar
    (pale enough that the tags' colours stand out on it)."""
    x0, x1, y0, y1 = terrain.extent
    im = ax.imshow(terrain.heights, origin="lower", extent=(x0, x1, y0, y1), cmap="terrain",
                   alpha=alpha)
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


def confidence_label():
    return f"{100 * CONFIDENCE_LEVEL:.0f} % ellipse"


def legend_entries(ax, truth_label=None, n_sigma=DEFAULT_N_SIGMA):
    """Legend entries (no data) naming what the marks are: the truth (with a
    ``truth_label``, e.g. "truth: track, x at the end"), the estimate (dot)
    and its ellipse (95 %), localized and tracking."""
    if truth_label:
        ax.plot([], [], color="0.3", lw=1.0, ls="--", marker="x", ms=7, label=truth_label)
    ax.plot([], [], "o", color="0.3", ms=6, label="estimate")
    level = confidence_label() if math.isclose(n_sigma, DEFAULT_N_SIGMA) else \
        f"{n_sigma:g}-sigma ellipse"
    ax.plot([], [], color="0.3", label=f"{level}, localized", **LOCALIZED_STYLE)
    ax.plot([], [], color="0.3", label=f"{level}, tracking", **TRACKING_STYLE)


def _nice_step(span, target=5, at_most=False):
    """A 1-2-5 step giving about ``target`` intervals over ``span`` (the
    smallest not below span/target; with ``at_most`` the largest not above)."""
    raw = span / max(target, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    steps = [m * mag for m in (1.0, 2.0, 5.0, 10.0)]
    if at_most:
        return max(s for s in steps if s <= raw * (1 + 1e-9))
    return min(s for s in steps if s >= raw * (1 - 1e-9))


def _deg_label(value, step, pos, neg):
    digits = max(0, -int(math.floor(math.log10(step) + 1e-9)))
    return f"{abs(value):.{digits}f}\u00b0{pos if value >= 0 else neg}"


def geodetic_ticks(ax, origin, target=7):
    """Latitude/longitude ticks at round values on the ENU axes (the map stays
    in metres; each tick sits where its meridian / parallel crosses the
    middle of the map)."""
    lat0, lon0, alt0 = (list(origin) + [0.0])[:3]
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    xm, ym = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    lat, lon, _ = enu_to_geodetic(np.array([x0, x1, xm, xm]), np.array([ym, ym, y0, y1]),
                                  np.zeros(4), lat0, lon0, alt0)
    lon_lo, lon_hi = sorted(lon[:2])
    lat_lo, lat_hi = sorted(lat[2:])
    lat_mid = 0.5 * (lat_lo + lat_hi)
    lon_mid = 0.5 * (lon_lo + lon_hi)
    step = _nice_step(max(lon_hi - lon_lo, lat_hi - lat_lo), target)
    xs, xl, ys, yl = [], [], [], []
    for k in range(int(math.ceil(lon_lo / step)), int(math.floor(lon_hi / step)) + 1):
        e, _, _ = geodetic_to_enu(lat_mid, k * step, alt0, lat0, lon0, alt0)
        xs.append(float(e))
        xl.append(_deg_label(k * step, step, "E", "W"))
    for k in range(int(math.ceil(lat_lo / step)), int(math.floor(lat_hi / step)) + 1):
        _, n, _ = geodetic_to_enu(k * step, lon_mid, alt0, lat0, lon0, alt0)
        ys.append(float(n))
        yl.append(_deg_label(k * step, step, "N", "S"))
    ax.set_xticks(xs, xl, fontsize=7)
    ax.set_yticks(ys, yl, fontsize=7)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.grid(True, color="0.85", lw=0.5, zorder=0)
    ax.set_xlabel("longitude")
    ax.set_ylabel("latitude")


def scale_bar(ax, loc="lower right"):
    """A metric scale bar of a round length (about a fifth of the map's width)."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    x0, x1 = ax.get_xlim()
    length = _nice_step(abs(x1 - x0), 5, at_most=True)
    label = f"{length / 1000:g} km" if length >= 1000 else f"{length:g} m"
    bar = AnchoredSizeBar(ax.transData, length, label, loc, pad=0.4, borderpad=0.6, sep=3,
                          frameon=True, size_vertical=abs(ax.get_ylim()[1] - ax.get_ylim()[0]) / 150,
                          fontproperties={"size": 8})
    bar.patch.set_alpha(0.8)
    ax.add_artist(bar)
    return length


def finish_map(ax, title=None, legend_loc="upper right", fontsize=8, origin=None, max_ticks=7):
    """Axis labels, equal aspect (only once something is drawn: on empty axes
    matplotlib fails on NaN limits), title and legend (when there are entries);
    with ``origin`` (lat, lon[, alt] of the ENU frame) latitude/longitude
    ticks (about ``max_ticks`` a side) and a scale bar instead of metre
    ticks. ``legend_loc`` "below" puts the legend under the map (it then
    hides nothing)."""
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    drawn = np.isfinite(ax.dataLim.get_points()).all()
    if drawn:
        ax.set_aspect("equal", adjustable="box")      # the limits stay: ticks go on them
    if title is not None:
        ax.set_title(title, fontsize=10)
    if legend_loc == "below" and ax.get_legend_handles_labels()[0]:
        # outside the map, so that it hides nothing
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=fontsize,
                  framealpha=0.8)
    elif legend_loc and ax.get_legend_handles_labels()[0]:
        ax.legend(loc=legend_loc, fontsize=fontsize, framealpha=0.8)
    if origin is not None and drawn:
        geodetic_ticks(ax, origin, max_ticks)
        scale_bar(ax)


def draw_feed(ax, path, pulses, estimates, area=None, title=None, labels=True, origin=None):
    """What a live monitor has seen (``monitor_state.MonitorState``): the
    vehicle path [(x, y)], pulses [(tag, x, y)], {tag: latest estimate}.
    ``labels``: a legend entry per tag, else the tag number beside its estimate;
    ``origin``: latitude/longitude ticks and a scale bar (``finish_map``)."""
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
    # a live panel is small: fewer ticks, so that the longitudes do not run together
    finish_map(ax, title, legend_loc="upper right" if labels else None, origin=origin, max_ticks=4)
