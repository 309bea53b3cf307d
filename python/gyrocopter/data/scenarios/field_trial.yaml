# GyroCopter paper field trials (Inman Valley, SA; "Multiple RF Source
# Localization Field Tests"): 4 stationary tags in 40.86 ha of hilly terrain,
# vehicle at 5.5 m/s gyrating at 40 deg/s, sigma = 5 dB (the paper's model
# sigma, which absorbs the antenna-model error; here the truth noise).
# The terrain is a real DEM (matplotlib's Jacksboro sample, a window with
# 80 m of relief), not the Inman Valley one. Keys as in paper_sim.yaml;
# reference in docs/simulator.md.
name: field_trial
description: >-
  Paper field trial: 4 stationary tags, 40.86 ha (639.2 m x 639.2 m),
  real-DEM hills, 5.5 m/s, 40 deg/s, sigma = 5 dB.
seed: 7
duration_s: 300
start_time: "2026-03-02T01:30:00Z"
rssi_noise_db: 5.0

origin: {lat_deg: -35.4700, lon_deg: 138.4700, alt_m: 150.0}   # Inman Valley, SA
area: {xmin: 0.0, xmax: 639.2, ymin: 0.0, ymax: 639.2}        # 40.86 ha

terrain:
  type: jacksboro       # real DEM shipped with matplotlib (USGS 3 arc-second)
  row: 280              # window's south-west cell in the DEM (counted from its south-west)
  col: 200
  relief_scale: 1.0     # 80 m of relief in this window, highest +39 m above origin
  profile_points: 32

tag_defaults:
  power_dbm: 20.0
  pathloss_n: 3.0
  ref_distance_m: 1.0
  height_m: 0.5         # tags on the ground
  sigma_q_m: 0.0        # stationary during the trials
  pulse_width_s: 0.018
  period_s: 1.0
  period_jitter_s: 0.005
  drift_hz_per_s: 0.1

tags:
  - {name: source1, freq_hz: 150.030e6, x: 120.0, y: 540.0, freq_offset_hz: 220.0}
  - {name: source2, freq_hz: 150.070e6, x: 520.0, y: 560.0, freq_offset_hz: -310.0}
  - {name: source3, freq_hz: 150.120e6, x: 470.0, y: 130.0, freq_offset_hz: 80.0}
  - {name: source4, freq_hz: 150.160e6, x: 200.0, y: 250.0, freq_offset_hz: -150.0}

receiver:
  samp_rate: 250000.0
  center_freq: 150.1e6
  full_scale_dbm: -20.0
  noise_floor_dbm: -60.5   # calibrated: scripted mission detects ~93% (docs/simulator.md)
  noise_figure_db: 20.0
  sensitivity_dbm: null    # from detection_snr_db
  detection_snr_db: 13.0
  detector_model: hard     # hard | ideal (see paper_sim.yaml)
  sample_format: ci16_le
  freq_error_hz: 5.0

antenna: {pattern: default, mount_offset_deg: 0.0, omni_gain_db: 0.0}

vehicle:
  x: 320.0              # start in the middle of the site
  y: 20.0
  altitude_m: 70.0      # ~30 m above the highest ground
  yaw_deg: 0.0
  speed_m_s: 5.5
  yaw_rate_deg_s: 40.0
  max_speed_m_s: 10.0
  max_accel_m_s2: 3.0
  velocity_tau_s: 0.6
  yaw_rate_tau_s: 0.3
  max_yaw_rate_deg_s: 200.0
  telemetry_rate_hz: 25.0
  path:
    waypoints: [[320, 20], [600, 40], [600, 320], [40, 320], [40, 600], [600, 600]]
    loop: true
    capture_radius_m: 5.0

impairments: {missed_pulse_prob: 0.0, cw_interferer: null, impulsive: null}

estimator:
  power_dbm: 10.0
  pathloss_n: 2.0
  sigma_db: 5.0
  sigma_q_m: 0.5
  localized_det: 2.0e4
