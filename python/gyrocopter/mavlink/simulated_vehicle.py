"""A simulated multirotor that speaks real MAVLink over UDP, in real time.

No ArduPilot or PX4 SITL can be installed on the project's machines, so this
is the closed-loop MAVLink peer for ``mavlink_commander`` (and a telemetry
source for ``mavlink_telemetry``): the kinematic ``MultirotorModel`` of
``sim/vehicle.py`` behind the subset of the autopilot protocol that the
project uses (docs/planner.md, docs/field.md, "MAVLink facts"):

* accepts SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED with
  velocity + yaw rate (type_mask 0x5C7 = 1479) or position + yaw rate
  (0x5F8 = 1528); other frames and masks are counted and ignored, as an
  autopilot would; setpoints are only followed in GUIDED (ArduCopter) or
  OFFBOARD (PX4) and while armed;
* COMMAND_LONG: MAV_CMD_DO_SET_MODE (ArduCopter custom mode 4 = GUIDED;
  PX4 main mode 6 = OFFBOARD, accepted only after >= 1 s of setpoints above
  2 Hz, as PX4 does), MAV_CMD_COMPONENT_ARM_DISARM,
  MAV_CMD_SET_MESSAGE_INTERVAL (rate changes), MAV_CMD_NAV_TAKEOFF; every
  command is answered with COMMAND_ACK;
* setpoint loss: ArduCopter stops (zero velocity, zero yaw rate) when
  setpoints stop for ``guided_timeout_s`` (GUID_TIMEOUT, 3 s); PX4 fails
  over from OFFBOARD to AUTO.LOITER after ``offboard_loss_s`` (COM_OF_LOSS_T);
* sends HEARTBEAT and SYSTEM_TIME at 1 Hz, ATTITUDE, LOCAL_POSITION_NED and
  GLOBAL_POSITION_INT at ``telemetry_hz``.

Frames: the model is ENU (x east, y north, z up); LOCAL_NED and the geodetic
position about ``origin`` are produced with core.frames, the only place the
conversion happens.  Heading = MAVLink yaw (clockwise from north).
"""
from __future__ import annotations

import math
import time

from ..sim.vehicle import MultirotorModel
from .codec import TelemetryEncoder, position_from_ned, setpoint_from_ned, tilt_from_acceleration
from .link import BootClock, StreamingThread, import_mavutil
from .modes import (AUTOPILOTS, ARDUCOPTER_GUIDED, ARDUCOPTER_LOITER, PX4_MAIN_AUTO,
                    PX4_MAIN_OFFBOARD, PX4_MAIN_POSCTL, PX4_SUB_AUTO_LOITER, is_control_mode,
                    px4_custom_mode)

TYPE_MASK_VELOCITY_YAW_RATE = 0x5C7   # 1479
TYPE_MASK_POSITION_YAW_RATE = 0x5F8   # 1528


