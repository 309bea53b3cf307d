"""The MAVLink boundary (docs/architecture.md, "Packages"): the only package
besides the ``*_block.py`` adapters that imports pymavlink.

* ``link``: pymavlink import and dialect set-up, loopback-only connections,
  peer filter, MAVLink 2 signing, the boot clock, the streaming-thread base;
* ``codec``: pose <-> telemetry encoding (NED <-> ENU through core.frames),
  the pose assembler, setpoint encoding;
* ``modes``: ArduCopter / PX4 flight modes (GUIDED, OFFBOARD, LOITER, ...);
* ``clock``: one clock: the autopilot's boot clock (TIMESYNC) and GPS UTC
  (SYSTEM_TIME) on the receiver clock, the offset the recordings store;
* ``limits``: the airframe's limits and the geofence with braking distance;
* ``commander``: setpoints to the autopilot (SET_POSITION_TARGET_LOCAL_NED)
  behind the mode gate, the limits and the geofence; ground-station messages;
* ``gcs_reports``: the tag reports for the ground station (STATUSTEXT,
  NAMED_VALUE_FLOAT), sent by the commander;
* ``telemetry_source``: live link or tlog -> ENU poses;
* ``simulated_vehicle``: a multirotor speaking MAVLink over UDP
  (``gyrocopter vehicle``).
"""
