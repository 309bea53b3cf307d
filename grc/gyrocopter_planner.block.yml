id: gyrocopter_planner
label: Planner (Algorithm 1 or informative)
category: '[GyroCopter]'
flags: [python]

parameters:
- id: mode
  label: Planner mode
  dtype: string
  default: informative
  options: [continuous, discretized, informative]
  option_labels: [Continuous (velocity, 1 s replan), Discretized (8 headings, Delta T), Informative (Fisher information, tour, stand-off)]
- id: speed
  label: Speed (m/s)
  dtype: real
  default: '10.0'
- id: yaw_rate_deg
  label: Yaw rate (deg/s)
  dtype: real
  default: '40.0'
- id: step_s
  label: Delta T (s)
  dtype: real
  default: '8.0'
- id: replan_s
  label: Replan period (s)
  dtype: real
  default: '1.0'
- id: area
  label: Area (xmin, xmax, ymin, ymax) m
  dtype: real_vector
  default: (0.0, 1000.0, 0.0, 1000.0)
- id: altitude
  label: Altitude (m, -1 = hold first pose)
  dtype: real
  default: '-1.0'
- id: geofence_margin
  label: Geofence margin (m)
  dtype: real
  default: '50.0'
- id: max_accel
  label: Max acceleration (m/s^2)
  dtype: real
  default: '4.0'
  hide: part
- id: max_climb
  label: Max climb rate (m/s)
  dtype: real
  default: '2.5'
  hide: part
- id: search
  label: Search pattern
  dtype: enum
  default: lawnmower
  options: [lawnmower, expanding_square]
  option_labels: [Lawnmower, Expanding square]
- id: search_spacing_m
  label: Search spacing (m)
  dtype: real
  default: '200.0'
  hide: part
- id: pose_timeout_s
  label: Pose timeout (s)
  dtype: real
  default: '2.0'
- id: return_home
  label: Return to launch
  dtype: bool
  default: 'True'
- id: hold_s
  label: Hold before return (s)
  dtype: real
  default: '5.0'
  hide: part
- id: sigma_q
  label: Tag random walk sigma_Q (m/sqrt(s))
  dtype: real
  default: '2.0'
  hide: part
- id: n_tags
  label: Number of tags (0 = every tag heard)
  dtype: int
  default: '0'
- id: orbit_radius_m
  label: Orbit radius (m, 0 = straight at the target)
  dtype: real
  default: '0.0'
  hide: part
- id: silent_timeout_s
  label: Silent target timeout (s, 0 = never)
  dtype: real
  default: '0.0'
  hide: part
- id: silent_radius_m
  label: Silent target radius (m)
  dtype: real
  default: '100.0'
  hide: part
- id: target_max_sd_m
  label: Target max belief sd (m, 0 = any)
  dtype: real
  default: '0.0'
  hide: part
- id: localized_det
  label: Tracker N_th (m^4, informative)
  dtype: real
  default: '2e4'
  hide: ${ ('part' if mode == 'informative' else 'all') }
- id: sigma_db
  label: RSSI noise sigma (dB, informative)
  dtype: real
  default: '2.0'
  hide: ${ ('part' if mode == 'informative' else 'all') }
- id: offset_drift_db
  label: Offset drift (dB/sqrt(s), informative)
  dtype: real
  default: '1.3'
  hide: ${ ('part' if mode == 'informative' else 'all') }
- id: pattern
  label: Antenna pattern (informative)
  dtype: string
  default: default
  hide: ${ ('part' if mode == 'informative' else 'all') }
- id: horizon_s
  label: Candidate look-ahead (s, informative)
  dtype: real
  default: '20.0'
  hide: ${ ('part' if mode == 'informative' else 'all') }
- id: output_rate_hz
  label: Max setpoint rate (Hz)
  dtype: real
  default: '10.0'
  hide: part
- id: watchdog
  label: Wall-clock pose watchdog
  dtype: bool
  default: 'True'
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

- id: flight_time_s
  label: Flight-time budget (s, 0 none)
  dtype: real
  default: '0.0'
  hide: part
- id: reserve_s
  label: Reserve (s)
  dtype: real
  default: '60.0'
  hide: part
- id: sortie_choice
  label: Sortie's tags by the budget
  dtype: bool
  default: 'False'
  hide: part
- id: polygon_enu
  label: Survey polygon (x,y;x,y;... m ENU, '' = the area)
  dtype: string
  default: ''
  hide: part