class MavlinkVehicle(StreamingThread):
    """Real-time kinematic multirotor behind MAVLink endpoints.

    Parameters
    ----------
    connections : pymavlink connection strings (e.g. ``udpin:127.0.0.1:14550``);
        commands are accepted on all, telemetry goes to all.
    autopilot : "ardupilot" | "px4" (mode numbers and setpoint-loss rules)
    x, y, z, yaw : initial ENU position (m) and heading (rad); the vehicle
        starts airborne and hovering there
    armed : start armed (the pilot has taken off)
    origin : (lat_deg, lon_deg, alt_m) of the ENU origin, for GLOBAL_POSITION_INT
    step_hz : integration rate of the model (Hz)
    telemetry_hz : rate of ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT (Hz)
    guided_timeout_s : ArduCopter GUID_TIMEOUT (s)
    offboard_loss_s : PX4 COM_OF_LOSS_T (s)
    model_kwargs : extra MultirotorModel parameters (max_speed, max_accel, ...)
    clock : monotonic clock (s); tests drive ``step`` with explicit times
    """

    def __init__(self, connections=("udpin:127.0.0.1:14550",), autopilot="ardupilot",
                 x=0.0, y=0.0, z=30.0, yaw=0.0, armed=True,
                 origin=(-34.4400, 148.7200, 450.0), step_hz=50.0, telemetry_hz=10.0,
                 guided_timeout_s=3.0, offboard_loss_s=1.0, system_id=1, model_kwargs=None,
                 clock=None, log=None):
        if autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be one of {AUTOPILOTS}, got {autopilot!r}")
        if isinstance(connections, str):
            connections = (connections,)
        if not connections:
            raise ValueError("connections: give at least one MAVLink connection string")
        for name, value in (("step_hz", step_hz), ("telemetry_hz", telemetry_hz),
                            ("guided_timeout_s", guided_timeout_s),
                            ("offboard_loss_s", offboard_loss_s)):
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        super().__init__("mavlink-vehicle", 1.0 / float(step_hz), clock=clock, log=log)
        self.mavutil = import_mavutil()
        self.mavlink = self.mavutil.mavlink
        self.connections = tuple(connections)
        self.system_id = int(system_id)
        self.autopilot = autopilot
        self.model = MultirotorModel(x=x, y=y, z=z, yaw=yaw, **(model_kwargs or {}))
        self.origin = tuple(float(v) for v in origin)
        self.step_s = 1.0 / float(step_hz)
        self.telemetry_period_s = 1.0 / float(telemetry_hz)
        self.guided_timeout_s = float(guided_timeout_s)
        self.offboard_loss_s = float(offboard_loss_s)
        self.armed = bool(armed)
        self.custom_mode = (ARDUCOPTER_LOITER if autopilot == "ardupilot"
                            else px4_custom_mode(PX4_MAIN_POSCTL))
        self.links = []
        self.stats = {"setpoints": 0, "setpoints_ignored": 0, "commands": 0}
        self.last_setpoint = None          # (vx, vy, vz, yaw_rate) ENU, as followed
        self._setpoint_times = []          # wall times of recent setpoints (PX4 rule)
        self._last_setpoint_wall = None
        self._position_target = None       # ENU (x, y, z) for position setpoints
        self.encoder = TelemetryEncoder(self.origin)
        self._boot = None
        self._times = None                 # next step / telemetry / heartbeat, last step
        self._last_telemetry_v = None      # (time, vx, vy) for the reported tilt

    # -- modes -----------------------------------------------------------
    @property
    def in_control_mode(self):
        """True in GUIDED (ArduCopter) / OFFBOARD (PX4): setpoints are followed."""
        return is_control_mode(self.autopilot, self.custom_mode)

    # -- incoming ----------------------------------------------------------
    def _handle(self, link, msg, now):
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._on_setpoint(msg, now)
        elif kind == "COMMAND_LONG":
            self._on_command(link, msg, now)

    def _on_setpoint(self, msg, now):
        mask = int(msg.type_mask) & 0xFFF
        if msg.coordinate_frame != self.mavlink.MAV_FRAME_LOCAL_NED or \
                mask not in (TYPE_MASK_VELOCITY_YAW_RATE, TYPE_MASK_POSITION_YAW_RATE):
            self.stats["setpoints_ignored"] += 1
            return
        self.stats["setpoints"] += 1
        self._setpoint_times = [t for t in self._setpoint_times if now - t <= 1.0] + [now]
        self._last_setpoint_wall = now
        if not (self.in_control_mode and self.armed):
            return
        if mask == TYPE_MASK_VELOCITY_YAW_RATE:
            self._position_target = None
            self.last_setpoint = setpoint_from_ned(msg.vx, msg.vy, msg.vz, msg.yaw_rate)
        else:
            self._position_target = position_from_ned(msg.x, msg.y, msg.z)
            self.last_setpoint = (0.0, 0.0, 0.0, float(msg.yaw_rate))

    def _on_command(self, link, msg, now):
        m = self.mavlink
        self.stats["commands"] += 1
        result = m.MAV_RESULT_ACCEPTED
        if msg.command == m.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(int(round(msg.param2)), int(round(msg.param3)), now)
        elif msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 >= 0.5
            if not self.armed:
                self._stop_motion()
        elif msg.command == m.MAV_CMD_NAV_TAKEOFF:
            if not (self.armed and self.in_control_mode):
                result = m.MAV_RESULT_DENIED
            else:
                self._position_target = (self.model.x, self.model.y, float(msg.param7))
        elif msg.command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            if int(msg.param1) in (m.MAVLINK_MSG_ID_ATTITUDE, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                   m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) and msg.param2 > 0:
                self.telemetry_period_s = max(msg.param2 * 1e-6, 0.005)
        else:
            result = m.MAV_RESULT_UNSUPPORTED
        link.mav.command_ack_send(msg.command, result)

    def _set_mode(self, main_mode, sub_mode, now):
        m = self.mavlink
        if self.autopilot == "ardupilot":
            self.custom_mode = main_mode
            if main_mode != ARDUCOPTER_GUIDED:
                self._stop_motion()
            return m.MAV_RESULT_ACCEPTED
        if main_mode == PX4_MAIN_OFFBOARD:
            # PX4 refuses OFFBOARD unless setpoints have streamed above 2 Hz
            # for the last second.
            recent = [t for t in self._setpoint_times if now - t <= 1.0]
            if len(recent) < 3 or now - recent[0] < 0.5:
                return m.MAV_RESULT_DENIED
        self.custom_mode = px4_custom_mode(main_mode, sub_mode)
        if main_mode != PX4_MAIN_OFFBOARD:
            self._stop_motion()
        return m.MAV_RESULT_ACCEPTED

    def _stop_motion(self):
        self.last_setpoint = (0.0, 0.0, 0.0, 0.0)
        self._position_target = None

    def _check_setpoint_loss(self, now):
        if not self.in_control_mode or self._last_setpoint_wall is None:
            return
        silent = now - self._last_setpoint_wall
        if self.autopilot == "ardupilot" and silent > self.guided_timeout_s:
            self._stop_motion()
        elif self.autopilot == "px4" and silent > self.offboard_loss_s:
            self.custom_mode = px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER)
            self._stop_motion()

    # -- dynamics ----------------------------------------------------------
    def _command_model(self):
        sp = self.last_setpoint if (self.armed and self.in_control_mode) else None
        if sp is None:
            sp = (0.0, 0.0, 0.0, 0.0)
        vx, vy, vz, yaw_rate = sp
        if self._position_target is not None:
            # position setpoint: proportional approach, the model clips the speed
            gain = 0.5
            tx, ty, tz = self._position_target
            vx, vy, vz = gain * (tx - self.model.x), gain * (ty - self.model.y), gain * (tz - self.model.z)
        self.model.command(vx, vy, vz, yaw_rate)

    # -- outgoing ----------------------------------------------------------
    def _heartbeat(self, link, now):
        m = self.mavlink
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        ap = m.MAV_AUTOPILOT_ARDUPILOTMEGA if self.autopilot == "ardupilot" else m.MAV_AUTOPILOT_PX4
        status = m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY
        link.mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, ap, base, self.custom_mode, status)
        unix_us = int((self._unix0 + self._boot.seconds(now)) * 1e6)
        link.mav.system_time_send(unix_us, self._boot.ms(now))

    def _telemetry_messages(self, now):
        mdl = self.model
        roll = pitch = 0.0
        if self._last_telemetry_v is not None and now > self._last_telemetry_v[0]:
            t0, vx0, vy0 = self._last_telemetry_v
            roll, pitch = tilt_from_acceleration((mdl.vx - vx0) / (now - t0),
                                                 (mdl.vy - vy0) / (now - t0), mdl.yaw)
        self._last_telemetry_v = (now, mdl.vx, mdl.vy)
        fields = self.encoder.fields(self._boot.ms(now), mdl.x, mdl.y, mdl.z, mdl.yaw, mdl.vx,
                                     mdl.vy, mdl.vz, mdl.yaw_rate, roll, pitch)
        return self.encoder.messages(fields)

    def _peer_known(self, link):
        # a udpin endpoint answers every peer that has sent it something
        # (pymavlink keeps them in ``clients``); before that it cannot send
        if getattr(link, "udp_server", False):
            return bool(getattr(link, "clients", None) or getattr(link, "last_address", None))
        return True

    # -- main loop -----------------------------------------------------------
    def open(self):
        self.links = [self.mavutil.mavlink_connection(c, source_system=self.system_id,
                                                      source_component=1)
                      for c in self.connections]
        self._boot = BootClock(self.clock)
        self._unix0 = time.time()
        self._times = None

    def close(self):
        for link in self.links:
            try:
                link.close()
            except OSError:
                pass
        self.links = []

    def poll(self, now):
        for link in self.links:
            for _ in range(100):
                msg = link.recv_match(blocking=False)
                if msg is None:
                    break
                self._handle(link, msg, now)

    def tick(self, now):
        if self._times is None:
            self._times = {"telemetry": now, "heartbeat": now, "last": now}
        times = self._times
        self._check_setpoint_loss(now)
        self._command_model()
        self.model.step(max(0.0, now - times["last"]))
        times["last"] = now
        if now >= times["heartbeat"]:
            times["heartbeat"] += 1.0
            for link in self.links:
                if self._peer_known(link):
                    self._heartbeat(link, now)
        if now >= times["telemetry"]:
            times["telemetry"] = max(times["telemetry"] + self.telemetry_period_s, now - 1.0)
            messages = self._telemetry_messages(now)
            for link in self.links:
                if self._peer_known(link):
                    for msg in messages:
                        link.mav.send(msg)

    def run(self, duration_s=None):
        """Serve in the calling thread until ``stop()`` or ``duration_s`` (wall s)."""
        self.serve(duration_s)
