id: gyrocopter_tracker
label: Tracker (per-tag particle filters)
category: '[GyroCopter]'
flags: [python]

parameters:
- id: model
  label: Model
  dtype: enum
  default: pseudo_bearing
  options: [pseudo_bearing, pseudo_bearing_rolling, pseudo_bearing_disjoint, pseudo_bearing_offset,
            rssi, bearing, dual_antenna]
  option_labels: [Pseudo-bearing (default), Pseudo-bearing rolling (paper), Pseudo-bearing disjoint,
                  Pseudo-bearing offset filter, RSSI-only, Rotation-for-bearing, Dual antenna]
- id: n_particles
  label: Particles per tag
  dtype: int
  default: '10000'
- id: area
  label: Area (xmin, xmax, ymin, ymax) m
  dtype: real_vector
  default: (0.0, 1000.0, 0.0, 1000.0)
- id: sigma_db
  label: RSSI noise sigma (dB)
  dtype: real
  default: '2.0'
- id: sigma_q
  label: Random walk sigma_Q (m/sqrt(s))
  dtype: real
  default: '2.0'
- id: pattern
  label: Antenna pattern
  dtype: string
  default: default
- id: localized_det
  label: Localized det threshold (m^4)
  dtype: real
  default: '2e4'
- id: seed
  label: Seed (-1 random)
  dtype: int
  default: '-1'
- id: m
  label: Window length m (pulses)
  dtype: int
  default: '4'
- id: max_gap
  label: Max gap (s)
  dtype: real
  default: '2.5'
- id: offset_drift_db
  label: Offset drift (dB/sqrt(s))
  dtype: real
  default: '1.3'
  hide: part
- id: rssi_power_dbm
  label: RSSI model P at 1 m (dB)
  dtype: real
  default: '10.0'
  hide: part
- id: rssi_pathloss_n
  label: RSSI model path-loss n
  dtype: real
  default: '2.0'
  hide: part
- id: rssi_d0
  label: RSSI model reference distance d0 (m)
  dtype: real
  default: '1.0'
  hide: part
- id: tag_z
  label: Tag height (m)
  dtype: real
  default: '0.0'
  hide: part
- id: omni_gain_db
  label: Omni gain (dB)
  dtype: real
  default: '0.0'
  hide: part
- id: outlier_prob
  label: Outlier probability
  dtype: real
  default: '0.01'
  hide: part
- id: n_tags
  label: Number of tags (0 any)
  dtype: int
  default: '0'
  hide: part
- id: max_late_s
  label: Max lateness (s)
  dtype: real
  default: '10.0'
  hide: part
- id: noise_scale_window
  label: Noise scale window (pulses, 0 off)
  dtype: int
  default: '30'
  hide: part
- id: consistency_window
  label: Consistency test window (pulses, 0 off)
  dtype: int
  default: '20'
  hide: part
- id: silence_range_m
  label: Not-heard half-detection range (m, 0 off)
  dtype: real
  default: '200.0'
  hide: part
- id: silence_period_s
  label: Tag pulse period for not-heard (s)
  dtype: real
  default: '1.0'
  hide: part
- id: silence_delay_s
  label: Not-heard delay after a pose (s)
  dtype: real
  default: '2.0'
  hide: part
- id: boresight_sd_deg
  label: Boresight error prior sd (deg, 0 off)
  dtype: real
  default: '5.0'
  hide: part
- id: boresight_shared
  label: Boresight shared between tags
  dtype: bool
  default: 'False'
  options: ['True', 'False']
  option_labels: ['Yes', 'No']
  hide: part
- id: offset_rate_sd_db_s
  label: Offset rate prior sd (dB/s, 0 off)
  dtype: real
  default: '1.0'
  hide: part
- id: offset_rate_drift
  label: Offset rate drift (dB/s per sqrt(s))
  dtype: real
  default: '0.3'
  hide: part
- id: resume_from
  label: Resume from (record or file)
  dtype: string
  default: ''
  hide: part
- id: checkpoint_path
  label: Checkpoint file
  dtype: string
  default: ''
  hide: part
- id: checkpoint_s
  label: Checkpoint period (s)
  dtype: real
  default: '5.0'
  hide: part
- id: clock_epoch
  label: Clock epoch (UNIX s of time 0)
  dtype: real
  default: '0.0'
  hide: part

inputs:
- domain: message
  id: windows
  optional: true
