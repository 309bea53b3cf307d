id: gyrocopter_mavlink_telemetry
label: MAVLink Telemetry (pose source)
category: '[GyroCopter]'
flags: [python]

parameters:
- id: connection
  label: Connection or .tlog
  dtype: string
  default: udpin:127.0.0.1:14550
- id: origin_lat
  label: Origin latitude (deg, None = local NED)
  dtype: raw
  default: None
- id: origin_lon
  label: Origin longitude (deg, None = local NED)
  dtype: raw
  default: None
- id: origin_alt
  label: Origin altitude AMSL (m)
  dtype: real
  default: '0.0'
- id: replay_start_time
  label: Receiver time zero (UNIX s, SigMF path or None)
  dtype: raw
  default: None
- id: pace
  label: Replay pace (x real time, 0 = fast)
  dtype: real
  default: '1.0'
- id: position_source
  label: Position source
  dtype: enum
  default: auto
  options: [auto, global, local]
  option_labels: [Auto, GLOBAL_POSITION_INT, LOCAL_POSITION_NED]
- id: link_timeout_s
  label: Link timeout (s)
  dtype: real
  default: '2.0'
  hide: part
- id: max_lead_s
  label: Max lead over clock (s)
  dtype: real
  default: '5.0'
  hide: part
- id: baud
  label: Serial baud
  dtype: int
  default: '57600'
  hide: part
- id: source_system
  label: Own MAVLink system id (0 = the vehicle's)
  dtype: int
  default: '0'
  hide: part
- id: request_rate_hz
  label: Request stream rate (Hz, 0 = no)
  dtype: real
  default: '0.0'
  hide: part
- id: target_system
  label: Vehicle system id
  dtype: int
  default: '1'
  hide: part
- id: target_component
  label: Vehicle component id
  dtype: int
  default: '1'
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
- id: finish_when_done
  label: Finish when replay ends
  dtype: bool
  default: 'False'
  hide: part

inputs:
- domain: message
  id: clock
  optional: true

outputs:
- domain: message
  id: pose
  optional: true
- domain: message
  id: clock_offset
  optional: true

templates:
  imports: from gnuradio import gyrocopter
  make: |-
    gyrocopter.mavlink_telemetry(${connection}, origin_lat=${origin_lat}, origin_lon=${origin_lon},
        origin_alt=${origin_alt}, replay_start_time=${replay_start_time}, pace=${pace},
        position_source=${repr(position_source)}, link_timeout_s=${link_timeout_s},
        max_lead_s=${max_lead_s}, baud=${baud}, source_system=${source_system},
        request_rate_hz=${request_rate_hz}, finish_when_done=${finish_when_done},
        target_system=${target_system}, target_component=${target_component},
        allow_remote=${allow_remote}, signing_key_file=${signing_key_file})

asserts:
- ${ pace >= 0 }
- ${ link_timeout_s > 0 }
- ${ max_lead_s > 0 }
- ${ 0 <= target_system <= 255 and 1 <= target_component <= 255 }

documentation: |-
  Reads vehicle telemetry from a live MAVLink link (a pymavlink connection string: udpin:/udpout:, tcp:, or a serial device) or replays a MAVLink .tlog, and publishes pose messages (time, x, y, z, yaw, vx, vy, vz, yaw_rate) in the local ENU frame: LOCAL_POSITION_NED is converted NED -> ENU, or GLOBAL_POSITION_INT geodetic -> local about the origin; yaw (rad, clockwise from north) and yaw rate come from ATTITUDE, one pose per ATTITUDE message, with the position extrapolated to its time. Times are on the receiver clock: autopilot time_boot_ms mapped onto the host clock read once and advanced without steps, as UHD's rx_time is with Sync = PC Clock (live: TIMESYNC round trips where the autopilot answers them, else the least-delayed message; SYSTEM_TIME gives the autopilot's GPS UTC, and the offset between it and the receiver clock is reported and recorded; docs/field.md, One clock), or tlog record time minus the IQ recording's start time (replay), so poses and pulses share one clock. A replay can be paced to real time (or a multiple), and bounded by the clock port to stay within max_lead_s of the sample stream. A lost link, port errors and garbled bytes are reported in the log and survived. Live, only the vehicle's own messages (target system/component, default 1/1) are used and others are counted; the link stays on 127.0.0.1 unless Allow remote; with a signing passphrase file, unsigned or wrongly signed frames are refused and counted. It heartbeats as a companion computer (MAV_TYPE_ONBOARD_CONTROLLER, the vehicle's system id, component 192), never as a ground station. A replay follows the same target system/component (both compared; every other sender is reported with its count), or with target system 0 the autopilot that sends the most position messages (announced in the log). Positions that jump further than the reported velocity and the airframe allow (GPS glitches) are dropped and counted, live and in replay; an autopilot reboot re-anchors the boot clock. docs/simulator.md describes the conversions, docs/field.md the safety rules.

  connection: pymavlink connection string (udpin:127.0.0.1:PORT from a router such as MAVProxy, tcp:127.0.0.1:PORT, a serial device) or path of a .tlog file (replay).
  origin_lat: latitude of the ENU origin in degrees (None: use LOCAL_POSITION_NED, the autopilot's EKF origin).
  origin_lon: longitude of the ENU origin in degrees (None as above).
  origin_alt: altitude of the origin in metres above mean sea level (z = AMSL altitude - origin_alt).
  replay_start_time: receiver time zero as UNIX seconds, or the path of the SigMF recording whose core:datetime is time zero; None: the first tlog record (replay) or 0 = UNIX time (live).
  pace: replay speed as a multiple of real time (1 = as recorded, 0 = as fast as possible); ignored on a live link.
  position_source: auto (GLOBAL_POSITION_INT if an origin is given, else LOCAL_POSITION_NED), global or local.
  link_timeout_s: seconds without any message after which a live link is reported lost.
  max_lead_s: seconds a replay may run ahead of the latest clock message.
  baud: serial baud rate (serial connections only).
  source_system: MAVLink system id this block uses when it sends heartbeats and stream requests (0 = the vehicle's; component 192).
  request_rate_hz: if > 0, ask the autopilot (MAV_CMD_SET_MESSAGE_INTERVAL) for ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT and SYSTEM_TIME at this rate, Hz.
  finish_when_done: when a replay ends, mark the block done so a headless flowgraph can finish.
  target_system, target_component: MAVLink ids of the vehicle to follow on a live link (messages of other systems and components are counted and ignored).
  allow_remote: allow a network connection beyond this computer (anyone who can reach the port could inject poses; prefer a router on 127.0.0.1).
  signing_key_file: path of a file (chmod 600) with the MAVLink 2 signing passphrase, the same as set on the autopilot; '' = no signing.
  Ports: clock (in, any message with a time key, e.g. pulses), pose (out), clock_offset (out, live: the clock's state when it changes and every 10 s: clock_offset_s = the autopilot's GPS UTC minus the receiver clock, utc_source autopilot | host, sync timesync | receipt, latency_s; connect it to the SigMF Sink's clock_offset port).

file_format: 1
