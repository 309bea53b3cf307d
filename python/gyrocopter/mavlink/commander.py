"""The planner's output stage: setpoints -> MAVLink velocity + yaw-rate commands.

``SetpointCommander`` is what the ``mavlink_commander`` block wraps; it
imports pymavlink but no GNU Radio, so it is tested directly too.

What it does, and why (facts in docs/field.md, "MAVLink facts"):

* streams SET_POSITION_TARGET_LOCAL_NED, frame MAV_FRAME_LOCAL_NED (earth
  frame: in the body frames ArduCopter rotates the velocity with the heading,
  so a gyrating vehicle would fly circles), type_mask 0x5C7 = 1479 (use
  velocity and yaw rate, ignore position, acceleration and yaw), yaw rate in
  rad/s, from its own thread at ``rate_hz`` (default 10 Hz, at least 5 Hz)
  independent of the 1 Hz replanning: PX4 leaves OFFBOARD below 2 Hz and
  ArduCopter stops after 3 s without setpoints;
* converts the planner's ENU velocity to NED here and only here
  (core.frames.enu_to_ned); the heading convention (clockwise from north) is
  MAVLink's, so the yaw rate passes unchanged;
* when the planner has been silent for ``setpoint_timeout_s`` it streams
  zero velocity and zero yaw rate (hold) instead of repeating a stale
  command;
* sends HEARTBEAT as a companion computer (MAV_TYPE_ONBOARD_CONTROLLER,
  component MAV_COMP_ID_ONBOARD_COMPUTER) at 1 Hz;
* with ``set_mode`` requests GUIDED (ArduCopter custom mode 4) or OFFBOARD
  (PX4 main mode 6, after ``mode_delay_s`` of streaming because PX4 refuses
  OFFBOARD without a setpoint stream) via MAV_CMD_DO_SET_MODE, retrying until
  acknowledged, and then never again: if the pilot takes the vehicle out of
  GUIDED/OFFBOARD the commander does not fight the pilot; with ``arm`` it
  also arms (MAV_CMD_COMPONENT_ARM_DISARM);
* with ``enable=False`` (the default) it opens no connection and sends
  nothing at all: no setpoints, no heartbeats, no mode or arm commands.
"""
from __future__ import annotations

import math
import threading

from ..core.messages import validate_setpoint
from .codec import setpoint_to_ned
from .link import BootClock, StreamingThread, import_mavutil
from .modes import AUTOPILOTS, ARDUCOPTER_GUIDED, PX4_MAIN_OFFBOARD

TYPE_MASK_VELOCITY_YAW_RATE = 0x5C7      # 1479: velocity + yaw rate
MIN_RATE_HZ = 5.0


HOLD = {"time": 0.0, "vx": 0.0, "vy": 0.0, "vz": 0.0, "yaw_rate": 0.0, "mode": "hold",
        "target_tag": -1}


