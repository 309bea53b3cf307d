"""Estimation: RSSI windows, measurement models, particle filter, multi-tag tracker.

No GNU Radio import here; the ``tracker`` and ``rssi_differencer`` blocks,
the planner, the closed-loop mission and the Monte Carlo benchmark all call
this code directly (interface: docs/tracker.md).
"""
from .measurement_models import GainTable, differenced_window_loglik  # noqa: F401
from .particle_filter import ParticleFilter  # noqa: F401
from .tracker import (DEFAULT_MODEL, MODELS, MultiTagTracker, TagFilter,  # noqa: F401
                      TrackerConfig, nees)
from .windows import RssiWindower, window_from_pulses  # noqa: F401
