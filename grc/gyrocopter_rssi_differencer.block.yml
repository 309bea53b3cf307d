id: gyrocopter_rssi_differencer
label: RSSI Differencer
category: '[GyroCopter]'
flags: [python]

parameters:
- id: m
  label: Window length m (pulses)
  dtype: int
  default: '4'
- id: max_gap
  label: Max gap (s)
  dtype: real
  default: '2.5'
- id: hop
  label: Hop (pulses)
  dtype: int
  default: '1'

inputs:
- domain: message
  id: pulses

outputs:
- domain: message
  id: windows
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: gyrocopter.rssi_differencer(m=${m}, max_gap=${max_gap}, hop=${hop})

asserts:
- ${ m >= 2 }
- ${ max_gap > 0 }
- ${ 1 <= hop <= m }

documentation: |-
  Collects the pulses of each tag (pulses with pose_valid false are skipped) into windows of m successive RSSI values and publishes each window with its successive differences diff_db[k] = rssi_db[k+1] - rssi_db[k] (GyroCopter paper eq. diff_norm), which cancel the unknown transmit power, path loss and shadowing; what remains depends on the antenna gain at the changing relative bearing (the "pseudo-bearing"). Window message: tag, time, m, rssi_db[m], diff_db[m-1], time_s[m], x[m], y[m], z[m], yaw[m] (docs/architecture.md).

  m: pulses per window (>= 2, default 4).
  max_gap: seconds; a longer time between two pulses of one tag restarts its window (default 2.5 s, bridging one missed pulse at 1 Hz).
  hop: pulses between the starts of successive windows; 1 is the paper's rolling window (each pulse enters up to m-1 windows), m gives disjoint windows (each pulse once).
  Ports: pulses (in, pulse dicts), windows (out, window dicts).

file_format: 1
