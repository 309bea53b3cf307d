id: gyrocopter_flight_record
label: Flight Record
category: '[GyroCopter]'
flags: [python]

parameters:
- id: base_dir
  label: Records base folder (absolute)
  dtype: string
  default: ~/gyrocopter
- id: folder
  label: Flight folder (overrides base)
  dtype: string
  default: ''
  hide: part
- id: samp_rate
  label: Sample rate (Hz)
  dtype: real
  default: samp_rate
- id: center_freq
  label: Centre frequency (Hz)
  dtype: real
  default: center_freq
- id: tag_freqs
  label: Tag carriers (Hz)
  dtype: real_vector
  default: '[]'
- id: tag_names
  label: Tag names
  dtype: raw
  default: '[]'
  hide: part
- id: record_iq
  label: Record IQ
  dtype: bool
  default: 'True'
  options: ['True', 'False']
  option_labels: ['Yes', 'No']
- id: datatype
  label: Sample format
  dtype: enum
  default: ci16_le
  options: [ci16_le, cf32_le]
  option_labels: ['ci16_le (int16, half the disk)', 'cf32_le (float32)']
- id: rssi_offset_db
  label: RSSI offset (dB)
  dtype: real
  default: '0.0'
- id: gain_db
  label: RX gain (dB)
  dtype: raw
  default: None
- id: mount_offset_deg
  label: Antenna mounting offset (deg)
  dtype: real
  default: '0.0'
- id: antenna_pattern
  label: Antenna pattern
  dtype: string
  default: default
  hide: part
- id: origin
  label: ENU origin (lat, lon, alt)
  dtype: raw
  default: None
- id: hw
  label: Hardware (core:hw)
  dtype: raw
  default: "''"
  hide: part
- id: write_tlog
  label: Write poses as tlog
  dtype: bool
  default: 'False'
  options: ['True', 'False']
  option_labels: ['Yes (simulation)', 'No (MAVProxy writes it)']
  hide: part
- id: start_epoch
  label: Start epoch (UNIX s)
  dtype: raw
  default: None
  hide: part
- id: config
  label: Configuration
  dtype: raw
  default: '{}'
- id: check_file
  label: Pre-flight check (check.json)
  dtype: string
  default: ''
- id: force
  label: Overwrite
  dtype: bool
  default: 'False'
  options: ['True', 'False']
  option_labels: ['Yes', 'No']
  hide: part

inputs:
- label: in
  domain: stream
  dtype: complex
- label: pulses
  domain: message
  id: pulses
  optional: true
- label: estimates
  domain: message
  id: estimates
  optional: true
- label: setpoints
  domain: message
  id: setpoints
  optional: true
- label: commander
  domain: message
  id: commander
  optional: true
- label: tag_states
  domain: message
  id: tag_states
  optional: true
- label: pose
  domain: message
  id: pose
  optional: true
- label: clock_offset
  domain: message
  id: clock_offset
  optional: true
- label: actions
  domain: message
  id: actions
  optional: true
- label: channel_iq
  domain: message
  id: channel_iq
  optional: true

templates:
  imports: from gnuradio.gyrocopter.flight_record_block import flight_record
  make: |-
    flight_record(${samp_rate}, ${center_freq}, tag_freqs=${tag_freqs}, base_dir=${base_dir},
        folder=${folder}, record_iq=${record_iq}, write_tlog=${write_tlog}, config=${config},
        datatype=${repr(datatype)}, rssi_offset_db=${rssi_offset_db}, force=${force}, hw=${hw},
        tag_names=${tag_names}, gain_db=${gain_db}, mount_offset_deg=${mount_offset_deg},
        antenna_pattern=${antenna_pattern}, origin=${origin}, start_epoch=${start_epoch},
        check_file=${check_file})

asserts:
- ${ samp_rate > 0 }

