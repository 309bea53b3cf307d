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
- id: area
  label: Geofence area (xmin, xmax, ymin, ymax) m
  dtype: raw
  default: (0.0, 1000.0, 0.0, 1000.0)
- id: geofence_margin
  label: Geofence margin (m)
  dtype: real
  default: '50.0'
- id: max_speed_h
  label: Airframe max horizontal speed (m/s)
  dtype: real
  default: '12.0'
- id: max_speed_v
  label: Airframe max vertical speed (m/s)
  dtype: real
  default: '2.5'
- id: max_yaw_rate_deg
  label: Airframe max yaw rate (deg/s)
  dtype: real
  default: '90.0'
- id: max_decel
  label: Airframe braking deceleration (m/s^2)
  dtype: real
  default: '2.5'
- id: rate_hz
  label: Stream rate (Hz)
  dtype: real
  default: '10.0'
  hide: part
- id: setpoint_timeout_s
  label: Planner timeout (s)
  dtype: real
  default: '0.5'
  hide: part
- id: pose_timeout_s
  label: Pose timeout (s)
  dtype: real
  default: '0.8'
  hide: part
- id: heartbeat_timeout_s
  label: Autopilot heartbeat timeout (s)
  dtype: real
  default: '1.5'
  hide: part
- id: set_mode
  label: Request GUIDED/OFFBOARD once at start
  dtype: bool
  default: 'False'
  hide: part