class SetpointCommander(StreamingThread):
    """Stream the latest planner setpoint to an autopilot over MAVLink.

    Parameters
    ----------
    connection : pymavlink connection string (``udpout:127.0.0.1:14550``,
        ``/dev/ttyACM0``, ``tcp:...``)
    enable : nothing is opened or sent unless True
    autopilot : "ardupilot" (GUIDED) | "px4" (OFFBOARD)
    rate_hz : setpoint stream rate (Hz, >= 5)
    setpoint_timeout_s : planner silence after which zero velocity and yaw
        rate are streamed (s)
    set_mode : request GUIDED / OFFBOARD once streaming
    arm : also send an arm command (off by default: the pilot arms and takes off)
    mode_delay_s : stream this long before asking for the mode (s; PX4 needs >= 1)
    target_system, target_component : the autopilot's MAVLink ids
    source_system, source_component : ours (the vehicle's system id and the
        onboard-computer component, 191, by convention)
    baud : serial baud rate when ``connection`` is a serial device
    log : callable(level, text) for warnings (the block passes its logger)
    clock : monotonic clock (s) of the streaming thread (tests drive ``step``)
    """

    def __init__(self, connection, enable=False, autopilot="ardupilot", rate_hz=10.0,
                 setpoint_timeout_s=0.5, set_mode=True, arm=False, mode_delay_s=1.2,
                 target_system=1, target_component=1, source_system=1,
                 source_component=191, baud=57600, log=None, clock=None):
        if not isinstance(connection, str) or not connection:
            raise ValueError(f"connection must be a pymavlink connection string, got {connection!r}")
        if autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be one of {AUTOPILOTS}, got {autopilot!r}")
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz >= MIN_RATE_HZ):
            raise ValueError(f"rate_hz must be >= {MIN_RATE_HZ} (PX4 leaves OFFBOARD below 2 Hz), "
                             f"got {rate_hz!r}")
        if not (isinstance(setpoint_timeout_s, (int, float)) and setpoint_timeout_s > 0):
            raise ValueError(f"setpoint_timeout_s must be > 0, got {setpoint_timeout_s!r}")
        if not (isinstance(mode_delay_s, (int, float)) and mode_delay_s >= 0):
            raise ValueError(f"mode_delay_s must be >= 0, got {mode_delay_s!r}")
        super().__init__("mavlink-commander", 1.0 / float(rate_hz), clock=clock, log=log)
        self.connection = connection
        self.enable = bool(enable)
        self.autopilot = autopilot
        self.rate_hz = float(rate_hz)
        self.setpoint_timeout_s = float(setpoint_timeout_s)
        self.set_mode = bool(set_mode)
        self.arm = bool(arm)
        self.mode_delay_s = float(mode_delay_s)
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.source_system = int(source_system)
        self.source_component = int(source_component)
        self.baud = int(baud)
        self._lock = threading.Lock()
        self._latest = None            # (wall time received, setpoint dict)
        self._link = None
        self._boot = None
        self._state = None
        self.stats = {"received": 0, "sent": 0, "hold_sent": 0, "heartbeats": 0,
                      "mode_requests": 0, "arm_requests": 0}
        self.acks = {}                 # command id -> last MAV_RESULT
        self.vehicle = {}              # latest message of each type from the autopilot

    # -- input -------------------------------------------------------------
    def submit(self, setpoint, now=None):
        """Take a planner setpoint dict; MessageError if malformed (nothing changes then)."""
        validate_setpoint(setpoint)
        now = self.clock() if now is None else now
        with self._lock:
            self._latest = (now, dict(setpoint))
            self.stats["received"] += 1

    def current_setpoint(self, now=None):
        """The setpoint that would be streamed now: the latest, or hold once it is stale."""
        now = self.clock() if now is None else now
        with self._lock:
            latest = self._latest
        if latest is None or now - latest[0] > self.setpoint_timeout_s:
            return HOLD
        return latest[1]

    # -- life cycle ----------------------------------------------------------
    def start(self):
        if not self.enable:
            self.log("info", "mavlink_commander: enable=False, sending nothing")
            return self
        return super().start()

    def open(self):
        mavutil = import_mavutil()
        self._mavlink = mavutil.mavlink
        self._link = mavutil.mavlink_connection(self.connection, baud=self.baud,
                                                source_system=self.source_system,
                                                source_component=self.source_component)
        self._boot = BootClock(self.clock)
        self._state = None

    def close(self):
        if self._link is not None:
            try:
                self._link.close()
            except OSError:
                pass
            self._link = None

    # -- the streaming thread ------------------------------------------------
    def _send_heartbeat(self):
        m = self._mavlink
        self._link.mav.heartbeat_send(m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID,
                                      0, 0, m.MAV_STATE_ACTIVE)
        self.stats["heartbeats"] += 1

    def _send_setpoint(self, setpoint, now):
        vn, ve, vd, yaw_rate = setpoint_to_ned(setpoint)
        self._link.mav.set_position_target_local_ned_send(
            self._boot.ms(now), self.target_system, self.target_component,
            self._mavlink.MAV_FRAME_LOCAL_NED, TYPE_MASK_VELOCITY_YAW_RATE,
            0.0, 0.0, 0.0, vn, ve, vd, 0.0, 0.0, 0.0, 0.0, yaw_rate)
        self.stats["sent"] += 1
        if setpoint is HOLD:
            self.stats["hold_sent"] += 1

    def _send_command(self, command, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self._link.mav.command_long_send(self.target_system, self.target_component,
                                         command, 0, *p)

    def _read_incoming(self):
        for _ in range(200):
            msg = self._link.recv_match(blocking=False)
            if msg is None:
                return
            kind = msg.get_type()
            if kind == "BAD_DATA":
                continue
            if msg.get_srcSystem() != self.target_system:
                continue
            if kind == "COMMAND_ACK":
                self.acks[int(msg.command)] = int(msg.result)
            self.vehicle[kind] = msg

    def _mode_step(self, streaming_s, now, state):
        """Ask for GUIDED/OFFBOARD (then arm) until acknowledged; give up after 5 tries."""
        m = self._mavlink
        if self.set_mode and not state["mode_done"] and streaming_s >= self.mode_delay_s \
                and now >= state["next_try"]:
            if self.acks.get(m.MAV_CMD_DO_SET_MODE) == m.MAV_RESULT_ACCEPTED or state["mode_tries"] >= 5:
                state["mode_done"] = True
            else:
                main = ARDUCOPTER_GUIDED if self.autopilot == "ardupilot" else PX4_MAIN_OFFBOARD
                self._send_command(m.MAV_CMD_DO_SET_MODE,
                                   m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, 0)
                self.stats["mode_requests"] += 1
                state["mode_tries"] += 1
                state["next_try"] = now + 1.0
        mode_ready = state["mode_done"] or not self.set_mode
        if self.arm and mode_ready and not state["arm_done"] and now >= state["next_try"]:
            if self.acks.get(m.MAV_CMD_COMPONENT_ARM_DISARM) == m.MAV_RESULT_ACCEPTED \
                    or state["arm_tries"] >= 5:
                state["arm_done"] = True
            else:
                self._send_command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
                self.stats["arm_requests"] += 1
                state["arm_tries"] += 1
                state["next_try"] = now + 1.0

    def poll(self, now):
        self._read_incoming()

    def tick(self, now):
        if self._state is None:
            self._state = {"start": now, "next_heartbeat": now, "mode_done": False,
                           "mode_tries": 0, "arm_done": False, "arm_tries": 0, "next_try": now}
        state = self._state
        try:
            if now >= state["next_heartbeat"]:
                self._send_heartbeat()
                state["next_heartbeat"] += 1.0
            self._send_setpoint(self.current_setpoint(now), now)
            self._mode_step(now - state["start"], now, state)
        except OSError as exc:   # e.g. nobody listening yet on a udpout port
            self.log("warn", f"mavlink_commander: send failed: {exc}")