- id: no_fly_enu
  label: No-fly zones (x,y;...|x,y;... m ENU)
  dtype: string
  default: ''
  hide: part
inputs:
- domain: message
  id: estimates
  optional: true
- domain: message
  id: pose
  optional: true
- domain: message
  id: status
  optional: true
- domain: message
  id: command
  optional: true

outputs:
- domain: message
  id: setpoints
  optional: true
- domain: message
  id: gcs
  optional: true
- domain: message
  id: state
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: |-
    gyrocopter.planner(mode=${mode}, speed=${speed}, yaw_rate_deg=${yaw_rate_deg},
        step_s=${step_s}, replan_s=${replan_s}, area=${area}, altitude=${altitude},
        geofence_margin=${geofence_margin}, max_accel=${max_accel}, max_climb=${max_climb},
        search=${repr(search)}, search_spacing_m=${search_spacing_m},
        pose_timeout_s=${pose_timeout_s}, return_home=${return_home}, hold_s=${hold_s},
        sigma_q=${sigma_q}, n_tags=${n_tags}, output_rate_hz=${output_rate_hz},
        watchdog=${watchdog}, orbit_radius_m=${orbit_radius_m},
        silent_timeout_s=${silent_timeout_s}, silent_radius_m=${silent_radius_m},
        target_max_sd_m=${target_max_sd_m},
        localized_det=${localized_det}, sigma_db=${sigma_db},
        offset_drift_db=${offset_drift_db}, pattern=${pattern}, horizon_s=${horizon_s},
        resume_from=${resume_from}, checkpoint_path=${checkpoint_path},
        checkpoint_s=${checkpoint_s}, clock_epoch=${clock_epoch},
        flight_time_s=${flight_time_s}, reserve_s=${reserve_s},
        polygon_enu=${polygon_enu}, no_fly_enu=${no_fly_enu}, sortie_choice=${sortie_choice})

asserts:
- ${ speed > 0 }
- ${ checkpoint_s > 0 }
- ${ step_s > 0 }
- ${ replan_s > 0 }
- ${ localized_det > 0 }
- ${ horizon_s > 0 }

