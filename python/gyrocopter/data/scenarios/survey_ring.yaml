# Survey scenario (issue 22; docs/planner.md "Endurance"): 6 tags on a ring
# 380 m around a launch point in the middle of a 2 km x 2 km area, so each is
# reachable by one sortie of a short battery (out, localize, back with the
# reserve) while one flight to all of them takes much longer: the case where a
# survey is several flights (`gyrocopter survey survey_ring --flight-time 240`).
# Everything else is paper_sim's. Measured (docs/planner.md "Endurance"):
# one endless flight localizes all six in ~240 s, so with 240 s batteries a
# survey takes 2 flights; it is not yet the issue's "single flight >= 2.5 x
# the flight time" scenario.
#
# Units are in the key names; positions are ENU metres (x east, y north, z up)
# about `origin`; headings clockwise from north. Every key is validated on
# load (core/scenario.py); docs/simulator.md is the reference.
name: survey_ring
description: >-
  Survey: 6 tags on a 380 m ring around the launch point in 2 km x 2 km,
  paper_sim's radio and terrain model; one sortie per tag or two.
seed: 1                 # master seed: terrain, tag tracks, noise (sim/pulse_level.py)
duration_s: 300         # default length of a `gyrocopter simulate` recording (s)
start_time: "2026-03-01T22:00:00Z"   # UTC of receiver time 0 (SigMF core:datetime, tlog clock)
rssi_noise_db: 2.0      # sigma of the Gaussian RSSI noise w_t (paper eq. full_rssi_meas), dB

origin:                 # geodetic origin of ENU (0, 0, 0); Boorowa NSW, the paper's DEM site
  lat_deg: -34.4400
  lon_deg: 148.7200
  alt_m: 480.0          # AMSL of the origin's ground (m); GLOBAL_POSITION_INT alt = alt_m + z

area: {xmin: 0.0, xmax: 2000.0, ymin: 0.0, ymax: 2000.0}   # search area, ENU m

terrain:
  type: synthetic       # synthetic | flat | jacksboro (matplotlib's real DEM) | geotiff (rasterio)
  resolution_m: 10.0    # DEM grid spacing (m)
  relief_m: 90.0        # highest minus lowest ground over the grid (m): hilly (max +51 m above origin)
  spectral_exponent: 3.2  # height spectrum ~ |k|^-beta; larger = smoother hills
  profile_points: 48    # terrain samples per tag-vehicle path for the knife-edge loss

tag_defaults:           # applied to every tag unless the tag overrides the key
  power_dbm: 20.0       # P_truth: reference power at ref_distance_m (dBm)
  pathloss_n: 3.0       # n_truth, path-loss exponent
  ref_distance_m: 1.0   # d0 (m)
  height_m: 1.0         # antenna height above ground (collar on an animal), m
  sigma_q_m: 2.0        # random-walk std per second (paper sigma_Q per 1 s step), m
  pulse_width_s: 0.018  # OOK pulse length (s)
  period_s: 1.0         # pulse period (s)
  period_jitter_s: 0.005  # uniform +- jitter of each pulse time (s)
  drift_hz_per_s: 0.2   # carrier drift (Hz/s; 60 Hz over 300 s)

tags:                   # carriers must lie inside center_freq +- samp_rate/2
  - {name: tag0, freq_hz: 150020000.000, x: 1190.0, y: 1329.1, freq_offset_hz: 310.0}
  - {name: tag1, freq_hz: 150050000.000, x: 1380.0, y: 1000.0, freq_offset_hz: -420.0}
  - {name: tag2, freq_hz: 150080000.000, x: 1190.0, y: 670.9, freq_offset_hz: 150.0}
  - {name: tag3, freq_hz: 150110000.000, x: 810.0, y: 670.9, freq_offset_hz: -90.0}
  - {name: tag4, freq_hz: 150140000.000, x: 620.0, y: 1000.0, freq_offset_hz: 560.0}
  - {name: tag5, freq_hz: 150170000.000, x: 810.0, y: 1329.1, freq_offset_hz: 200.0}

receiver:               # USRP B200mini-like SDR; calibration in docs/simulator.md "Levels"
  samp_rate: 250000.0   # complex samples per second
  center_freq: 150.1e6  # tuned centre frequency (Hz)
  full_scale_dbm: -20.0 # antenna-port power that reads 0 dBFS (= pulse_detector rssi_offset_db)
  noise_floor_dbm: -59.5   # noise per complex sample over samp_rate (dBm); calibrated so the
                           # scripted mission detects ~93.5% of pulses (docs/simulator.md)
  noise_figure_db: 20.0    # used only when noise_floor_dbm is null: N = -174 + NF + 10 log10(fs)
  sensitivity_dbm: null    # null: the power at which pulse E/N0 = detection_snr_db (-83.0 dBm here)
  detection_snr_db: 13.0   # pulse E/N0 (dB) needed for a detection (pulse_detector auto threshold)
  detector_model: hard     # pulse level: hard = lost below sensitivity; ideal = noncoherent P_d(E/N0)
                           # with threshold detection_snr_db + amplitude-estimate error (docs/simulator.md)
  sample_format: ci16_le   # ci16_le | cf32_le (SigMF datatype)
  freq_error_hz: 5.0    # std of the detector's carrier estimate (pulse level only), Hz

antenna:
  pattern: default      # default = H antenna (AdelaideAuto-IDLab/ConservationBots, MIT, (c) 2023 Fei Chen)
  mount_offset_deg: 0.0 # antenna boresight minus vehicle heading (deg, clockwise)
  omni_gain_db: 0.0     # gain of the omni antenna of the dual-antenna baseline (dBi)

vehicle:
  x: 1000.0             # launch point: the middle of the ring (ENU m)
  y: 1000.0
  altitude_m: 80.0      # flight height above the origin's ground (m); ~30 m above the highest hill
  yaw_deg: 0.0          # start heading (deg clockwise from north)
  speed_m_s: 10.0       # cruise speed (paper: 10 m/s)
  yaw_rate_deg_s: 40.0  # gyration rate (paper: 40 deg/s)
  max_speed_m_s: 15.0
  max_accel_m_s2: 4.0
  velocity_tau_s: 0.6
  yaw_rate_tau_s: 0.3
  max_yaw_rate_deg_s: 200.0
  telemetry_rate_hz: 25.0   # ATTITUDE/LOCAL_POSITION_NED/GLOBAL_POSITION_INT rate in the tlog
  path:                 # open-loop lawnmower over the area (the planner closes the loop)
    waypoints: [[200, 200], [1800, 200], [1800, 1800], [200, 1800]]
    loop: true
    capture_radius_m: 5.0

impairments:            # IQ-level realism; missed pulses also at pulse level
  missed_pulse_prob: 0.0
  cw_interferer: null   # e.g. {freq_hz: 150.1e6, power_dbm: -95}
  impulsive: null       # e.g. {rate_hz: 5, power_dbm: -60, width_s: 1e-4}

estimator:              # what the estimator assumes (not used by the simulator)
  power_dbm: 10.0       # P_model (paper: mismatched on purpose)
  pathloss_n: 2.0       # n_model
  sigma_db: 2.0
  sigma_q_m: 2.0
  localized_det: 2.0e4  # det(cov_xy) threshold (m^4)
