id: gyrocopter_pulse_detector
label: Pulse Detector (GyroCopter)
category: '[GyroCopter]'
flags: [python, cpp]

parameters:
- id: samp_rate
  label: Sample Rate (Hz)
  dtype: real
  default: samp_rate
- id: center_freq
  label: Centre Frequency (Hz)
  dtype: real
  default: 150.0e6
- id: tag_freqs
  label: Tag Carriers (Hz)
  dtype: real_vector
  default: '[149.995e6, 150.005e6]'
- id: pulse_width
  label: Pulse Width (s)
  dtype: real
  default: '0.018'
- id: freq_tolerance
  label: Carrier Tolerance (Hz)
  dtype: real
  default: '2000.0'
- id: threshold_db
  label: Threshold (dB, 0 = auto)
  dtype: real
  default: '0.0'
- id: false_alarms_per_hour
  label: False Alarms per Tag per Hour
  dtype: real
  default: '6.0'
- id: rssi_offset_db
  label: RSSI Calibration Offset (dB)
  dtype: real
  default: '0.0'
- id: mount_offset_deg
  label: Antenna Mounting Offset (deg)
  dtype: real
  default: '0.0'
- id: start_time
  label: Start Time (s)
  dtype: real
  default: '0.0'
- id: max_pose_gap
  label: Max Pose Gap (s)
  dtype: real
  default: '0.5'
- id: pose_wait
  label: Pose Wait (s)
  dtype: real
  default: '1.0'
  hide: part
- id: expect_pose
  label: Expect Telemetry
  dtype: bool
  default: 'False'
  hide: part
- id: min_width_factor
  label: Min Width (x pulse width)
  dtype: real
  default: '0.5'
  hide: part
- id: max_width_factor
  label: Max Width (x pulse width)
  dtype: real
  default: '2.0'
  hide: part
- id: fold_pulses
  label: Fold K Pulses (1 = off)
  dtype: int
  default: '1'
- id: fold_period_s
  label: Fold Period (s)
  dtype: real
  default: '1.0'
  hide: ${ ('part' if fold_pulses > 1 else 'all') }
- id: fold_period_tolerance_s
  label: Fold Period Tolerance (s)
  dtype: real
  default: '0.002'
  hide: ${ ('part' if fold_pulses > 1 else 'all') }
- id: fold_jitter_s
  label: Fold Jitter (s)
  dtype: real
  default: '0.002'
  hide: ${ ('part' if fold_pulses > 1 else 'all') }
- id: fold_drift_hz
  label: Fold Carrier Drift (Hz)
  dtype: real
  default: '5.0'
  hide: ${ ('part' if fold_pulses > 1 else 'all') }

inputs:
- label: in
  domain: stream
  dtype: complex
- label: pose
  domain: message
  id: pose
  optional: true
- label: tag_state
  domain: message
  id: tag_state
  optional: true

outputs:
- label: pulses
  domain: message
  id: pulses
  optional: true
- label: channel_state
  domain: message
  id: channel_state
  optional: true
- label: channel_iq
  domain: message
  id: channel_iq
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: gyrocopter.pulse_detector(${samp_rate}, ${center_freq}, ${tag_freqs}, pulse_width=${pulse_width},
    freq_tolerance=${freq_tolerance}, threshold_db=${threshold_db}, rssi_offset_db=${rssi_offset_db},
    mount_offset_deg=${mount_offset_deg}, start_time=${start_time}, max_pose_gap=${max_pose_gap},
    false_alarms_per_hour=${false_alarms_per_hour}, min_width_factor=${min_width_factor},
    max_width_factor=${max_width_factor}, pose_wait=${pose_wait}, expect_pose=${expect_pose},
    fold_pulses=${fold_pulses}, fold_period_s=${fold_period_s}, fold_period_tolerance_s=${fold_period_tolerance_s},
    fold_jitter_s=${fold_jitter_s}, fold_drift_hz=${fold_drift_hz})

