"""Closed-loop missions (docs/planner.md): one set-up from a scenario, two
engines that differ only in how pulses are produced (``pulse_engine``: the
pulse-level simulator in pure Python; ``iq_engine``: the whole GNU Radio
chain on sample time), one result builder, and the mission map.
"""