documentation: |-
  Writes one folder per flight, valid at every instant (a kill or a power cut loses at most the last second): a new <base_dir>/flights/<UTC>/ each time the flowgraph starts (docs/field.md "The flight record"). It holds the IQ as SigMF (this block is the SigMF Sink, with its rx_time, geolocation and clock-offset handling; docs/sigmf.md), pulses.jsonl, estimates.jsonl, setpoints.jsonl, commander.jsonl, tag_states.jsonl and actions.jsonl (one JSON object per message on the ports of those names, flushed per line, fsync'ed every second), clips/ and clips.jsonl (each tag's first detection as audio and spectrogram, channel_iq), check.json (the pre-flight check, check_file), flight.log (the record's events, UTC first) and flight.json (module version, UTC start and end, the block's parameters and the flowgraph's configuration, the files, counts, write errors, and complete: false until the flowgraph stops normally). The telemetry log is MAVProxy's: start it with --logfile pointing into the flight folder (its path is logged when the flowgraph starts) or give `gyrocopter replay --tlog`. In simulation, Write poses as tlog writes the poses on the pose port as recording.tlog, so the record replays like a flight. Replay a record with `gyrocopter replay <folder>`. A write error (a full disk) is logged naming the file and noted in flight.json; the flight goes on. Malformed messages are dropped with a warning and counted.

  base_dir: absolute folder (~ is expanded) under which flights/<UTC>/ is made for each run; a relative path is refused, since the flowgraph's working folder can be anything. Default ~/gyrocopter.
  folder: the flight's folder itself, instead of base_dir/flights/<UTC>/ (the IQ-level mission passes its output folder); empty = use base_dir.
  samp_rate: sample rate of the stream, Hz.
  center_freq: RF centre frequency, Hz.
  tag_freqs: the tag carriers, Hz (stored for the replay).
  tag_names: a name per tag carrier, same order.
  record_iq: No = write everything but the IQ (the samples are consumed; about 1 MB/s saved at 250 kS/s ci16).
  datatype: ci16_le (int16 I/Q, 32767 = full scale, clipped; 4 bytes per sample) or cf32_le (8 bytes per sample).
  rssi_offset_db: the pulse_detector's dBFS -> dBm calibration, dB (stored for the replay).
  gain_db: the receiver's RF gain, dB (None: not recorded).
  mount_offset_deg: antenna boresight minus vehicle nose, degrees clockwise: the pulse_detector's value.
  antenna_pattern: name of the antenna's gain table (default: the bundled H antenna).
  origin: (lat_deg, lon_deg, alt_m) of the local ENU frame the poses use, or None; the first pose then becomes core:geolocation.
  hw: core:hw: a text, or an expression giving the device information, e.g. lambda: self.usrp.get_usrp_info().
  write_tlog: Yes = write the poses of the pose port as recording.tlog (simulation; needs origin and start_epoch). No in the field: MAVProxy writes the autopilot's tlog.
  start_epoch: UNIX time of sample 0 for a stream without rx_time tags (a simulated radio), and of the tlog's receiver time 0; None: the rx_time tag or the host clock.
  config: a dict of the flowgraph's settings (e.g. dict(speed=speed, yaw_rate_deg=yaw_rate_deg, area=area)), stored in flight.json beside the block's own parameters.
  check_file: the check.json of the pre-flight check the flight starts from (`gyrocopter fly` runs it first and passes it): copied into the record as check.json, its verdict in flight.json's check; '' = none (flight.json says check: null). A file that cannot be read or is not a check stops the flowgraph at start, naming it.
  force: overwrite an existing record in folder.
  pulses, estimates, setpoints, commander, tag_states (message in, optional): the pulse_detector's pulses, the tracker's estimates, the planner's setpoints, the MAVLink Commander's status (its states and mode changes), the Tag State block's tag states (each tag's carrier, period and collar rate) -> <port>.jsonl.
  pose (message in, optional): the telemetry's poses; the first gives the geolocation, and with write_tlog every one goes to the tlog.
  clock_offset (message in, optional): the MAVLink Telemetry block's clock reports -> gyrocopter:clock_offset_s.
  channel_iq (message in, optional): the Pulse Detector's channel_iq port: with the pulses, the confirmation clip of each tag's first detection (from 1 s before its first pulse, 5 s) -> clips/tag<N>_<s>s.wav and .png, listed in clips.jsonl.
  actions (message in, optional): the Web Map's actions port: each operator action on the page (forget, reset, set aside, bring back, pause, resume, choose), with the flight's UTC -> actions.jsonl and flight.log.
  Ports: in (complex stream).

file_format: 1
