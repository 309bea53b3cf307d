# Scenario suite (docs/simulator.md "Scenario suite"): small fast tags for CI
# Small variant of fast_tags for the CI test (tests/test_suite_scenarios.py): 500 m x
# 500 m of paper_sim-like hills, two tags random-walking at 5 m per sqrt(s), a short
# mission.
name: ci_fast_small
description: >-
  Suite (CI): 500 m x 500 m, 2 tags at 5 m per sqrt(s), short mission.
seed: 42
duration_s: 400         # the suite's mission time cap (gyrocopter bench --suite)
start_time: "2026-03-01T22:00:00Z"
rssi_noise_db: 2.0

origin: {lat_deg: -34.4400, lon_deg: 148.7200, alt_m: 480.0}
area: {xmin: 0.0, xmax: 500.0, ymin: 0.0, ymax: 500.0}

terrain:
  type: synthetic
  resolution_m: 10.0
  relief_m: 50.0
  spectral_exponent: 3.2
  seed: 4201
  profile_points: 48

tag_defaults:
  power_dbm: 20.0
  pathloss_n: 3.0
  ref_distance_m: 1.0
  height_m: 1.0
  sigma_q_m: 5.0
  pulse_width_s: 0.018
  period_s: 1.0
  period_jitter_s: 0.005
  drift_hz_per_s: 0.2

tags:
  - {name: tag0, freq_hz: 150.020e6, x: 120.0, y: 380.0, freq_offset_hz: 310.0}
  - {name: tag1, freq_hz: 150.045e6, x: 390.0, y: 140.0, freq_offset_hz: -420.0}

receiver:
  samp_rate: 250000.0
  center_freq: 150.1e6
  full_scale_dbm: -20.0
  noise_floor_dbm: -59.5
  detection_snr_db: 13.0
  detector_model: hard

antenna: {pattern: default, mount_offset_deg: 0.0}

vehicle:
  x: 250.0
  y: 10.0
  altitude_m: 80.0       # ENU z: ~30 m or more above the highest ground near the area
  speed_m_s: 10.0
  yaw_rate_deg_s: 40.0

estimator:
  power_dbm: 10.0
  pathloss_n: 2.0
  sigma_db: 2.0
  sigma_q_m: 5.0
  localized_det: 2.0e4