- domain: message
  id: pulses
  optional: true
- domain: message
  id: command
  optional: true
- domain: message
  id: pose
  optional: true

outputs:
- domain: message
  id: estimates
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: |-
    gyrocopter.tracker(model=${repr(model)}, n_particles=${n_particles}, area=${area},
        sigma_db=${sigma_db}, sigma_q=${sigma_q},
        pattern=None if ${pattern} in ("", "default") else ${pattern},
        localized_det=${localized_det}, seed=None if ${seed} < 0 else ${seed},
        m=${m}, max_gap=${max_gap},
        offset_drift_db=${offset_drift_db}, offset_rate_sd_db_s=${offset_rate_sd_db_s},
        offset_rate_drift=${offset_rate_drift}, rssi_power_dbm=${rssi_power_dbm},
        rssi_pathloss_n=${rssi_pathloss_n}, rssi_d0=${rssi_d0}, tag_z=${tag_z},
        omni_gain_db=${omni_gain_db}, n_tags=None if ${n_tags} <= 0 else ${n_tags},
        outlier_prob=${outlier_prob}, max_late_s=${max_late_s},
        noise_scale_window=${noise_scale_window}, consistency_window=${consistency_window},
        silence_range_m=None if ${silence_range_m} <= 0 else ${silence_range_m},
        silence_period_s=${silence_period_s}, silence_delay_s=${silence_delay_s},
        boresight_sd_deg=${boresight_sd_deg}, boresight_shared=${boresight_shared},
        resume_from=${resume_from}, checkpoint_path=${checkpoint_path},
        checkpoint_s=${checkpoint_s}, clock_epoch=${clock_epoch})

asserts:
- ${ n_particles >= 2 }
- ${ sigma_db > 0 }
- ${ m >= 2 }
- ${ rssi_d0 > 0 }
- ${ max_late_s >= 0 }
- ${ noise_scale_window == 0 or noise_scale_window >= 2 }
- ${ consistency_window == 0 or consistency_window >= 2 }
- ${ silence_period_s > 0 }
- ${ silence_delay_s >= 0 }
- ${ 0 <= boresight_sd_deg <= 45 }
- ${ offset_rate_sd_db_s >= 0 }
- ${ offset_rate_drift >= 0 }

