"""Scenario simulator (no GNU Radio): scenarios, vehicle, pulse- and IQ-level
synthesis, and the recording formats (SigMF IQ, MAVLink tlog, ground truth).

Main entry points (docs/simulator.md):

* ``load_scenario``, ``default_scenario``, ``Scenario``, ``ScenarioError``
* ``MultirotorModel``, ``ScriptedPath``, ``scripted_track``
* ``PulseLevelSimulator`` (fast RSSI per pulse), ``PoseTrack``
* ``IQSynthesizer`` (complex baseband), ``generate_recording`` (SigMF + tlog
  + truth), ``load_truth``, ``write_tlog``, ``tlog_poses``, ``PoseAssembler``
"""
from .scenario import Scenario, ScenarioError, TagSpec, default_scenario, load_scenario
from .trajectory import PoseTrack, as_pose_function, pose_extrapolator
from .vehicle import (MultirotorModel, ScriptedPath, fly, scripted_path_from_scenario,
                      scripted_track, vehicle_from_scenario)
from .pulse_level import PulseLevelSimulator, batch_to_dicts, mission_detection_rate
from .iq_level import IQSynthesizer
from .recording import generate_recording, recording_paths
from .truth import load_truth
from .tlog_io import PoseAssembler, tlog_poses, write_tlog

__all__ = ["Scenario", "ScenarioError", "TagSpec", "default_scenario", "load_scenario",
           "PoseTrack", "as_pose_function", "pose_extrapolator", "MultirotorModel",
           "ScriptedPath", "fly", "scripted_path_from_scenario", "scripted_track",
           "vehicle_from_scenario", "PulseLevelSimulator", "batch_to_dicts",
           "mission_detection_rate", "IQSynthesizer", "generate_recording", "recording_paths",
           "load_truth", "PoseAssembler", "tlog_poses", "write_tlog"]
