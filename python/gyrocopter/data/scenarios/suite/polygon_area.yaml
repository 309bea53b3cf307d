# Scenario suite (docs/simulator.md "Scenario suite"): a non-rectangular area
# An irregular hexagon of ~82 ha (a paddock between a creek and a road), paper_sim's
# hills, five tags random-walking at 2 m per sqrt(s) inside it; the planner and the
# tracker's prior take its bounding box (1.2 km x 900 m).
name: polygon_area
description: >-
  Suite: irregular hexagonal area (~82 ha) in a 1.2 km x 900 m box, 5 tags.
seed: 35
duration_s: 900         # the suite's mission time cap (gyrocopter bench --suite)
start_time: "2026-03-01T22:00:00Z"
rssi_noise_db: 2.0

origin: {lat_deg: -34.4400, lon_deg: 148.7200, alt_m: 480.0}
area:
  polygon: [[0, 250], [450, 0], [1200, 120], [1100, 700], [600, 900], [80, 800]]

terrain:
  type: synthetic
  resolution_m: 10.0
  relief_m: 90.0
  spectral_exponent: 3.2
  seed: 3501
  profile_points: 48

tag_defaults:
  power_dbm: 20.0
  pathloss_n: 3.0
  ref_distance_m: 1.0
  height_m: 1.0
  sigma_q_m: 2.0
  pulse_width_s: 0.018
  period_s: 1.0
  period_jitter_s: 0.005
  drift_hz_per_s: 0.2

tags:
  - {name: tag0, freq_hz: 150.020e6, x: 250.0, y: 600.0, freq_offset_hz: 310.0}
  - {name: tag1, freq_hz: 150.045e6, x: 700.0, y: 750.0, freq_offset_hz: -420.0}
  - {name: tag2, freq_hz: 150.070e6, x: 600.0, y: 350.0, freq_offset_hz: 150.0}
  - {name: tag3, freq_hz: 150.095e6, x: 1000.0, y: 300.0, freq_offset_hz: -90.0}
  - {name: tag4, freq_hz: 150.120e6, x: 300.0, y: 300.0, freq_offset_hz: 560.0}

receiver:
  samp_rate: 250000.0
  center_freq: 150.1e6
  full_scale_dbm: -20.0
  noise_floor_dbm: -59.5
  detection_snr_db: 13.0
  detector_model: hard

antenna: {pattern: default, mount_offset_deg: 0.0}

vehicle:
  x: 450.0
  y: 40.0
  altitude_m: 85.0       # ENU z: ~30 m or more above the highest ground near the area       # ENU z: ~30 m or more above the highest ground near the area
  speed_m_s: 10.0
  yaw_rate_deg_s: 40.0

estimator:
  power_dbm: 10.0
  pathloss_n: 2.0
  sigma_db: 2.0
  sigma_q_m: 2.0
  localized_det: 2.0e4
