# Scenario suite (docs/simulator.md "Scenario suite"): small rough terrain for CI
# Small variant of rough_ridges for the CI test (tests/test_suite_scenarios.py): 500 m
# x 500 m of rough hills (spectral exponent 2.5), two tags in the deepest valleys of
# this DEM (local minima), a short mission; the DEM's seed was chosen among six so
# that Algorithm 1 today reports a confident miss on some seeds (the CI test's case).
name: ci_rough_small
description: >-
  Suite (CI): 500 m x 500 m rough hills (exponent 2.5), 2 tags in valleys, short mission.
seed: 41
duration_s: 400         # the suite's mission time cap (gyrocopter bench --suite)
start_time: "2026-03-01T22:00:00Z"
rssi_noise_db: 2.0

origin: {lat_deg: -34.4400, lon_deg: 148.7200, alt_m: 480.0}
area: {xmin: 0.0, xmax: 500.0, ymin: 0.0, ymax: 500.0}

terrain:
  type: synthetic
  resolution_m: 10.0
  relief_m: 160.0
  spectral_exponent: 2.5
  seed: 4107
  profile_points: 48

tag_defaults:
  power_dbm: 20.0
  pathloss_n: 3.0
  ref_distance_m: 1.0
  height_m: 1.0
  sigma_q_m: 0.5
  pulse_width_s: 0.018
  period_s: 1.0
  period_jitter_s: 0.005
  drift_hz_per_s: 0.2

tags:
  - {name: valley0, freq_hz: 150.020e6, x: 400.0, y: 290.0, freq_offset_hz: 310.0}
  - {name: valley1, freq_hz: 150.045e6, x: 180.0, y: 300.0, freq_offset_hz: -420.0}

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
  altitude_m: 125.0       # ENU z: ~30 m or more above the highest ground near the area
  speed_m_s: 10.0
  yaw_rate_deg_s: 40.0

estimator:
  power_dbm: 10.0
  pathloss_n: 2.0
  sigma_db: 2.0
  sigma_q_m: 0.5
  localized_det: 2.0e4
