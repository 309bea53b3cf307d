id: gyrocopter_rf_simulator_source
label: RF Simulator Source (scenario IQ)
category: '[GyroCopter]'
# throttle: it paces its flowgraph (its realtime option, or lockstep with the poses),
# so grcc does not ask for a Throttle block
flags: [python, throttle]

parameters:
- id: scenario
  label: Scenario (YAML path or bundled name)
  dtype: string
  default: paper_sim
- id: mode
  label: Vehicle pose from
  dtype: enum
  default: pose
  options: [pose, scripted]
  option_labels: [pose messages (closed loop), scripted path (open loop)]
- id: seed
  label: Seed (-1 = scenario's)
  dtype: int
  default: '-1'
- id: duration_s
  label: Duration (s, 0 = endless)
  dtype: real
  default: '0.0'
- id: realtime
  label: Throttle to real time
  dtype: bool
  default: 'False'

inputs:
- domain: message
  id: pose
  optional: true

outputs:
- domain: stream
  dtype: complex
- domain: message
  id: truth
  optional: true
- domain: message
  id: telemetry
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: |-
    gyrocopter.rf_simulator_source(${scenario}, mode=${repr(mode)}, seed=${seed},
        duration_s=${duration_s}, realtime=${realtime})

asserts:
- ${ duration_s >= 0 }

documentation: |-
  Complex baseband IQ of a scenario's radio tags as the gyrating vehicle's directional antenna receives them, for closed-loop flowgraphs without a radio: every tag pulse (OOK, at the tag's carrier with drift and a random phase) gets the amplitude of the pulse-level model (log-distance path loss, antenna gain at the relative bearing, ITU knife-edge terrain loss, RSSI noise), plus thermal noise and the scenario's impairments. The amplitude convention is the pulse_detector's: run it with rssi_offset_db = the scenario's receiver.full_scale_dbm and it reports dBm at the antenna port. Sample rate and centre frequency are the scenario's receiver.samp_rate and receiver.center_freq; the stream clock is sample index / sample rate from 0. In pose mode the vehicle pose comes from pose messages (vehicle_simulator or mavlink_telemetry), in scripted mode the block flies the scenario's scripted path and publishes the poses on telemetry. Each simulated pulse and its ground truth (true position, true RSSI, relative bearing, detected) is published on truth. docs/simulator.md has the model and its calibration.

  scenario: scenario YAML file or bundled name (paper_sim, field_trial).
  mode: pose (pose messages drive the vehicle, the closed loop) or scripted (the scenario's path).
  seed: random seed of the RSSI noise, phases and thermal noise (-1: the scenario's seed).
  duration_s: length of the stream in seconds (0: endless).
  realtime: sleep so samples come out no faster than real time (needed when poses come from a real-time vehicle).
  Ports: pose (in), truth (out), telemetry (out, scripted mode).

file_format: 1
