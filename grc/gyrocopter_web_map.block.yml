id: gyrocopter_web_map
label: Web Map (live map in the browser)
category: '[GyroCopter]'
flags: [python]

parameters:
- id: origin_lat
  label: Origin latitude (deg, None = off)
  dtype: raw
  default: '-35.47'
- id: origin_lon
  label: Origin longitude (deg, None = off)
  dtype: raw
  default: '138.47'
- id: origin_alt
  label: Origin altitude AMSL (m)
  dtype: real
  default: '0.0'
- id: bind
  label: Listen on (address)
  dtype: string
  default: 127.0.0.1
- id: port
  label: Port
  dtype: int
  default: '8080'
- id: tag_names
  label: Tag names (list or None)
  dtype: raw
  default: None
  hide: part
- id: tag_freqs
  label: Tag carriers (Hz, list or None)
  dtype: raw
  default: None
  hide: part
- id: actions
  label: Operator actions (token)
  dtype: bool
  default: 'False'
  options: ['True', 'False']
- id: token_file
  label: Token file ('' = print a new one)
  dtype: string
  default: ''
  hide: ${ ('part' if actions else 'all') }
- id: utc_offset_s
  label: Flight UTC - receiver time (s)
  dtype: real
  default: '0.0'
  hide: part
- id: detector
  label: Detector settings (dict or None)
  dtype: raw
  default: None
  hide: part

inputs:
- domain: message
  id: pulses
  optional: true
- domain: message
  id: estimates
  optional: true
- domain: message
  id: pose
  optional: true
- domain: message
  id: setpoints
  optional: true
- domain: message
  id: status
  optional: true
- domain: message
  id: planner_state
  optional: true
- domain: message
  id: channel_state
  optional: true
- domain: message
  id: channel_iq
  optional: true

outputs:
- domain: message
  id: commands
  optional: true
- domain: message
  id: gcs
  optional: true
- domain: message
  id: planner_commands
  optional: true
- domain: message
  id: actions
  optional: true

templates:
  imports: from gnuradio.gyrocopter.web_map_block import web_map
  make: web_map(${origin_lat}, ${origin_lon}, origin_alt=${origin_alt}, bind=${bind}, port=${port},
    tag_names=${tag_names}, tag_freqs=${tag_freqs}, actions=${actions}, token_file=${token_file},
    utc_offset_s=${utc_offset_s}, detector=${detector})

asserts:
- ${ origin_lat is None or -90 <= origin_lat <= 90 }
- ${ origin_lon is None or -180 <= origin_lon <= 180 }
- ${ 0 <= port <= 65535 }

documentation: |-
  Serves a read-only live map to a browser (a tablet, or the companion computer itself) at http://<address>:<port>/ while the flowgraph runs: the vehicle with its antenna heading and track, pulses as they arrive coloured by RSSI, each tag's estimate with its 95 % confidence ellipse and status (searching / tracking / localized), and a table of tags with latitude, longitude, 95 % semi-axes, last heard (UTC) and RSSI. Updated over server-sent events (every message as it arrives, a full table at least once a second). Works offline: Leaflet comes from Debian's libjs-leaflet, and the map is a plain lat/lon grid with a scale bar (no tiles). The JSON feed (/events, /state) is documented in docs/web_map.md for other clients.

  origin_lat, origin_lon, origin_alt: geodetic origin of the ENU frame of the messages (the scenario's or the recording's origin; the telemetry block's origin in a live flight). None (latitude or longitude): the map is off, with a warning in the log (a flight about the autopilot's EKF origin, whose lat/lon the flowgraph does not know).
  bind: 127.0.0.1 = this computer only (default). To reach a tablet, give the companion computer's address on that network or 0.0.0.0: anyone on that network can then read the positions of the vehicle and of the tags (the page accepts no commands unless actions is on, and then only with the token).
  port: TCP port; 0 = any free port (the URL is logged when the block starts).
  tag_names: names for the table by tag index, e.g. ['possum', 'quoll']; None = tag0, tag1, ...
  tag_freqs: the carriers (Hz) by tag index, shown before a tag is heard (the pulses carry theirs).
  actions: False = read-only page (default). True = the operator may forget or reset a tag, set a tag aside or bring it back, pause or resume the planner and choose the next tag from the page (the planner's actions only while planner_commands is connected to the Planner's command port; its answers come back on planner_state); the request needs the token printed when the flowgraph starts (or read from token_file), sent by POST in a header, from the page itself (another site's page is refused). Connect commands to the tracker's command port and gcs to the commander's gcs port (each action is announced as STATUSTEXT).
  token_file: a file whose first line is the token (at least 16 characters); '' = a new random token each run, printed in the log.
  utc_offset_s: flight UTC minus the messages' receiver time; 0 when the receiver clock is UNIX time (live, and the project's recordings). Last heard is shown in the flight's UTC.
  detector: the Pulse Detector's settings shown beside the channels, a dict with any of pulse_width_s, freq_tolerance_hz, threshold_db (0 = auto), false_alarms_per_hour, min_width_factor, max_width_factor, fold_pulses (each checked for range); None = not shown.
  Ports: pulses, estimates, pose, setpoints, status (message; connect any of them; status takes the commander's status port), planner_state (the Planner's state port: its flight time left too), channel_state (the Pulse Detector's channel_state port: each channel's noise floor, CW mask, pulses and false-alarm budget), channel_iq (the Pulse Detector's channel_iq port: the page's Listen plays the last 5 s of a selected tag's channel as a receiver would sound it and shows its spectrogram). Outputs commands (tracker's command port), planner_commands (the Planner's command port), gcs (commander's gcs port) and actions (each accepted action with the flight's UTC, for the Flight Record's actions port). A malformed message is dropped with a warning and counted.

file_format: 1