- id: handover_mode
  label: Hand-over mode ('' = LOITER / POSCTL)
  dtype: string
  default: ''
  hide: part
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
  label: Own system id (0 = the vehicle's)
  dtype: int
  default: '0'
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
- id: allow_remote
  label: Allow a link beyond 127.0.0.1
  dtype: bool
  default: 'False'
  hide: part
- id: signing_key_file
  label: MAVLink 2 signing passphrase file ('' = off)
  dtype: string
  default: ''
  hide: part
- id: gcs_rate_hz
  label: Ground-station messages per second
  dtype: real
  default: '1.0'
  hide: part
- id: gcs_when_disabled
  label: Ground-station messages while disabled
  dtype: bool
  default: 'False'
  hide: part
- id: guided_limits
  label: ArduPilot guided limits (s, m, m, m | auto)
  dtype: raw
  default: None
  hide: part

inputs:
- domain: message
  id: setpoints
  optional: true
- domain: message
  id: pose
  optional: true
- domain: message
  id: gcs
  optional: true

outputs:
- domain: message
  id: status
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: |-
    gyrocopter.mavlink_commander(${connection}, enable=${enable}, autopilot=${repr(autopilot)},
        rate_hz=${rate_hz}, setpoint_timeout_s=${setpoint_timeout_s}, set_mode=${set_mode},
        handover_mode=${handover_mode}, mode_delay_s=${mode_delay_s},
        heartbeat_timeout_s=${heartbeat_timeout_s}, pose_timeout_s=${pose_timeout_s},
        max_speed_h=${max_speed_h}, max_speed_v=${max_speed_v},
        max_yaw_rate_deg=${max_yaw_rate_deg}, max_decel=${max_decel}, area=${area},
        geofence_margin=${geofence_margin}, target_system=${target_system},
        target_component=${target_component}, source_system=${source_system},
        source_component=${source_component}, baud=${baud}, allow_remote=${allow_remote},
        signing_key_file=${signing_key_file}, gcs_rate_hz=${gcs_rate_hz},
        gcs_when_disabled=${gcs_when_disabled}, guided_limits=${guided_limits})

asserts:
- ${ rate_hz >= 5 }
- ${ setpoint_timeout_s > 0 }
- ${ pose_timeout_s > 0 }
- ${ heartbeat_timeout_s > 0 }
- ${ max_speed_h > 0 and max_speed_v > 0 and max_yaw_rate_deg > 0 and max_decel > 0 }
- ${ 1 <= target_system <= 255 and 1 <= target_component <= 255 }

documentation: |-
  Streams the planner's latest setpoint to an ArduCopter or PX4 autopilot over MAVLink as SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED, type_mask 1479: velocity + yaw rate; ENU is converted to NED here only; yaw rate in rad/s) from its own thread at rate_hz, and owns the companion computer's link to the autopilot. docs/field.md, "Flight safety", has the table of what it does in each situation.

  Mode gate: motion setpoints are sent only while the autopilot's own heartbeat (target system/component) shows it armed in GUIDED / OFFBOARD and the pilot handed over (switched into that mode) while the flowgraph runs. Outside it nothing is sent to ArduCopter and only zero-velocity holds to PX4 (which refuses OFFBOARD without a setpoint stream). On a pilot takeover, or when the heartbeat is missing for the heartbeat timeout, motion stops within one heartbeat period, the change is announced on the status port, in the log and as a MAVLink STATUSTEXT, and the mode is never requested again. It never arms. Set mode (off by default) requests GUIDED / OFFBOARD once at start, only if the vehicle is armed in the hand-over mode.

  Limits: every setpoint is clamped to the airframe's speed, climb and yaw-rate limits (non-finite: hold), and kept inside the geofence (area + margin) with the braking distance v^2/(2 max_decel) from the latest pose (pose port; without a fresh pose only holds are sent). No exception stops the streaming thread: it logs, sends a hold and goes on.

  Guided limits (ArduPilot only; None = not sent): at each hand-over to GUIDED the commander sends MAV_CMD_DO_GUIDED_LIMITS (param1 the longest time under external control in s, param2 / param3 the altitude band in m, param4 the largest horizontal distance in m from the hand-over point; 0 = no limit), given as (timeout_s, alt_min_m, alt_max_m, horiz_max_m) or "timeout,min,max,auto": auto takes the farthest corner of area + margin from the hand-over point plus 20 m. The COMMAND_ACK is logged and announced on the status port (guided_limits); a refusal (ArduCopter answers UNSUPPORTED outside an AUTO mission's NAV_GUIDED_ENABLE) is a warning and a STATUSTEXT, never a stop: the autopilot's fence stays the backstop (docs/field.md "Autopilot backstops").

  Peers: only the target's heartbeats and ACKs count; the link stays on 127.0.0.1 unless Allow remote; optional MAVLink 2 signing with the passphrase in a file. Heartbeats as a companion computer (MAV_TYPE_ONBOARD_CONTROLLER, the vehicle's system id, component 191).

  With Enable off (the default) it opens no connection and sends nothing at all. Malformed messages are dropped with a warning. See docs/planner.md and docs/field.md.

  connection: pymavlink connection string (udpout:127.0.0.1:PORT to a router such as MAVProxy, tcp:127.0.0.1:PORT, or a serial device such as /dev/ttyACM0).
  enable: send anything at all; off by default for safety.
  autopilot: ardupilot (GUIDED, custom mode 4) or px4 (OFFBOARD, main mode 6).
  area, geofence_margin: the geofence, the same as the planner's (ENU metres).
  max_speed_h, max_speed_v, max_yaw_rate_deg, max_decel: the airframe's limits (defaults: a typical 5 kg multirotor at ArduCopter's default navigation limits); set them to your airframe's tested values.
  rate_hz: setpoint stream rate, Hz (at least 5).
  setpoint_timeout_s: planner silence after which hold is streamed, seconds.
  pose_timeout_s: pose age after which only holds are streamed, seconds.
  heartbeat_timeout_s: autopilot heartbeat silence that stops motion, seconds.
  set_mode: request GUIDED/OFFBOARD once at start, only from the hand-over mode (retried at most 5 times).
  handover_mode: the mode the pilot hands over from ('' = LOITER for ArduCopter, POSCTL for PX4).
  mode_delay_s: PX4: seconds of streaming before the mode request (at least 1).
  target_system, target_component: the autopilot's MAVLink ids.
  source_system, source_component: this block's MAVLink ids (0 = the vehicle's system id; component 191).
  baud: baud rate when the connection is a serial device.
  allow_remote: allow a network connection beyond this computer (anyone who can reach the port could read the link; prefer a router on 127.0.0.1).
  signing_key_file: path of a file (chmod 600) with the MAVLink 2 signing passphrase, the same as set on the autopilot; '' = no signing.
  gcs_rate_hz: ground-station messages (gcs port) per second at most, in bursts of 2; a value of a name already waiting is replaced by the newer one; past 20 waiting the oldest value, else the oldest text, is dropped.
  gcs_when_disabled: with Enable = No, still open the link for the ground-station messages (the tag reports) and heartbeats as a companion computer; no setpoint, hold or mode request is ever sent.
  Ports: setpoints (in), pose (in), gcs (in: text -> STATUSTEXT, {name, value} -> NAMED_VALUE_FLOAT), status (out).

file_format: 1
