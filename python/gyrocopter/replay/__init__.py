"""Headless replay of recorded IQ (SigMF) + telemetry (MAVLink .tlog).

* ``recording``: open and check a recording (no GNU Radio);
* ``telemetry``: scan a .tlog for coverage, gaps and pose times (no GNU Radio);
* ``flowgraph``: the replay flowgraph (GNU Radio; imported on use);
* ``session``: one replay start to finish and its output files.

docs/replay.md is the user documentation.
"""
from .recording import Recording, RecordingError, open_recording  # noqa: F401
from .telemetry import TelemetryError, TelemetryScan, scan_tlog  # noqa: F401
