"""Map of a closed-loop mission: terrain, true tracks, vehicle path, estimates.

Uses matplotlib's Agg backend (no display needed). The covariance ellipses
are 2-sigma (86 % for 2 degrees of freedom) of each tag's estimate at
localization (solid) or final estimate if never localized (dashed).
"""
from __future__ import annotations

import numpy as np


def covariance_ellipse(cov, n_sigma=2.0, n_points=72):
    """(2, n_points) outline of the n-sigma ellipse of a 2x2 covariance, centred at 0."""
    cov = np.asarray(cov, dtype=float).reshape(2, 2)
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    vals = np.clip(vals, 0.0, None)
    a = np.linspace(0.0, 2.0 * np.pi, n_points)
    circle = np.vstack([np.cos(a), np.sin(a)])
    return vecs @ (n_sigma * np.sqrt(vals)[:, None] * circle)


def plot_mission(result, path, terrain=None, area=None):
    """Write a PNG map of a MissionResult (or its to_dict()) to ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = result if isinstance(result, dict) else result.to_dict()
    fig, ax = plt.subplots(figsize=(8, 7), dpi=110)
    if terrain is not None:
        x0, x1, y0, y1 = terrain.extent
        im = ax.imshow(terrain.heights, origin="lower", extent=(x0, x1, y0, y1), cmap="terrain",
                       alpha=0.75)
        fig.colorbar(im, ax=ax, shrink=0.8, label="ground height (m)")
    if area is not None:
        xmin, xmax, ymin, ymax = area
        ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k--", lw=0.8,
                label="search area")
    colors = plt.cm.tab10(np.arange(max(1, len(d["tags"]))) % 10)
    for tr, tag, c in zip(d["true_tracks"], d["tags"], colors):
        ax.plot(tr["x"], tr["y"], "-", color=c, lw=1.2)
        ax.plot(tr["x"][:1], tr["y"][:1], "o", color=c, ms=5, mfc="none")
        est = tag["estimate_at_localization"] or tag["final_estimate"]
        if est is not None:
            e = covariance_ellipse(est["cov"])
            style = "-" if tag["localized"] else "--"
            ax.plot(est["x"] + e[0], est["y"] + e[1], style, color=c, lw=1.5)
            ax.plot(est["x"], est["y"], "x", color=c, ms=8, mew=2)
        label = tag.get("name") or f"tag {tag['tag']}"
        if tag["localized"]:
            label += f": {tag['time_to_localize_s']:.0f} s, {tag['error_m']:.1f} m"
        else:
            label += ": not localized"
        ax.plot([], [], "-", color=c, label=label)
    vp = d["vehicle_path"]
    if vp.get("x"):
        ax.plot(vp["x"], vp["y"], "k-", lw=0.9, alpha=0.8, label="vehicle")
        ax.plot(vp["x"][:1], vp["y"][:1], "ks", ms=7, mfc="none", label="launch")
    t_all = d.get("time_all_localized_s")
    title = f"{d['method']} / {d['planner_mode']} planner, seed {d['seed']}"
    title += f": all localized in {t_all:.0f} s" if t_all is not None else \
        f": {d['tags_localized']}/{len(d['tags'])} localized"
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
