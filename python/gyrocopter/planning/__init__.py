"""Task-based planning (paper Algorithm 1), search patterns and geofence.

No GNU Radio here: the planner block, the closed-loop simulator and the
tests all use the same ``Planner``.
"""
from .planner import (DISCRETE_HEADINGS, PLANNER_MODES, Planner, clip_to_geofence,
                      continuous_action, discretized_action, orbit_action, predict_gaussian)
from .search import SEARCH_PATTERNS, expanding_square, lawnmower, search_waypoints

__all__ = ["Planner", "PLANNER_MODES", "DISCRETE_HEADINGS", "predict_gaussian",
           "discretized_action", "continuous_action", "orbit_action", "clip_to_geofence",
           "SEARCH_PATTERNS", "lawnmower", "expanding_square", "search_waypoints"]
