"""Recording formats, read and write (no GNU Radio): SigMF IQ
(``sigmf_io``), MAVLink tlogs (``tlog_io``, encoded by ``mavlink.codec``),
the simulator's ground truth (``truth``), and a recording folder opened and
checked as a whole (``recording``, ``telemetry_scan``). Replay of a real
flight reads these and never imports the simulator (docs/architecture.md).
"""
