#!/usr/bin/env python3
"""Pick tag positions in the valleys of a scenario's DEM (run once per suite scenario).

The rough-terrain scenarios of the suite (python/gyrocopter/data/scenarios/suite/,
docs/simulator.md "Scenario suite") put their tags at local minima of their own
synthetic DEM, in radio shadow of the surrounding hills. This script builds the
scenario's terrain exactly as the simulator does (sim.pulse_level.PulseLevelSimulator)
and prints the deepest local minima (a cell lower than every cell within
``--radius`` m), deepest first, at least ``--separation`` m apart and ``--inset`` m
inside the area, with each one's depth (the mean ground height on a ring of
``--ring`` m around it minus its own) and the relief and highest ground of the area
(the vehicle's altitude must clear it). The positions are then written into the
scenario's yaml by hand, so the scenario does not depend on this script.

  python3 scripts/suite_valley_tags.py suite/rough_valleys -n 4
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))

from gyrocopter.core.scenario import load_scenario  # noqa: E402
from gyrocopter.sim.pulse_level import PulseLevelSimulator  # noqa: E402


def local_minima(terrain, area, radius_m, inset_m):
    """(x, y, height) of every grid cell lower than all cells within radius_m."""
    from scipy.ndimage import minimum_filter
    h = terrain.heights
    size = 2 * int(math.ceil(radius_m / terrain.resolution_m)) + 1
    is_min = h <= minimum_filter(h, size=size, mode="nearest")
    iy, ix = np.nonzero(is_min)
    x = terrain.x0 + ix * terrain.resolution_m
    y = terrain.y0 + iy * terrain.resolution_m
    xmin, xmax, ymin, ymax = area
    keep = ((x >= xmin + inset_m) & (x <= xmax - inset_m)
            & (y >= ymin + inset_m) & (y <= ymax - inset_m))
    return x[keep], y[keep], h[iy[keep], ix[keep]]


def ring_depth(terrain, x, y, ring_m):
    """Mean ground height on a circle of ring_m about (x, y) minus the height there."""
    a = np.linspace(0.0, 2 * math.pi, 36, endpoint=False)
    return float(np.mean(terrain.height(x + ring_m * np.cos(a), y + ring_m * np.sin(a)))
                 - terrain.height(np.array([x]), np.array([y]))[0])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("-n", type=int, default=4, help="tags to place")
    p.add_argument("--radius", type=float, default=60.0)
    p.add_argument("--ring", type=float, default=150.0)
    p.add_argument("--separation", type=float, default=250.0)
    p.add_argument("--inset", type=float, default=60.0)
    args = p.parse_args(argv)
    sc = load_scenario(args.scenario)
    terrain = PulseLevelSimulator(sc).terrain
    area = sc.area.as_tuple()
    xs = np.arange(area[0], area[1] + 1e-9, terrain.resolution_m)
    ys = np.arange(area[2], area[3] + 1e-9, terrain.resolution_m)
    gx, gy = np.meshgrid(xs, ys)
    inside = terrain.height(gx, gy)
    print(f"area relief {inside.max() - inside.min():.1f} m, highest ground "
          f"{inside.max():+.1f} m, lowest {inside.min():+.1f} m above the origin")
    x, y, h = local_minima(terrain, area, args.radius, args.inset)
    depth = np.array([ring_depth(terrain, a, b, args.ring) for a, b in zip(x, y)])
    chosen = []
    for i in np.argsort(-depth):
        if all(math.hypot(x[i] - x[j], y[i] - y[j]) >= args.separation for j in chosen):
            chosen.append(i)
        if len(chosen) == args.n:
            break
    for j in chosen:
        print(f"x: {x[j]:.0f}, y: {y[j]:.0f}   # ground {h[j]:+.1f} m, {depth[j]:.1f} m below "
              f"its {args.ring:.0f} m ring")
    return 0


if __name__ == "__main__":
    sys.exit(main())
