"""Where the package's bundled data lives (antenna tables, scenarios)."""
from __future__ import annotations

import os

PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA_DIR = os.path.join(PACKAGE_DIR, "data")


def data_path(*parts: str) -> str:
    """Absolute path of a bundled data file, e.g. data_path('antenna', 'h_antenna.csv')."""
    return os.path.join(DATA_DIR, *parts)


DEFAULT_PATTERN = data_path("antenna", "h_antenna.csv")
DEFAULT_SCENARIO = data_path("scenarios", "paper_sim.yaml")