documentation: |-
  One particle filter per tag turns differenced-RSSI windows (or pulses) into a position belief and publishes the tag's estimate (tag, time, x, y, cov [xx, xy, yx, yy], det_cov, localized, n_eff, n_updates) after each update; a tag is localized once det(cov_xy) falls below the threshold (GyroCopter paper, "Object State Estimation"). Models: pseudo_bearing (the project default, every pulse used once through a per-particle filter over the unknown RSSI offset; docs/tracker.md has the measured comparison), pseudo_bearing_rolling (the paper's rolling window as written), pseudo_bearing_disjoint (non-overlapping windows), rssi (log-distance with given P, n and d0, no terrain; from Python the block also takes rssi_mean_fn, a per-particle predicted-RSSI function such as the simulator's exact model with terrain), bearing (bearing measurements {tag, time, x, y, bearing_rad, sigma_rad} on the pulses port), dual_antenna (pulses with rssi_omni_db). Malformed messages are dropped with a warning and leave every filter unchanged. The command port takes {cmd: "reset" | "forget", tag: N} (tag -1: every tag).

  model: measurement model (above).
  n_particles: particles per tag.
  area: search area (xmin, xmax, ymin, ymax) in metres ENU; the initial particles are uniform over it.
  sigma_db: standard deviation of the RSSI noise of one pulse, dB.
  sigma_q: random-walk standard deviation of a tag, metres per sqrt(second) (the paper's 2 m per 1 s step).
  pattern: antenna gain table: default (passed to the block as None: the bundled H antenna, AdelaideAuto-IDLab/ConservationBots, MIT, (c) 2023 Fei Chen), a bundled name, omni, cardioid or a CSV path.
  localized_det: det(cov_xy) threshold in m^4 (paper: 2e4).
  seed: random seed (-1: random, passed to the block as None, TrackerConfig's "unset"); tag k uses default_rng([seed, k]).
  m: pulses per window for the pseudo-bearing models.
  max_gap: seconds; a longer gap restarts a tag's window / offset.
  offset_drift_db: random-walk drift of the unknown RSSI offset, dB per sqrt(second) (pseudo_bearing, pseudo_bearing_offset).
  rssi_power_dbm: rssi model's received power at the reference distance rssi_d0, dB (the detector's rssi_db scale).
  rssi_pathloss_n: rssi model's path-loss exponent.
  rssi_d0: rssi model's reference distance d0, metres (> 0): predicted RSSI = rssi_power_dbm - 10 rssi_pathloss_n log10(d / rssi_d0) + antenna gain (distances below d0/10 count as d0/10).
  tag_z: tag height in metres used in distances (estimation is 2-D).
  omni_gain_db: dual_antenna model's omni antenna gain, dB.
  outlier_prob: pseudo_bearing / pseudo_bearing_offset: prior probability that a pulse's innovation comes from a 5x wider Gaussian (robust against offset jumps, e.g. terrain edges); 0 = plain Gaussian.
  n_tags: number of tags; tag indices outside [0, n_tags) are rejected as unknown (0: any index >= 0, passed to the block as None).
  max_late_s: how old (s) a message may be against the tracker's clock (the latest accepted time) and still be used; older ones are dropped and counted (time_late). With the pulse detector in K-pulse mode its folded pulses arrive up to (K - 1) fold periods late: at least (K - 1) x (fold period + tolerance) + 2 s, 29 s for K = 4 folded one gyration (9 s) apart (docs/detector.md "Folding one gyration apart"). Default 10 s.
  noise_scale_window: pulses over which the noise scale lambda >= 1 is estimated from the innovations' predictive scores; where the terrain changes the RSSI faster than the offset drift allows, lambda widens the likelihood so the jumps are not read as bearings (docs/tracker.md "Honest in rough terrain"); 0 = off.
  consistency_window: pulses of the chi-square consistency test; a tag whose cloud meets the localization threshold while the test rejects (alpha 0.01) is published with suspect = true and is never localized; 0 = off.
  silence_range_m: the missed-detection likelihood's half-detection range, metres: a tag not heard for 1.5 periods while the vehicle is where its belief says it would be heard moves away from there (docs/tracker.md "Not hearing"); needs the pose port connected; 0 = off.
  silence_period_s: the tags' pulse period, seconds (one not-heard update per period at most).
  silence_delay_s: a pose is judged for silence only this long after it came, seconds: at least the detector's latency (K-pulse folds: their lateness, set automatically).
  boresight_sd_deg: prior sd (degrees, at most 45) of an antenna heading error common to a tag's pulses (a mount offset known only roughly, a biased compass, late poses) that the pseudo-bearing tracker estimates with each tag's position; 0 = off. Default 5, each tag its own (measured on the scenario suite together with the offset's rate: it removes a heading error's confident misses; docs/tracker.md "Boresight error").

  boresight_shared: a localized tag passes what it learnt of the boresight error to the tags not yet localized (a random-effects model). Off by default: in rough terrain it spread one tag's error to the others (docs/tracker.md "Boresight error").

  offset_rate_sd_db_s, offset_rate_drift: the RSSI offset's rate, a local linear trend beside its random walk (prior sd at the start of a segment in dB/s, and its drift in dB/s per sqrt(s)); 0 = the random walk alone. Default 1.0 and 0.3: without it a tag heard only on the main lobe gives a bearing bias that follows the yaw direction (docs/tracker.md "Offset trend").
  Estimates also carry suspect (bool), sigma_q (the random walk, for growing the ellipse to the time it is shown), noise_scale and consistency_nis.
  resume_from: a checkpoint file (checkpoint_tracker.npz) or a flight record's folder holding one: start from the saved tag beliefs (particles, localized flags), its times moved onto this flight's receiver clock through clock_epoch (docs/field.md "Resume"); empty = start fresh.
  checkpoint_path: write the tag beliefs (particles, localized flags) there (atomically, by a worker thread: the handler only hands over references) at most every checkpoint_s seconds and when the flowgraph stops; empty = no checkpoints. In a flight record: <folder>/checkpoint_tracker.npz.
  checkpoint_s: wall seconds between checkpoints.
  clock_epoch: UNIX time (UTC) of receiver time 0; 0 when the receiver clock is UNIX time (UHD with PC-clock sync, as in the B200mini flowgraphs); the simulator's start_epoch in a simulation.
  Ports: windows (in), pulses (in), command (in), pose (in: the vehicle's poses, for the missed-detection likelihood), estimates (out).

file_format: 1
