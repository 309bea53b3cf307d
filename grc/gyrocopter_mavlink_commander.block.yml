id: gyrocopter_mavlink_commander
label: MAVLink Commander
category: '[GyroCopter]'
flags: [python]

parameters:
- id: connection
  label: Connection
  dtype: string
  default: udpout:127.0.0.1:14550
- id: enable
  label: Enable (send commands)
  dtype: bool
  default: 'False'
- id: autopilot
  label: Autopilot
  dtype: enum
  default: ardupilot
  options: [ardupilot, px4]
  option_labels: [ArduCopter (GUIDED), PX4 (OFFBOARD)]
- id: rate_hz
  label: Stream rate (Hz)
  dtype: real
  default: '10.0'
- id: setpoint_timeout_s
  label: Planner timeout (s)
  dtype: real
  default: '0.5'
- id: set_mode
  label: Request GUIDED/OFFBOARD
  dtype: bool
  default: 'True'
- id: arm
  label: Arm
  dtype: bool
  default: 'False'
- id: mode_delay_s
  label: Stream before mode request (s)
  dtype: real
  default: '1.2'
  hide: part
- id: target_system
  label: Autopilot system id
  dtype: int
  default: '1'
  hide: part
- id: target_component
  label: Autopilot component id
  dtype: int
  default: '1'
  hide: part
- id: source_system
  label: Own system id
  dtype: int
  default: '1'
  hide: part
- id: source_component
  label: Own component id
  dtype: int
  default: '191'
  hide: part
- id: baud
  label: Serial baud
  dtype: int
  default: '57600'
  hide: part

inputs:
- domain: message
  id: setpoints
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: |-
    gyrocopter.mavlink_commander(${connection}, enable=${enable}, autopilot=${repr(autopilot)},
        rate_hz=${rate_hz}, setpoint_timeout_s=${setpoint_timeout_s}, set_mode=${set_mode},
        arm=${arm}, mode_delay_s=${mode_delay_s}, target_system=${target_system},
        target_component=${target_component}, source_system=${source_system},
        source_component=${source_component}, baud=${baud})

asserts:
- ${ rate_hz >= 5 }
- ${ setpoint_timeout_s > 0 }

documentation: |-
  Streams the planner's latest setpoint to an ArduCopter or PX4 autopilot over MAVLink (pymavlink) as SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED with type_mask 0x5C7 (1479: velocity + yaw rate; ENU is converted to NED here and only here; yaw rate in rad/s), from its own thread at rate_hz, independent of the 1 Hz replanning (PX4 leaves OFFBOARD below 2 Hz, ArduCopter stops after 3 s). It sends HEARTBEAT as a companion computer (MAV_TYPE_ONBOARD_CONTROLLER), can request GUIDED (ArduCopter custom mode 4) or OFFBOARD (PX4 main mode 6) once, and never fights a pilot who switches away. When the planner is silent for longer than the timeout it streams zero velocity and zero yaw rate (hold). With Enable off (the default) it opens no connection and sends nothing at all. Malformed setpoints are dropped with a warning. See docs/planner.md and docs/field.md.

  connection: pymavlink connection string (udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT or a serial device such as /dev/ttyACM0).
  enable: send anything at all; off by default for safety.
  autopilot: ardupilot (GUIDED, custom mode 4) or px4 (OFFBOARD, main mode 6).
  rate_hz: setpoint stream rate, Hz (at least 5).
  setpoint_timeout_s: planner silence after which hold is streamed, seconds.
  set_mode: request GUIDED/OFFBOARD once streaming (retried until acknowledged, at most 5 times).
  arm: also send an arm command after the mode request (off: the pilot arms and takes off).
  mode_delay_s: seconds of streaming before the mode request (PX4 needs at least 1).
  target_system, target_component: the autopilot's MAVLink ids.
  source_system, source_component: this block's MAVLink ids (onboard computer: component 191).
  baud: baud rate when the connection is a serial device.
  Ports: setpoints (in).

file_format: 1
