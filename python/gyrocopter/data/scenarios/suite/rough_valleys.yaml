# Scenario suite (docs/simulator.md "Scenario suite"): the hardest rough terrain
# Steep hills with much short-wavelength roughness (relief over 200 m inside the 1 km
# area, spectral exponent 2.5; paper_sim: 90 m, 3.2), four tags at the deepest local
# minima of this DEM, in radio shadow of the ridges around them (picked once with
# scripts/suite_valley_tags.py). The vehicle flies about 30 m above the highest ground
# within 100 m of the area.
name: rough_valleys
description: >-
  Suite: steep rough hills (relief > 200 m over 1 km, exponent 2.5), 4 tags in valleys.
seed: 1
duration_s: 900         # the suite's mission time cap (gyrocopter bench --suite)
start_time: "2026-03-01T22:00:00Z"
rssi_noise_db: 2.0

origin: {lat_deg: -34.4400, lon_deg: 148.7200, alt_m: 480.0}
area: {xmin: 0.0, xmax: 1000.0, ymin: 0.0, ymax: 1000.0}

terrain:
  type: synthetic
  resolution_m: 10.0
  relief_m: 240.0
  spectral_exponent: 2.5
  seed: 2101
  profile_points: 48

tag_defaults:
  power_dbm: 20.0
  pathloss_n: 3.0
  ref_distance_m: 1.0
  height_m: 1.0
  sigma_q_m: 1.0
  pulse_width_s: 0.018
  period_s: 1.0
  period_jitter_s: 0.005
  drift_hz_per_s: 0.2

tags:
  - {name: valley0, freq_hz: 150.020e6, x: 330.0, y: 620.0, freq_offset_hz: 310.0}
  - {name: valley1, freq_hz: 150.045e6, x: 140.0, y: 70.0, freq_offset_hz: -420.0}
  - {name: valley2, freq_hz: 150.070e6, x: 690.0, y: 840.0, freq_offset_hz: 150.0}
  - {name: valley3, freq_hz: 150.095e6, x: 750.0, y: 170.0, freq_offset_hz: -90.0}

receiver:
  samp_rate: 250000.0
  center_freq: 150.1e6
  full_scale_dbm: -20.0
  noise_floor_dbm: -59.5
  detection_snr_db: 13.0
  detector_model: hard

antenna: {pattern: default, mount_offset_deg: 0.0}

vehicle:
  x: 500.0
  y: 20.0
  altitude_m: 140.0       # ENU z: ~30 m or more above the highest ground near the area       # ENU z: ~30 m or more above the highest ground near the area
  speed_m_s: 10.0
  yaw_rate_deg_s: 40.0

estimator:
  power_dbm: 10.0
  pathloss_n: 2.0
  sigma_db: 2.0
  sigma_q_m: 1.0
  localized_det: 2.0e4