cpp_templates:
  includes: ['#include <gnuradio/gyrocopter/pulse_detector.h>']
  declarations: 'gr::gyrocopter::pulse_detector::sptr ${id};'
  make: 'this->${id} = gr::gyrocopter::pulse_detector::make(${samp_rate}, ${center_freq},
    ${("std::vector<double>{" + str(tag_freqs).strip()[1:-1] + "}") if str(tag_freqs).strip()[:1] in "[(" else tag_freqs}, ${pulse_width}, ${freq_tolerance}, ${threshold_db},
    ${rssi_offset_db}, ${mount_offset_deg}, ${start_time}, ${max_pose_gap}, ${false_alarms_per_hour},
    ${min_width_factor}, ${max_width_factor}, ${pose_wait}, ${str(expect_pose).lower()}, ${fold_pulses},
    ${fold_period_s}, ${fold_period_tolerance_s}, ${fold_jitter_s}, ${fold_drift_hz});'
  link: ['gnuradio::gnuradio-gyrocopter']
  packages: ['gnuradio-gyrocopter']

documentation: |-
  Matched-filter detector of radio-tag OOK pulses, with yaw tagging.

  The band is channelised once with an FFT filter bank; each tag's channel is searched with a matched filter for an unmodulated pulse of the given width at an unknown carrier within +-tolerance and unknown phase (a zero-padded sliding FFT). A robust noise floor per channel (median-based, follows slow gain changes, not pulled up by pulses) sets the threshold; continuous carriers are masked and events far from the pulse width are rejected. Each pulse is stamped with the receiver time (UHD rx_time tags when present, else Start Time + sample / rate) and with the vehicle pose interpolated at that time from the 'pose' messages (position linearly, heading on the circle), plus the mounting offset.

  Ports: 'pulses' sends one message per pulse; 'channel_state' one per tag channel once a second of input: its noise floor (noise_db, once detecting), the cells masked as continuous carriers (masked, masked_cells), the pulses heard (pulses, pulses_last_s) and the threshold crossings it rejected against what the false-alarm budget allows (rejected_events, false_alarm_budget_used), docs/detector.md "Channel state"; 'channel_iq' each tag channel's samples as the channeliser made them, half a second at a time (tag, time of the first sample, rate, carrier_offset_hz from the channel's centre, iq), for the confirmation clip of the Web Map, the Flight Record and a remote `gyrocopter monitor --web` over ZMQ (a ZMQ PUB Message Sink on its own endpoint); channel sample m is input sample m D - (P - 1)/2 (the prototype filter's delay, as for the pulses); kept only while something is connected to it at start (docs/detector.md "Channel IQ"). The 'tag_state' input takes the Tag State block's messages: each tag's channel then follows its tracked carrier (retuned by whole channeliser bins between pulses) and, with Fold pulses K > 1, its folds' period hypotheses the tracked period (docs/detector.md "Tags characterized in flight").

  Parameters:
  Sample Rate: input rate in Hz (> 0).
  Centre Frequency: RF centre of the input in Hz.
  Tag Carriers: list of absolute tag carrier frequencies in Hz; a pulse's 'tag' is the index into this list. Each must lie inside centre +- rate/2 with its tolerance and 2 / pulse width, and any two must be at least 2 x tolerance + 2 / pulse width apart (docs/detector.md, Carriers): closer or duplicate carriers are refused, naming both entries. The defaults (150.0 MHz +- 5 kHz) fit the 32 kS/s samp_rate of a new flowgraph, so a flowgraph at its defaults runs; set them to your tags.
  Pulse Width: nominal pulse length in seconds (18 ms for common VHF collars).
  Carrier Tolerance: search +- this many Hz around each carrier (tags drift with temperature); at least 1 / (2 x pulse width) (27.8 Hz at 18 ms, the matched filter's frequency resolution) and at most rate / 4. Every parameter has a bound checked when the block is made (docs/detector.md, Parameter bounds): rate <= 200 MS/s, false alarms per hour giving a finite threshold, |rssi offset| <= 300 dB, |mounting offset| <= 360 deg, pose wait <= 60 s.
  Threshold: dB over the noise floor of the matched-filter output; 0 derives it from False Alarms per Tag per Hour (about 12.5 dB for 6/h with +-2 kHz).
  RSSI Calibration Offset: dB added to dBFS in rssi_db and noise_db.
  Antenna Mounting Offset: degrees, clockwise, from the vehicle's nose to the antenna boresight; added to the reported yaw.
  Start Time: receiver time in seconds of sample 0 when there are no rx_time tags.
  Max Pose Gap: if the two poses bracketing a pulse are further apart than this (s), or the pulse is outside the poses' span, pose_valid is false and no pose is invented.
  Pose Wait: how long (s, stream time) a pulse is held waiting for a later pose before it is sent without one.
  Expect Telemetry: hold pulses for poses (up to Pose Wait) even before the first pose has arrived; use it when the pose input is connected (replays, flights). Without it a detector that has never seen a pose sends pulses at once.
  Min/Max Width: pulses whose estimated width is outside these multiples of Pulse Width are rejected.
  Fold K Pulses: K > 1 turns on the K-pulse mode for weak tags (docs/detector.md, "K-pulse mode"): per tag the matched-filter outputs of the last K periods are summed at the positions the period predicts, and a sum over its threshold (set from False Alarms per Tag per Hour, which the folds share with the single-pulse test, counting every hypothesis searched) emits each of its pulses not emitted before, flagged folded. K = 4 hears tags about 5 dB weaker than one pulse alone. Pulses strong enough alone are still emitted at once.
  Fold Period: the tags' nominal pulse period (s), or one gyration, a whole number of periods (9 s for 1 s pulses at 40 deg/s), so the folded pulses meet the turning antenna at one angle and keep its gain (docs/detector.md "Folding one gyration apart"); the folded pulses then leave up to (K - 1) x 9 s late, so raise the Tracker's Max lateness to match (29 s for K = 4). Fold Period Tolerance: the true period lies within +- this of it (s). Fold Jitter: each pulse lies within +- this of a regular train (s). Fold Carrier Drift: carrier change allowed across the K pulses (Hz; up to half a frequency cell, about 8 Hz, costs nothing). Larger tolerances test more hypotheses and need a higher threshold: keep them as small as the tags allow.

  Output message 'pulses' (PMT dict): tag (int), freq_hz, time (s, pulse centre), rssi_db (pulse amplitude, dBFS + offset, corrected for the noise bias), rssi_sigma_db (its standard deviation from the SNR, dB), folded (bool; fold_id, int, when true), snr_db (matched-filter output SNR, an estimate of pulse E/N0; threshold on it for confidence), noise_db (noise power per input sample, dBFS + offset), width_s, pose_valid (bool) and, when valid, x, y, z (ENU m) and yaw (antenna heading, rad clockwise from north), with roll and pitch (rad) when the poses carry them: then yaw, roll, pitch are the antenna frame's attitude (the airframe's turned by the mounting offset; docs/architecture.md Conventions).
  Input message 'pose' (PMT dict): time, x, y, z, yaw (optional yaw_rate, rad/s, used to unwrap fast spins; optional roll and pitch together, rad as MAVLink ATTITUDE, at most 60 deg). Malformed poses are dropped with a warning.

  Bad input never stops detection: NaN/Inf samples are replaced by zero and, like runs of 64 or more exact zeros, suspend detection only over the windows they touch (pulses touching them are dropped); detection resumes right after. Samples at full scale (clipping) or beyond it (wrong format or scaling), a noise floor outside -140..+10 dBFS and pulses all rejected for their width (wrong sample rate) are counted and logged (at most every 10 s of stream, and in full at stop); the counters are the block's nonfinite_samples(), clipped_samples(), over_range_samples(), zero_samples(), zero_spans(), skipped_samples(), defect_counts() and defects().

file_format: 1
