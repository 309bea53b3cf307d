#
# Copyright 2026 gr-gyrocopter developers.
#
# SPDX-License-Identifier: GPL-3.0-or-later
#
"""gr-gyrocopter: find radio-tagged animals with a gyrating multirotor.

Blocks (thin GNU Radio adapters over the algorithms in core/, sim/,
estimation/, planning/ and analysis/, which import no GNU Radio):

* pulse_detector (C++): matched-filter OOK pulse detector with yaw tagging
* tag_state (each tag's carrier, drift, period and collar rate from its pulses)
* rssi_differencer, tracker, planner, mavlink_telemetry, mavlink_commander,
  gcs_reporter (tag reports for the ground station)
* simulation and replay: rf_simulator_source, vehicle_simulator,
  sigmf_source, sigmf_sink, flight_record (one folder per flight), stream_clock, jsonl_sink, json_pub_sink (JSON over ZMQ),
  qt_monitor (Qt), web_map (live map in the browser)
"""
import importlib

from .core.version import __version__  # noqa: F401  (CMakeLists.txt's VERSION_MAJOR.API.ABI)

try:
    from .gyrocopter_python import *  # noqa: F401,F403  (C++ blocks)
except ModuleNotFoundError as _exc:  # pure-Python use from a source tree
    if "gyrocopter_python" not in str(_exc):
        raise

# Python blocks: each module defines a block class of the same name. They are
# imported lazily, so `import gnuradio.gyrocopter` stays cheap and a block
# whose optional dependency is missing fails only when it is used.
_PYTHON_BLOCKS = ("rssi_differencer", "tracker", "planner", "mavlink_telemetry",
                  "mavlink_commander", "rf_simulator_source", "vehicle_simulator",
                  "sigmf_source", "sigmf_sink", "stream_clock", "jsonl_sink", "qt_monitor",
                  "json_pub_sink", "web_map", "gcs_reporter", "flight_record", "tag_state")


def __getattr__(name):
    if name in _PYTHON_BLOCKS:
        module = importlib.import_module(f".{name}_block", __name__)
        return getattr(module, name)
    raise AttributeError(f"module 'gnuradio.gyrocopter' has no attribute '{name}'")