documentation: |-
  Planner. Continuous and discretized modes are the task-based planner of the GyroCopter paper (Algorithm 1): it flies toward the nearest tag not yet localized (by the mean of its belief, predicted ahead with the random-walk motion model, eq. bayesian_predict) while the vehicle gyrates at a constant yaw rate whatever the travel direction. Continuous mode commands a velocity of magnitude v toward the predicted mean, replanned every replan_s; discretized mode picks the best of 8 headings 45 deg apart (argmin of eq. planner_reward) and holds it for Delta T. Before any tag is heard it flies a search pattern; it never commands a velocity that would leave the area plus the geofence margin, holds altitude, limits speed and acceleration; once all tags are localized it hovers, then returns to launch; without a fresh pose it commands hold (zero velocity, zero yaw rate). Each pose message yields a setpoint (time, vx, vy, vz in ENU m/s, yaw_rate in rad/s, mode, target_tag); the pose time is the planner's clock. Malformed messages are dropped with a warning. See docs/planner.md.

  Informative mode (docs/planner.md "Informative planner") instead scores a few candidate velocities by the Fisher information their next pulses carry about every tag still unlocalized (the CRLB machinery for this antenna, noise, offset drift and rotation), plans a short tour over stand-off circles (the most informative distance: each belief's spread, at least the cruise turn radius) and picks the candidate with the earliest predicted completion; the same safety layer, yaw rate and setpoint stream. It takes the tracker's N_th, RSSI noise, offset drift and antenna pattern.

  mode: continuous, discretized (Algorithm 1) or informative.
  speed: cruise and maximum horizontal speed v, m/s.
  yaw_rate_deg: constant gyration rate, deg/s, positive clockwise (paper 40).
  step_s: Delta T, duration of a discretized action, s (paper 8).
  replan_s: replanning period of the continuous planner and the search, s (paper 1).
  area: search area (xmin, xmax, ymin, ymax), metres ENU.
  altitude: altitude to hold, metres ENU z; -1 holds the first pose's altitude.
  geofence_margin: metres the vehicle may go beyond the area.
  max_accel: limit on the change of commanded horizontal velocity, m/s^2.
  max_climb: limit on the altitude-hold climb rate, m/s.
  search: lawnmower (parallel lanes) or expanding_square (square spiral from the start).
  search_spacing_m: lane spacing / leg unit of the search pattern, metres.
  pose_timeout_s: hold when the pose is older than this, seconds (also wall-clock silence with the watchdog).
  return_home: after all tags are localized and hold_s has passed, return to the first pose.
  hold_s: hover time after the last tag is localized, seconds.
  sigma_q: tag random-walk standard deviation, metres per sqrt(second), for the prediction.
  n_tags: number of tags to localize (0: every tag heard).
  orbit_radius_m: continuous mode only: turn right of the line of sight by asin(r/d) so the vehicle passes the target at this radius and then circles it, metres; 0 is the paper's straight approach (docs/planner.md has the measured effect).
  silent_timeout_s: a tag whose predicted mean the vehicle has been within silent_radius_m of for this long without an update of its estimate is no longer a target until its next update (its belief is wrong); 0 never (the paper's Algorithm 1). docs/planner.md "Silent targets".
  silent_radius_m: see silent_timeout_s, metres.
  target_max_sd_m: a heard tag becomes a target only once its belief's larger standard deviation is under this, metres (a broader belief says no more than the search); 0 any heard tag (the paper).
  localized_det: informative mode: the tracker's localization threshold N_th, m^4.
  sigma_db: informative mode: the tracker's RSSI noise sigma, dB.
  offset_drift_db: informative mode: the tracker's offset drift, dB per sqrt(s).
  pattern: informative mode: the antenna pattern spec (default = the bundled H antenna).
  horizon_s: informative mode: seconds each candidate velocity is flown before the predicted tour takes over.
  output_rate_hz: at most this many setpoints per second of pose time, Hz.
  watchdog: publish hold setpoints when no pose arrives for pose_timeout_s of wall-clock time.
  resume_from: a checkpoint file (checkpoint_planner.json) or a flight record's folder holding one: start from the saved planner's state (home, beliefs, set-aside tags, search progress, last pose), its times moved onto this flight's receiver clock through clock_epoch (docs/field.md "Resume"); empty = start fresh.
  checkpoint_path: write the planner's state (home, beliefs, set-aside tags, search progress, last pose) there (atomically, by a worker thread: the handler only hands over references) at most every checkpoint_s seconds and when the flowgraph stops; empty = no checkpoints. In a flight record: <folder>/checkpoint_planner.json.
  checkpoint_s: wall seconds between checkpoints.
  clock_epoch: UNIX time (UTC) of receiver time 0; 0 when the receiver clock is UNIX time (UHD with PC-clock sync, as in the B200mini flowgraphs); the simulator's start_epoch in a simulation.
  flight_time_s: the sortie's flight-time budget, s (0: none, the paper's planner): the planner flies home in time to land with reserve_s left, measured from the first pose; the autopilot's BATTERY_STATUS time remaining (the MAVLink Commander's battery reports on the status port) refines it (docs/planner.md "Endurance").
  sortie_choice: with a flight-time budget, each sortie works only on the tags it can reach, localize and come back from with the reserve, else all on the one it does quickest; off by default (measured to help only with short batteries, docs/planner.md "Endurance").
  reserve_s: flight time to land with, s, after the flight home at cruise speed; reaching it sends the vehicle home (return, then hold at home) and publishes "flight-time reserve reached, flying home" on the gcs port (connect it to the commander's gcs: a STATUSTEXT).
  polygon_enu: the survey polygon, metres ENU, vertices "x,y" separated by ";" (gyrocopter fly passes the site file's); empty: the area rectangle. The search lanes are clipped to it, goals (a tag's predicted mean, home) are moved inside it and reached around its concave corners, and no setpoint's flight over the look-ahead time comes within 5 m of its edge (docs/planner.md "Polygon areas and no-fly zones"); area stays the geofence rectangle (its bounding box).
  no_fly_enu: no-fly zones, each a polygon as polygon_enu, separated by "|": kept out of the same way (routes go around them).
  Ports: estimates (in), pose (in), status (in: the MAVLink Commander's status; the plan is held while the companion is not in control), command (in: the operator's commands, e.g. from the Web Map's planner_commands: {cmd: set_aside | bring_back | choose | forget, tag: N} or {cmd: pause | resume}; a set-aside tag is no target until brought back, pause holds in place until resume (resume never overrides the commander's hold), a chosen tag is the target until it is localized or set aside; a malformed command is dropped with a warning and counted, one that cannot be done is refused with a warning; docs/planner.md "Operator commands"), setpoints (out), gcs (out: the reserve announcement), state (out: after each command and whenever it changes, paused / held / chosen / set_aside / silent and the command's answer, for the Web Map's planner_state).

file_format: 1
