id: gyrocopter_stream_clock
label: Stream Clock (replay pacing)
category: '[GyroCopter]'
# throttle: it paces a file replay against its telemetry, so grcc does not ask
# for a Throttle block
flags: [python, throttle]

parameters:
- id: samp_rate
  label: Sample rate (Hz)
  dtype: real
  default: samp_rate
- id: start_time
  label: Start time (s)
  dtype: real
  default: '0.0'
- id: lookahead_s
  label: Lookahead (s)
  dtype: real
  default: '2.0'
- id: interval_s
  label: Clock interval (s)
  dtype: real
  default: '0.25'
  hide: part
- id: pace
  label: Pace (x real time, 0 = fast)
  dtype: real
  default: '0.0'
- id: wait_for_poses
  label: Wait for poses
  dtype: bool
  default: 'True'
  options: ['True', 'False']
  option_labels: ['Yes', 'No']
- id: stall_timeout_s
  label: Stall timeout (wall s)
  dtype: real
  default: '1.0'
  hide: part
- id: first_pose_timeout_s
  label: First pose timeout (wall s)
  dtype: real
  default: '5.0'
  hide: part

inputs:
- label: in
  domain: stream
  dtype: complex
- domain: message
  id: pose
  optional: true

outputs:
- domain: message
  id: clock
  optional: true

templates:
  imports: from gnuradio.gyrocopter.stream_clock_block import stream_clock
  make: |-
    stream_clock(${samp_rate}, start_time=${start_time}, lookahead_s=${lookahead_s},
        interval_s=${interval_s}, pace=${pace}, wait_for_poses=${wait_for_poses},
        stall_timeout_s=${stall_timeout_s}, first_pose_timeout_s=${first_pose_timeout_s})

asserts:
- ${ samp_rate > 0 }
- ${ lookahead_s > 0 }
- ${ interval_s > 0 }
- ${ pace >= 0 }

documentation: |-
  Ties a recorded replay to its sample stream. Connect it beside the pulse_detector to the same IQ source, its clock output to mavlink_telemetry's clock input and mavlink_telemetry's pose output to its pose input. It publishes {time} = the receiver time the stream has reached plus the lookahead, so the telemetry replay (pace 0) reads at most its max_lead_s beyond it, and before consuming each block of samples it waits until the poses have reached that time; a source cannot overwrite samples a reader has not consumed, so the detector runs at most one stream buffer ahead of this block and every pulse finds its pose. Telemetry that ends or has a gap is detected by a wall-clock stall timeout (the block then stops waiting until poses resume). With pace > 0 it also holds the stream to that multiple of real time (the paced replay; no Throttle block needed).

  samp_rate: sample rate of the stream, Hz.
  start_time: receiver time of the first sample, s (0 for a file: time counts from its first sample).
  lookahead_s: how far beyond the stream position to publish the clock and wait for poses, s; keep it longer than one stream buffer and shorter than mavlink_telemetry's max_lead_s.
  interval_s: at most one clock message per this much stream time, s.
  pace: 0 = as fast as possible; > 0 = that multiple of real time (1 = as recorded).
  wait_for_poses: No = only publish the clock (nothing connected to the pose input).
  stall_timeout_s: stop waiting when no pose has arrived for this long, wall-clock s.
  first_pose_timeout_s: how long to wait for the first pose at the start, wall-clock s.
  Ports: in (complex stream), pose (message in), clock (message out).

file_format: 1
