"""Scenario simulator (no GNU Radio): scenarios, vehicle, pulse- and IQ-level
synthesis, and the recording formats (SigMF IQ, MAVLink tlog, ground truth).

Main entry points (docs/simulator.md):

* ``load_scenario``, ``default_scenario``, ``Scenario``, ``ScenarioError``
* ``MultirotorModel``, ``ScriptedPath``, ``scripted_track``
* ``PulseLevelSimulator`` (fast RSSI per pulse), ``PoseTrack``
"""
from .scenario import Scenario, ScenarioError, TagSpec, default_scenario, load_scenario
from .trajectory import PoseTrack, as_pose_function, pose_extrapolator
from .vehicle import (MultirotorModel, ScriptedPath, fly, scripted_path_from_scenario,
                      scripted_track, vehicle_from_scenario)
from .pulse_level import PulseLevelSimulator, mission_detection_rate

__all__ = ["Scenario", "ScenarioError", "TagSpec", "default_scenario", "load_scenario",
           "PoseTrack", "as_pose_function", "pose_extrapolator", "MultirotorModel",
           "ScriptedPath", "fly", "scripted_path_from_scenario", "scripted_track",
           "vehicle_from_scenario", "PulseLevelSimulator", "mission_detection_rate"]
