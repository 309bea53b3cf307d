"""How long one sortie takes: out to the tags it works on, their localization, home.

A sortie has a budget of flight seconds (the flight time left less the reserve,
planning.planner.Planner ``_plan_reserve``); the planner works on a tag only
while ``sortie_flight_s`` of a sortie to it fits that budget
(planning.planner.Planner ``_choose_sortie``, docs/planner.md "Endurance"):
from the vehicle to within ``reach_m`` of the tag (``work_s`` seconds of
localization there), then home, every leg straight at cruise speed and
shortened by the reach at each tag (a tag is localized from a distance, not at
its mean).
"""
from __future__ import annotations

import numpy as np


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
