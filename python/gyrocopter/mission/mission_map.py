"""Map of a closed-loop mission: terrain, true tracks, vehicle path, estimates.

Drawn with analysis.maps (the conventions every map of the module shares;
matplotlib's Agg backend, no display needed): each tag's truth as a thin
dashed track with a cross where the tag was at the time of the estimate
shown; the estimate (the tracker's at the end, as in the tag table) as a
dot with its 95 % ellipse (core.confidence), solid once localized, dashed
while tracking; the vehicle path and the launch point. With the mission's
geodetic origin the axes carry latitude/longitude ticks and a scale bar;
the legend names truth, estimate and ellipse.
"""
from __future__ import annotations

import numpy as np

from ..analysis import maps
from ..core.files import atomic_write


def _tag_label(tag, rec):
    label = tag.get("name") or f"tag {tag['tag']}"
    if tag["localized"]:
        err = rec.get("error_m") if rec else None
        label += f": localized at {tag['time_to_localize_s']:.0f} s"
        if err is not None:
            label += f", error {err:.1f} m"
    else:
        label += ": tracking" if tag.get("final_estimate") else ": not heard"
    return label


def plot_mission(result, path, terrain=None, area=None):
    """Write a PNG map of a MissionResult (or its to_dict()) to ``path``."""
    plt = maps.agg_pyplot()
    fig = mission_figure(result, terrain, area)
    with atomic_write(path, "wb") as f:
        fig.savefig(f, format="png", bbox_inches="tight")   # the legend below the map included
    plt.close(fig)
    return path


def mission_figure(result, terrain=None, area=None):
    """The mission map as a matplotlib Figure (Agg); ``plot_mission`` saves it."""
    plt = maps.agg_pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 9.0), dpi=110)
    draw_mission(ax, result, terrain, area)
    fig.tight_layout()
    return fig


def draw_mission(ax, result, terrain=None, area=None, title=None, polygon=None):
    """Draw the mission map (module docstring) on a matplotlib Axes; ``polygon``:
    a polygon search area's [[x, y], ...] drawn beside its bounding box ``area``."""
    d = result if isinstance(result, dict) else result.to_dict()
    o = d.get("origin")
    origin = None if not o else (o["lat_deg"], o["lon_deg"], o.get("alt_m", 0.0))
    records = {r["tag"]: r for r in d.get("results") or []}
    if terrain is not None:
        maps.draw_terrain(ax, terrain)
    if area is not None:
        maps.draw_search_area(ax, area)
    if polygon is not None:
        xs, ys = [float(v[0]) for v in polygon], [float(v[1]) for v in polygon]
        ax.plot(xs + xs[:1], ys + ys[:1], color="black", lw=1.2, label="search area (polygon)")
    for tr, tag in zip(d["true_tracks"], d["tags"]):
        k = int(tag["tag"])
        est = tag["final_estimate"] or tag["estimate_at_localization"]
        x, y, t = (np.asarray(tr[key], dtype=float) for key in ("x", "y", "time"))
        maps.draw_true_track(ax, k, x, y, mark=None)
        if x.size and est is not None:          # where the tag was when it was estimated
            ax.plot([np.interp(est["time"], t, x)], [np.interp(est["time"], t, y)], "x",
                    color=maps.tag_color(k), ms=8, mew=1.5)
        if est is not None:
            maps.draw_estimate(ax, k, dict(est, localized=tag["localized"]))
        ax.plot([], [], "o-", color=maps.tag_color(k), ms=5,
                label=_tag_label(tag, records.get(k)))
    vp = d["vehicle_path"]
    if vp.get("x"):
        maps.draw_vehicle_path(ax, vp["x"], vp["y"], mark_start=True)
    maps.legend_entries(ax, "truth: track, x at the estimate's time")
    t_all = d.get("time_all_localized_s")
    if title is None:
        title = f"{d['method']} / {d['planner_mode']} planner, seed {d['seed']}"
    title += f": all localized in {t_all:.0f} s" if t_all is not None else \
        f": {d['tags_localized']}/{len(d['tags'])} localized"
    maps.finish_map(ax, title, legend_loc="below", fontsize=7, origin=origin)
