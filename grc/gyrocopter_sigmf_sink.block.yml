id: gyrocopter_sigmf_sink
label: SigMF Sink (flight recording)
category: '[GyroCopter]'
flags: [python]

parameters:
- id: base
  label: Recording path (no extension)
  dtype: string
  default: recordings/flight_{utc}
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
- id: enable
  label: Record
  dtype: bool
  default: 'True'
  options: ['True', 'False']
  option_labels: ['Yes', 'No']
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
- label: pose
  domain: message
  id: pose
  optional: true
- label: clock_offset
  domain: message
  id: clock_offset
  optional: true

templates:
  imports: from gnuradio.gyrocopter.sigmf_sink_block import sigmf_sink
  make: |-
    sigmf_sink(${base}, ${samp_rate}, ${center_freq}, tag_freqs=${tag_freqs},
        datatype=${repr(datatype)}, rssi_offset_db=${rssi_offset_db}, enable=${enable},
        force=${force}, hw=${hw}, tag_names=${tag_names}, gain_db=${gain_db},
        mount_offset_deg=${mount_offset_deg}, antenna_pattern=${antenna_pattern}, origin=${origin})

asserts:
- ${ samp_rate > 0 }

documentation: |-
  Records the IQ stream of a flight as a SigMF recording that `gyrocopter replay` reads directly: base.sigmf-data is written as the samples arrive and base.sigmf-meta from the first samples on, rewritten atomically every second and when the flowgraph stops, so the recording is valid at every instant (a recording cut short by a kill or a power cut replays to its last complete sample, marked gyrocopter:recording_complete false) (core:sample_rate, core:recorder, core:hw, core:geolocation, the capture's core:frequency and core:datetime = UTC of the first sample, and the gyrocopter extension: tag carriers and names, RSSI calibration, gain, mounting offset, antenna pattern, ENU origin; docs/sigmf.md), with the simulator's writer, so real and simulated recordings look alike. The datetime comes from the first rx_time tag (UHD; with Sync = PC Clock it is UNIX time, the clock the live telemetry uses), else from the host clock; later rx_time tags that disagree with the sample count (an overflow dropped samples) are logged and listed in gyrocopter:time_jumps, which the replay reports. Record the telemetry beside it with MAVProxy's --logfile (a .tlog). Nothing is overwritten unless Overwrite is set. A write error (a full disk) is logged naming the file and stops the recording, which stays valid up to its last checkpoint.

  base: output path without extension (flight -> flight.sigmf-meta and flight.sigmf-data); its directory is created. {utc} is replaced by the UTC start time (20261215T071546Z), so a restarted flowgraph never collides with its last recording; an existing recording is never overwritten unless Overwrite is set.
  samp_rate: sample rate of the stream, Hz.
  center_freq: RF centre frequency, Hz.
  tag_freqs: the tag carriers, Hz (stored for the replay).
  datatype: ci16_le (int16 I/Q, 32767 = full scale, clipped; 4 bytes per sample) or cf32_le (8 bytes per sample).
  rssi_offset_db: the pulse_detector's dBFS -> dBm calibration, dB (stored for the replay).
  tag_names: a name per tag carrier, same order (stored for the replay's tables).
  gain_db: the receiver's RF gain, dB (None: not recorded).
  mount_offset_deg: antenna boresight minus vehicle nose, degrees clockwise: the pulse_detector's value (the replay takes it from here).
  antenna_pattern: name of the antenna's gain table (default: the bundled H antenna).
  origin: (lat_deg, lon_deg, alt_m) of the local ENU frame the poses use (e.g. the EKF origin / home), or None. With it the replay needs no --origin, and the first pose on the pose port becomes core:geolocation (the first GPS fix).
  hw: core:hw: a text, or an expression giving the device information, e.g. lambda: self.usrp.get_usrp_info() (called when the flowgraph starts, so it may name a block made later).
  pose (message in, optional): the telemetry's poses; the first one gives the recording's geolocation.
  clock_offset (message in, optional): the MAVLink Telemetry block's clock reports; the first whose UTC is the autopilot's GPS time gives gyrocopter:clock_offset_s (autopilot UTC minus the receiver clock, s; absent when the UTC was the host clock's).
  enable: No = record nothing (the block only consumes the samples).
  force: overwrite an existing recording of that name.
  Ports: in (complex stream).

file_format: 1
