id: gyrocopter_vehicle_simulator
label: Vehicle Simulator (sample time)
category: '[GyroCopter]'
flags: [python]

parameters:
- id: samp_rate
  label: Sample rate (Hz)
  dtype: real
  default: samp_rate
- id: start_time
  label: Start time (s)
  dtype: real
  default: '0.0'
- id: x
  label: Start east x (m)
  dtype: real
  default: '0.0'
- id: y
  label: Start north y (m)
  dtype: real
  default: '0.0'
- id: z
  label: Start height z (m)
  dtype: real
  default: '30.0'
- id: yaw_deg
  label: Start heading (deg)
  dtype: real
  default: '0.0'
- id: pose_rate_hz
  label: Pose rate (Hz)
  dtype: real
  default: '25.0'
- id: setpoint_timeout_s
  label: Setpoint timeout (s)
  dtype: real
  default: '3.0'
- id: max_speed
  label: Max speed (m/s)
  dtype: real
  default: '15.0'
  hide: part
- id: max_accel
  label: Max acceleration (m/s^2)
  dtype: real
  default: '4.0'
  hide: part
- id: velocity_tau_s
  label: Velocity time constant (s)
  dtype: real
  default: '0.6'
  hide: part
- id: yaw_rate_tau_s
  label: Yaw-rate time constant (s)
  dtype: real
  default: '0.3'
  hide: part
- id: max_yaw_rate_deg
  label: Max yaw rate (deg/s)
  dtype: real
  default: '200.0'
  hide: part

inputs:
- domain: stream
  dtype: complex
- domain: message
  id: setpoints
  optional: true

outputs:
- domain: message
  id: pose
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: |-
    gyrocopter.vehicle_simulator(samp_rate=${samp_rate}, start_time=${start_time}, x=${x}, y=${y},
        z=${z}, yaw_deg=${yaw_deg}, pose_rate_hz=${pose_rate_hz},
        setpoint_timeout_s=${setpoint_timeout_s}, max_speed=${max_speed}, max_accel=${max_accel},
        velocity_tau_s=${velocity_tau_s}, yaw_rate_tau_s=${yaw_rate_tau_s},
        max_yaw_rate_deg=${max_yaw_rate_deg})

asserts:
- ${ samp_rate > 0 }
- ${ pose_rate_hz > 0 }

documentation: |-
  A kinematic multirotor (first-order velocity and yaw-rate response with speed, acceleration and yaw-rate limits) that follows velocity + yaw-rate setpoints inside a flowgraph, clocked by the IQ stream it consumes: sample n is time start_time + n / samp_rate, so a closed-loop mission (RF simulator -> pulse_detector -> rssi_differencer -> tracker -> planner -> this block) runs on sample time, faster than real time. Connect it to the same source as the pulse detector. It publishes a pose (time, x, y, z, yaw, vx, vy, vz, yaw_rate; ENU, heading clockwise from north) every 1 / pose_rate_hz seconds of sample time and, like ArduCopter in GUIDED, stops when setpoints stop for longer than the timeout. Malformed setpoints are dropped with a warning.

  samp_rate: sample rate of the clocking IQ stream, Hz.
  start_time: time of the first sample, seconds.
  x, y, z: start position, metres ENU (east, north, up).
  yaw_deg: start heading, degrees clockwise from north.
  pose_rate_hz: pose messages per second of sample time, Hz.
  setpoint_timeout_s: seconds of sample time without setpoints after which the vehicle stops.
  max_speed: horizontal and vertical speed limit, m/s.
  max_accel: acceleration limit, m/s^2.
  velocity_tau_s: time constant of the velocity response, seconds.
  yaw_rate_tau_s: time constant of the yaw-rate response, seconds.
  max_yaw_rate_deg: yaw-rate limit, deg/s.
  Ports: IQ stream (in), setpoints (in), pose (out).

file_format: 1
