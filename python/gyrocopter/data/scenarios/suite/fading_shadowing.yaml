# Scenario suite (docs/simulator.md "Scenario suite"): shadowing and fading
# Spatially correlated log-normal shadowing (4 dB, correlation 40 m over the
# receiver's position, one field per tag: vegetation, the collar on a moving animal)
# and Rician fading per pulse (K = 3 dB), beside paper_sim's hills and 2 dB noise; the
# estimator is told 2 dB.
name: fading_shadowing
description: >-
  Suite: 4 dB shadowing correlated over 40 m, Rician (K = 3 dB) fading per pulse.
seed: 40
duration_s: 900         # the suite's mission time cap (gyrocopter bench --suite)
start_time: "2026-03-01T22:00:00Z"
rssi_noise_db: 2.0

origin: {lat_deg: -34.4400, lon_deg: 148.7200, alt_m: 480.0}
area: {xmin: 0.0, xmax: 1000.0, ymin: 0.0, ymax: 1000.0}

terrain:
  type: synthetic
  resolution_m: 10.0
  relief_m: 90.0
  spectral_exponent: 3.2
  seed: 4001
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
  - {name: tag0, freq_hz: 150.020e6, x: 180.0, y: 820.0, freq_offset_hz: 310.0}
  - {name: tag1, freq_hz: 150.045e6, x: 760.0, y: 870.0, freq_offset_hz: -420.0}
  - {name: tag2, freq_hz: 150.070e6, x: 520.0, y: 480.0, freq_offset_hz: 150.0}
  - {name: tag3, freq_hz: 150.095e6, x: 230.0, y: 240.0, freq_offset_hz: -90.0}
  - {name: tag4, freq_hz: 150.120e6, x: 860.0, y: 180.0, freq_offset_hz: 560.0}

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
  altitude_m: 105.0       # ENU z: ~30 m or more above the highest ground near the area       # ENU z: ~30 m or more above the highest ground near the area
  speed_m_s: 10.0
  yaw_rate_deg_s: 40.0

propagation: {shadowing_sigma_db: 4.0, shadowing_corr_m: 40.0, fading: rician, rician_k_db: 3.0}

estimator:
  power_dbm: 10.0
  pathloss_n: 2.0
  sigma_db: 2.0
  sigma_q_m: 1.0
  localized_det: 2.0e4
