# Survey scenario (issue 22; docs/simulator.md "Scenario files", docs/planner.md
# "Endurance"): 24 tags on 8 petals, lines 45 deg apart from a launch point in the
# middle of a 2 km x 2 km area, 250, 450 and 650 m out, and 8 between the petals
# 350 m out (with the 24 alone one seed's single flight needed only 2.4 batteries;
# these are nearer than the farthest, so every tag stays one sortie). One flight to all of them is
# long (a petal is flown out and back, the tags pulse every 2 s and a tag counts as
# localized only at det(cov) < 5e3 m^4, an 8.4 m round belief), while every tag is
# one sortie of a 480 s battery (the farthest: 65 s out, localized, 65 s back at
# 10 m/s with the gyration's drain, and the 30 s reserve): the case where a survey
# is several flights (`gyrocopter survey survey_petals --flight-time 480 --reserve
# 30 --swap 60 --sortie-choice`). Measured with the default tracker (docs/planner.md
# "Endurance", bench_mission.py --survey): one endless flight needs 1500, 1501 and
# 1525 s on seeds 0-2, 3.1-3.2 x the 480 s battery. Everything else is survey_ring's
# (paper_sim's radio and terrain model).
#
# Units are in the key names; positions are ENU metres (x east, y north, z up)
# about `origin`; headings clockwise from north. Every key is validated on
# load (core/scenario.py); docs/simulator.md is the reference.
name: survey_petals
description: >-
  Survey: 24 tags on 8 petals (250, 450, 650 m out) and 8 between them (350 m)
  around the launch point in 2 km x 2 km, 2 s pulses, localized at det 5e3 m^4;
  one flight needs 3.1-3.2 batteries of 480 s.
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
  period_s: 2.0         # pulse period (s): a slow collar (30 per minute)
  period_jitter_s: 0.005  # uniform +- jitter of each pulse time (s)
  drift_hz_per_s: 0.2   # carrier drift (Hz/s; 60 Hz over 300 s)

tags:                   # carriers must lie inside center_freq +- samp_rate/2
  # petal k (bearing 45 k deg) holds tags 3k, 3k+1, 3k+2 at 250, 450, 650 m from the launch point
  - {name: tag0, freq_hz: 150020000.000, x: 1000.0, y: 1250.0, freq_offset_hz: 100.0}
  - {name: tag1, freq_hz: 150025161.290, x: 1000.0, y: 1450.0, freq_offset_hz: -137.0}
  - {name: tag2, freq_hz: 150030322.581, x: 1000.0, y: 1650.0, freq_offset_hz: 174.0}
  - {name: tag3, freq_hz: 150035483.871, x: 1176.8, y: 1176.8, freq_offset_hz: -211.0}
  - {name: tag4, freq_hz: 150040645.161, x: 1318.2, y: 1318.2, freq_offset_hz: 248.0}
  - {name: tag5, freq_hz: 150045806.452, x: 1459.6, y: 1459.6, freq_offset_hz: -285.0}
  - {name: tag6, freq_hz: 150050967.742, x: 1250.0, y: 1000.0, freq_offset_hz: 322.0}
  - {name: tag7, freq_hz: 150056129.032, x: 1450.0, y: 1000.0, freq_offset_hz: -359.0}
  - {name: tag8, freq_hz: 150061290.323, x: 1650.0, y: 1000.0, freq_offset_hz: 396.0}
  - {name: tag9, freq_hz: 150066451.613, x: 1176.8, y: 823.2, freq_offset_hz: -433.0}
  - {name: tag10, freq_hz: 150071612.903, x: 1318.2, y: 681.8, freq_offset_hz: 470.0}
  - {name: tag11, freq_hz: 150076774.194, x: 1459.6, y: 540.4, freq_offset_hz: -507.0}
  - {name: tag12, freq_hz: 150081935.484, x: 1000.0, y: 750.0, freq_offset_hz: 544.0}
  - {name: tag13, freq_hz: 150087096.774, x: 1000.0, y: 550.0, freq_offset_hz: -581.0}
  - {name: tag14, freq_hz: 150092258.065, x: 1000.0, y: 350.0, freq_offset_hz: 618.0}
  - {name: tag15, freq_hz: 150097419.355, x: 823.2, y: 823.2, freq_offset_hz: -655.0}
  - {name: tag16, freq_hz: 150102580.645, x: 681.8, y: 681.8, freq_offset_hz: 692.0}
  - {name: tag17, freq_hz: 150107741.935, x: 540.4, y: 540.4, freq_offset_hz: -729.0}
  - {name: tag18, freq_hz: 150112903.226, x: 750.0, y: 1000.0, freq_offset_hz: 766.0}
  - {name: tag19, freq_hz: 150118064.516, x: 550.0, y: 1000.0, freq_offset_hz: -803.0}
  - {name: tag20, freq_hz: 150123225.806, x: 350.0, y: 1000.0, freq_offset_hz: 840.0}
  - {name: tag21, freq_hz: 150128387.097, x: 823.2, y: 1176.8, freq_offset_hz: -877.0}
  - {name: tag22, freq_hz: 150133548.387, x: 681.8, y: 1318.2, freq_offset_hz: 914.0}
  - {name: tag23, freq_hz: 150138709.677, x: 540.4, y: 1459.6, freq_offset_hz: -951.0}
  # between the petals (bearing 22.5 + 45 k deg), 350 m out: tags 24-31
  - {name: tag24, freq_hz: 150143870.968, x: 1133.9, y: 1323.4, freq_offset_hz: 80.0}
  - {name: tag25, freq_hz: 150149032.258, x: 1323.4, y: 1133.9, freq_offset_hz: -117.0}
  - {name: tag26, freq_hz: 150154193.548, x: 1323.4, y: 866.1, freq_offset_hz: 154.0}
  - {name: tag27, freq_hz: 150159354.839, x: 1133.9, y: 676.6, freq_offset_hz: -191.0}
  - {name: tag28, freq_hz: 150164516.129, x: 866.1, y: 676.6, freq_offset_hz: 228.0}
  - {name: tag29, freq_hz: 150169677.419, x: 676.6, y: 866.1, freq_offset_hz: -265.0}
  - {name: tag30, freq_hz: 150174838.710, x: 676.6, y: 1133.9, freq_offset_hz: 302.0}
  - {name: tag31, freq_hz: 150180000.000, x: 866.1, y: 1323.4, freq_offset_hz: -339.0}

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
  x: 1000.0             # launch point: where the petals meet (ENU m)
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
  cw_interferer: null   # e.g. {freq_hz: 150143870.968e6, power_dbm: -95}
  impulsive: null       # e.g. {rate_hz: 5, power_dbm: -60, width_s: 1e-4}

estimator:              # what the estimator assumes (not used by the simulator)
  power_dbm: 10.0       # P_model (paper: mismatched on purpose)
  pathloss_n: 2.0       # n_model
  sigma_db: 2.0
  sigma_q_m: 2.0
  localized_det: 5.0e3  # det(cov_xy) threshold (m^4): 8.4 m round belief (survey_ring: 2e4)
