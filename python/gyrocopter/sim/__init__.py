"""The simulator (no GNU Radio): physics, the vehicle model, pulse- and
IQ-level synthesis and recording generation (docs/simulator.md).

Scenarios are loaded by ``core.scenario`` (replay needs them too); the
recording formats live in ``recordings``; missions in ``mission``.

Main entry points:

* ``MultirotorModel``, ``ScriptedPath``, ``scripted_track``
* ``PulseLevelSimulator`` (fast RSSI per pulse), ``PoseTrack``
* ``IQSynthesizer`` (complex baseband), ``generate_recording`` (SigMF + tlog
  + truth)
"""
from .trajectory import PoseTrack, as_pose_function, pose_extrapolator
from .vehicle import (MultirotorModel, ScriptedPath, fly, scripted_path_from_scenario,
                      scripted_track, vehicle_from_scenario)
from .pulse_level import PulseLevelSimulator, batch_to_dicts, mission_detection_rate
from .iq_level import IQSynthesizer
from .recording import generate_recording, recording_paths

__all__ = ["PoseTrack", "as_pose_function", "pose_extrapolator", "MultirotorModel",
           "ScriptedPath", "fly", "scripted_path_from_scenario", "scripted_track",
           "vehicle_from_scenario", "PulseLevelSimulator", "batch_to_dicts",
           "mission_detection_rate", "IQSynthesizer", "generate_recording", "recording_paths"]
