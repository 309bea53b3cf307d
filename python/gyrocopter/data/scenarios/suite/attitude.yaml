# Scenario suite (docs/simulator.md "Scenario suite"): vehicle attitude
# The airframe leans 15 deg into its 10 m/s cruise (tan(tilt) ~ v^2), tilting the
# antenna's pattern plane, and the pattern loses 10 x 3 log10(cos e) dB off that
# plane; the poses and pulses report the lean (roll, pitch) as an autopilot would,
# and the estimator reads the bearing in the tilted plane with its azimuth-only
# pattern, not knowing the ground's height (docs/tracker.md "Attitude").
name: attitude
description: >-
  Suite: airframe tilted 15 deg at cruise, antenna pattern tilted with it.
seed: 39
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
  seed: 3901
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
  altitude_m: 80.0       # ENU z: ~30 m or more above the highest ground near the area       # ENU z: ~30 m or more above the highest ground near the area
  speed_m_s: 10.0
  yaw_rate_deg_s: 40.0
  attitude: {tilt_at_cruise_deg: 15.0, max_tilt_deg: 30.0, elevation_exponent: 3.0}

estimator:
  power_dbm: 10.0
  pathloss_n: 2.0
  sigma_db: 2.0
  sigma_q_m: 1.0
  localized_det: 2.0e4
