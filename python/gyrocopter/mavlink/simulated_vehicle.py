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
import os
import threading
import time

from ..core.frames import enu_to_geodetic, enu_to_ned, ned_to_enu, wrap_pi
from ..sim.vehicle import MultirotorModel

AUTOPILOTS = ("ardupilot", "px4")

ARDUCOPTER_GUIDED = 4
ARDUCOPTER_LOITER = 5
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_AUTO_LOITER = 3

TYPE_MASK_VELOCITY_YAW_RATE = 0x5C7   # 1479
TYPE_MASK_POSITION_YAW_RATE = 0x5F8   # 1528


def import_mavutil():
    """pymavlink's mavutil, with MAVLink 2 and the common dialect selected first.

    pymavlink reads MAVLINK20 and MAVLINK_DIALECT at import time; without them
    it sends MAVLink 1 until it first receives a MAVLink 2 packet.
    """
    os.environ.setdefault("MAVLINK20", "1")
    os.environ.setdefault("MAVLINK_DIALECT", "common")
    from pymavlink import mavutil
    return mavutil


def px4_custom_mode(main_mode, sub_mode=0):
    """PX4 custom_mode word of HEARTBEAT: main mode in byte 2, sub mode in byte 3."""
    return (int(main_mode) << 16) | (int(sub_mode) << 24)


class MavlinkVehicle:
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
    """

    def __init__(self, connections=("udpin:127.0.0.1:14550",), autopilot="ardupilot",
                 x=0.0, y=0.0, z=30.0, yaw=0.0, armed=True,
                 origin=(-34.4400, 148.7200, 450.0), step_hz=50.0, telemetry_hz=10.0,
                 guided_timeout_s=3.0, offboard_loss_s=1.0, system_id=1, model_kwargs=None):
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
        self.mavutil = import_mavutil()
        self.mavlink = self.mavutil.mavlink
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
        self.links = [self.mavutil.mavlink_connection(c, source_system=system_id,
                                                      source_component=1)
                      for c in connections]
        self.stats = {"setpoints": 0, "setpoints_ignored": 0, "commands": 0}
        self.last_setpoint = None          # (vx, vy, vz, yaw_rate) ENU, as followed
        self._setpoint_times = []          # wall times of recent setpoints (PX4 rule)
        self._last_setpoint_wall = None
        self._position_target = None       # ENU (x, y, z) for position setpoints
        self._boot = time.monotonic()
        self._stop = threading.Event()
        self._thread = None

    # -- modes -----------------------------------------------------------
    @property
    def in_control_mode(self):
        """True in GUIDED (ArduCopter) / OFFBOARD (PX4): setpoints are followed."""
        if self.autopilot == "ardupilot":
            return self.custom_mode == ARDUCOPTER_GUIDED
        return (self.custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD

    def _time_boot_ms(self):
        return int((time.monotonic() - self._boot) * 1000.0) & 0xFFFFFFFF

    # -- incoming ----------------------------------------------------------
    def _handle(self, link, msg):
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._on_setpoint(msg)
        elif kind == "COMMAND_LONG":
            self._on_command(link, msg)

    def _on_setpoint(self, msg):
        now = time.monotonic()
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
            ve, vn, vu = ned_to_enu(msg.vx, msg.vy, msg.vz)
            self._position_target = None
            self.last_setpoint = (float(ve), float(vn), float(vu), float(msg.yaw_rate))
        else:
            x, y, z = ned_to_enu(msg.x, msg.y, msg.z)
            self._position_target = (float(x), float(y), float(z))
            self.last_setpoint = (0.0, 0.0, 0.0, float(msg.yaw_rate))

    def _on_command(self, link, msg):
        m = self.mavlink
        self.stats["commands"] += 1
        result = m.MAV_RESULT_ACCEPTED
        if msg.command == m.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(int(round(msg.param2)), int(round(msg.param3)))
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

    def _set_mode(self, main_mode, sub_mode):
        m = self.mavlink
        if self.autopilot == "ardupilot":
            self.custom_mode = main_mode
            if main_mode != ARDUCOPTER_GUIDED:
                self._stop_motion()
            return m.MAV_RESULT_ACCEPTED
        if main_mode == PX4_MAIN_OFFBOARD:
            # PX4 refuses OFFBOARD unless setpoints have streamed above 2 Hz
            # for the last second.
            now = time.monotonic()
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
    def _heartbeat(self, link):
        m = self.mavlink
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        ap = m.MAV_AUTOPILOT_ARDUPILOTMEGA if self.autopilot == "ardupilot" else m.MAV_AUTOPILOT_PX4
        status = m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY
        link.mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, ap, base, self.custom_mode, status)
        link.mav.system_time_send(int(time.time() * 1e6), self._time_boot_ms())

    def _telemetry(self, link):
        mdl = self.model
        t_ms = self._time_boot_ms()
        n, e, d = enu_to_ned(mdl.x, mdl.y, mdl.z)
        vn, ve, vd = enu_to_ned(mdl.vx, mdl.vy, mdl.vz)
        yaw = float(wrap_pi(mdl.yaw))
        link.mav.attitude_send(t_ms, 0.0, 0.0, yaw, 0.0, 0.0, float(mdl.yaw_rate))
        link.mav.local_position_ned_send(t_ms, float(n), float(e), float(d),
                                         float(vn), float(ve), float(vd))
        lat, lon, alt = enu_to_geodetic(mdl.x, mdl.y, mdl.z, *self.origin)
        hdg = int(round(math.degrees(yaw) % 360.0 * 100.0)) % 36000
        link.mav.global_position_int_send(
            t_ms, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
            int(round(float(alt) * 1000.0)), int(round(mdl.z * 1000.0)),
            int(round(float(vn) * 100.0)), int(round(float(ve) * 100.0)),
            int(round(float(vd) * 100.0)), hdg)

    def _peer_known(self, link):
        # a udpin endpoint answers every peer that has sent it something
        # (pymavlink keeps them in ``clients``); before that it cannot send
        if getattr(link, "udp_server", False):
            return bool(getattr(link, "clients", None) or getattr(link, "last_address", None))
        return True

    # -- main loop -----------------------------------------------------------
    def run(self, duration_s=None):
        """Serve in the calling thread until ``stop()`` or ``duration_s`` (wall s)."""
        start = time.monotonic()
        next_step = start
        next_telemetry = start
        next_heartbeat = start
        last = start
        while not self._stop.is_set():
            now = time.monotonic()
            if duration_s is not None and now - start >= duration_s:
                break
            for link in self.links:
                for _ in range(100):
                    msg = link.recv_match(blocking=False)
                    if msg is None:
                        break
                    self._handle(link, msg)
            self._check_setpoint_loss(now)
            self._command_model()
            self.model.step(max(0.0, now - last))
            last = now
            if now >= next_heartbeat:
                next_heartbeat += 1.0
                for link in self.links:
                    if self._peer_known(link):
                        self._heartbeat(link)
            if now >= next_telemetry:
                next_telemetry = max(next_telemetry + self.telemetry_period_s, now - 1.0)
                for link in self.links:
                    if self._peer_known(link):
                        self._telemetry(link)
            next_step += self.step_s
            delay = next_step - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_step = time.monotonic()
        self.close()

    def start(self):
        """Serve from a daemon thread; returns self."""
        self._thread = threading.Thread(target=self.run, name="mavlink-vehicle", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout=2.0):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def close(self):
        for link in self.links:
            try:
                link.close()
            except OSError:
                pass
