id: gyrocopter_tag_state
label: Tag State
category: '[GyroCopter]'
flags: [python]

parameters:
- id: tag_freqs
  label: Tag carriers (Hz)
  dtype: real_vector
  default: '[150.1e6]'
- id: rates
  label: Collar periods (s)
  dtype: raw
  default: '[1.0]'
- id: freq_tolerance
  label: Carrier tolerance (Hz)
  dtype: real
  default: '2000.0'

inputs:
- domain: message
  id: pulses

outputs:
- domain: message
  id: tag_state
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: gyrocopter.tag_state(tag_freqs=${tag_freqs}, rates=${rates}, freq_tolerance=${freq_tolerance})

asserts:
- ${ len(tag_freqs) >= 1 }
- ${ freq_tolerance > 0 }

documentation: |-
  Characterizes each tag from its pulses (docs/detector.md "Tags characterized in flight"): its carrier offset from the nominal and its drift (a Kalman filter on the pulses' measured carriers), its pulse period and jitter (pulse times fitted as a regular train, missed pulses counted as whole periods), and a switch between the pulse rates its collar allows (a CUSUM over the rates), announced in the log and in the message. Warns once when a tag's carrier runs more than half the tolerance off its nominal (off_nominal in every message while it does).

  tag_freqs: the nominal carriers (Hz), as the pulse_detector's.
  rates: the periods (s) the collars may pulse at (active, resting, mortality: a site file's collar rates): one list for every tag, e.g. [1.0, 1.5, 0.75], or one list per tag, e.g. [[1.0, 1.5], [1.5, 0.75]]; the first of each is assumed until the pulses tell.
  freq_tolerance: the pulse_detector's carrier tolerance (Hz); off_nominal beyond half of it.
  Ports: pulses (in, pulse dicts), tag_state (out: tag, time, carrier_hz, carrier_offset_hz, carrier_sd_hz, drift_hz_per_s, drift_sd_hz_per_s, period_s, period_sd_s, jitter_s, rate_period_s, pulses, missed_pulses, outliers, locked, off_nominal, switched and, when switched, switch_from_s, switch_since; docs/architecture.md). Connect tag_state to the pulse_detector's tag_state input: its channel window then follows the tracked carrier and its folds the tracked period.

file_format: 1
