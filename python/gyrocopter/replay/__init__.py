"""Headless replay of recorded IQ (SigMF) + telemetry (MAVLink .tlog).

* ``flowgraph``: the replay flowgraph (GNU Radio; imported on use);
* ``session``: one replay start to finish and its output files.

Opening and checking a recording is ``recordings.recording``; scanning its
tlog is ``recordings.telemetry_scan``. docs/replay.md is the user
documentation; docs/architecture.md the package map.
"""
